"""``evgrasp/TransparentObjectGrasp-v0``: grasp a transparent object of any kind on the sponge.

:class:`TransparentCubeGraspEnv` with the object set of :mod:`evgrasp.envs.objects`: keyword
``object`` is a kind (``cube``, ``cylinder``, ``prism``, ``glass``) or ``"random"`` (default;
a kind per episode), ``object_size`` an optional fixed (width, height) in [m] (otherwise drawn
per episode from the kind's range). Everything else (actions, events, depth, reward, success)
is the cube environment's, with "the cube" read as "the object".

Each reset draws the episode's kind and size from ``self.np_random`` (after seeding, so a seed
gives the same object) and, when they differ from the compiled scene's, recompiles the scene:
``env.unwrapped.model`` / ``.data`` are then new objects (tens of ms; a fixed kind and
``object_size`` never recompile). ``info["object"]`` names the kind and size; the state
observation's ``object_pose`` (and ``info["object_pose"]``) is the object's own frame: its
bounding-box centre [m] and orientation quaternion (w, x, y, z) in the base frame.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium import spaces

from evgrasp.envs.errors import SceneError
from evgrasp.envs.grasp_env import TransparentCubeGraspEnv
from evgrasp.envs.objects import check_kind, make_shape, object_size, sample_shape
from evgrasp.envs.scene import SceneOptions
from evgrasp.perception.object_shapes import ObjectShape


class TransparentObjectGraspEnv(TransparentCubeGraspEnv):
    """The grasp environment with an object of ``object`` kind (or ``"random"``).

    Keyword arguments: ``object``, ``object_size`` (see the module docstring), the fields of
    :class:`~evgrasp.envs.grasp_env.GraspEnvConfig` and ``render_mode``.
    """

    def __init__(
        self,
        render_mode: str | None = None,
        object: str = "random",
        object_size: tuple[float, float] | None = None,
        **kwargs: Any,
    ) -> None:
        check_kind(object)
        if object == "cube" and object_size is None and "cube_size" in kwargs:
            object_size = (kwargs["cube_size"], kwargs["cube_size"])
        self._kind, self._size = object, object_size_checked(object, object_size)
        self._shape = initial_shape(object, self._size)
        self._init_args = (render_mode, kwargs)
        super().__init__(render_mode, **kwargs)

    def _scene_options(self) -> SceneOptions:
        s = self._shape
        if s.kind == "cube":
            return SceneOptions(cube_size=s.width)
        return SceneOptions(object=s.kind, object_size=(s.width, s.height))

    @property
    def shape(self) -> ObjectShape:
        """The current episode's object kind and size."""
        return self._shape

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        gym.Env.reset(self, seed=seed)
        scene = (options or {}).get("scene")
        shape = (
            scene.shape
            if scene is not None
            else sample_shape(self.np_random, self._kind, self._size)
        )
        if shape != self._shape:
            self._shape = shape
            self._rebuild()
        return super().reset(seed=None, options=options)

    def _rebuild(self) -> None:
        """Recompile for :attr:`shape`: the whole set-up again (renderers closed first)."""
        self.close()
        render_mode, kwargs = self._init_args
        TransparentCubeGraspEnv.__init__(self, render_mode, **kwargs)

    def _make_obs_space(self) -> spaces.Dict:
        space = super()._make_obs_space()
        if "cube_pose" not in space.spaces:
            return space
        items = dict(space.spaces)
        items["object_pose"] = items.pop("cube_pose")
        return spaces.Dict(items)

    def _obs(self) -> dict:
        obs = super()._obs()
        if "cube_pose" in obs:
            obs["object_pose"] = obs.pop("cube_pose")
        return obs

    def _info(self, phase: str | None = None, success: bool = False) -> dict[str, Any]:
        info = super()._info(phase, success)
        s = self._shape
        info["object"] = {"kind": s.kind, "size_m": [s.width, s.height]}
        info["object_pose"] = info["cube_pose"]
        return info


def object_size_checked(kind: str, size) -> tuple[float, float] | None:
    """A fixed size for ``kind`` (None passes); a ``"random"`` kind takes none."""
    try:
        return object_size(kind, None if size is None else tuple(size))
    except TypeError as exc:
        raise SceneError(f"object_size must be (width, height) in [m], got {size!r}") from exc


def initial_shape(kind: str, size: tuple[float, float] | None) -> ObjectShape:
    """The shape compiled before the first reset: the kind's (the cube's for ``random``)."""
    return make_shape("cube" if kind == "random" else kind, size)
