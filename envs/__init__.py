"""The simulated world: MuJoCo scene, cameras, rendering, sim robot and sensors, Gymnasium env.

Light on import (the registration only); the scene API loads MuJoCo on first use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from evgrasp.envs.registration import ENV_ID, register_envs

if TYPE_CHECKING:
    from evgrasp.envs.errors import SceneError
    from evgrasp.envs.scene import SceneOptions, build_scene, build_spec

__all__ = ["ENV_ID", "SceneError", "SceneOptions", "build_scene", "build_spec", "register_envs"]

_LAZY = {
    "SceneError": "evgrasp.envs.errors",
    "SceneOptions": "evgrasp.envs.scene",
    "build_scene": "evgrasp.envs.scene",
    "build_spec": "evgrasp.envs.scene",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'evgrasp.envs' has no attribute {name!r}")
