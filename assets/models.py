"""Load the MJCF models: the world of ``scene.xml`` with the arm and gripper in it.

The world frame is the UR5e controller base frame (the arm's ``base`` at the ``robot_mount``
site); UR's element names stay unprefixed. :func:`world_model` is what the IK controller and the
real-arm backend's kinematic checks use; the simulated world (:mod:`evgrasp.envs.scene`) edits
:func:`world_spec` with its scene options.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from evgrasp.assets import asset_path
from evgrasp.assets.arm import ARM_ACTUATORS, ARM_JOINTS, HOME_Q


def _merged_xml() -> str:
    """One MJCF document: scene.xml with ur5e.xml at ``robot_mount`` and gripper.xml at ``flange``.

    Merged as XML (not MjSpec.attach) so that UR's element names stay unprefixed.
    """
    scene = ET.parse(asset_path("ur5e", "scene.xml")).getroot()
    arm = ET.parse(asset_path("ur5e", "ur5e.xml")).getroot()
    gripper = ET.parse(asset_path("ur5e", "gripper.xml")).getroot()
    for part in (arm, gripper):
        for section in ("default", "asset", "actuator", "equality", "contact"):
            src = part.find(section)
            if src is None:
                continue
            dst = scene.find(section)
            if dst is None:
                dst = ET.SubElement(scene, section)
            dst.extend(list(src))
    mount = scene.find("./worldbody/site[@name='robot_mount']")
    base = arm.find("./worldbody/body[@name='base']")
    base.set("pos", mount.get("pos", "0 0 0"))
    scene.find("worldbody").append(base)
    flange = base.find(".//site[@name='flange']")
    wrist3 = base.find(".//body[@name='wrist_3_link']")
    tool = gripper.find("./worldbody/body[@name='gripper_base']")
    tool.set("pos", flange.get("pos"))
    wrist3.append(tool)
    return ET.tostring(scene, encoding="unicode")


def world_spec() -> mujoco.MjSpec:
    """The complete world (arm, gripper, cameras, sponge, cube) as an editable spec."""
    spec = mujoco.MjSpec.from_string(_merged_xml())
    set_home_key(spec)
    return spec


def world_model(include_cube: bool = True) -> mujoco.MjModel:
    """The compiled world; without the cube (and its free joint) for kinematics and IK."""
    spec = world_spec()
    if not include_cube:
        spec.delete(spec.body("cube"))
        set_home_key(spec)
    return spec.compile()


def set_home_key(spec: mujoco.MjSpec) -> None:
    """(Re)define the one ``home`` keyframe for the spec's current joints: the arm at
    :data:`~evgrasp.assets.arm.HOME_Q`, everything else at its default."""
    for key in list(spec.keys):
        spec.delete(key)
    model = spec.compile()
    qpos = model.qpos0.copy()
    ctrl = np.zeros(model.nu)
    for name, q in zip(ARM_JOINTS, HOME_Q, strict=True):
        qpos[model.joint(name).qposadr[0]] = q
    for i, name in enumerate(ARM_ACTUATORS):
        ctrl[model.actuator(name).id] = HOME_Q[i]
    spec.add_key(name="home", qpos=qpos.tolist(), ctrl=ctrl.tolist())
