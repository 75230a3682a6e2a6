"""MuJoCo scene, cameras, rendering helpers and the Gymnasium environment of evgrasp."""

import evgrasp  # noqa: F401  (selects the headless GL backend before mujoco is imported)
from evgrasp.envs.errors import SceneError
from evgrasp.envs.scene import SceneOptions, build_scene, build_spec
from evgrasp.gym_registration import register_envs

register_envs()

__all__ = ["SceneError", "SceneOptions", "build_scene", "build_spec"]
