"""Load the MJCF models. ``scene.xml`` is the complete world (it includes ``ur5e.xml``, which
includes the gripper's fragments ``gripper_body.xml`` at its flange and ``gripper_defs.xml``;
``gripper.xml`` is the gripper alone, from the same fragments), composed by MuJoCo's own
``<include>``, so ``mujoco.MjModel.from_xml_path("assets/ur5e/scene.xml")`` and the viewer load
the same world that evgrasp simulates, with UR's unprefixed names, from any working directory,
without a warning, and ``mj_saveLastXML`` writes it back whole.

Why ``<include>`` and not ``<attach>``: an attached model needs a name prefix (an empty one
keeps the names but makes MuJoCo warn that saving may break, and the warning lands in
``MUJOCO_LOG.TXT``), and in MuJoCo 4.1 the ``<model file>`` of an included file is resolved
against a doubled directory when the top file is opened by a relative path.

The world frame is the UR5e controller base frame (the arm's ``base`` at the world origin).
:func:`arm_model` is the real-arm backend's kinematic model; :func:`world_model` (no cube) is
the IK controller's (it avoids the table and sponge); the simulated world
(:mod:`evgrasp.envs.scene`) edits :func:`world_spec` with its scene options.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator

import mujoco

from evgrasp.assets import asset_path


@contextlib.contextmanager
def _python_warnings() -> Iterator[None]:
    """MuJoCo's warnings (none are expected from these models) as Python warnings, so that
    MuJoCo's default handler never writes ``MUJOCO_LOG.TXT`` into the working directory."""
    previous = mujoco.get_mju_user_warning()

    def handler(message: str) -> None:
        warnings.warn(f"MuJoCo: {message}", stacklevel=2)

    mujoco.set_mju_user_warning(handler)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def world_spec(robot: bool = True) -> mujoco.MjSpec:
    """The complete world of ``scene.xml`` (arm, gripper, cameras, sponge, cube), editable;
    with ``robot=False`` the arm's subtree (and its actuators and home keyframe) removed."""
    with _python_warnings():
        spec = mujoco.MjSpec.from_file(str(asset_path("ur5e", "scene.xml")))
    if not robot:
        spec.delete(spec.body("base"))
        for key in list(spec.keys):
            spec.delete(key)
    return spec


def compile_spec(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """``spec.compile()``, MuJoCo's warnings raised as Python warnings (no log file)."""
    with _python_warnings():
        return spec.compile()


def world_model(include_cube: bool = True) -> mujoco.MjModel:
    """The compiled world; without the cube (and its free joint) for kinematics and IK. The
    ``home`` keyframe (ur5e.xml's, the arm's joints) holds in either."""
    spec = world_spec()
    if not include_cube:
        spec.delete(spec.body("cube"))
    return compile_spec(spec)


def arm_model() -> mujoco.MjModel:
    """The UR5e with its gripper and cameras alone (``ur5e.xml``): sites ``flange`` and
    ``tcp`` for forward kinematics."""
    with _python_warnings():
        return mujoco.MjModel.from_xml_path(str(asset_path("ur5e", "ur5e.xml")))
