"""evgrasp: event-camera static perception and transparent-object grasping with a UR5e.

Importing evgrasp registers its Gymnasium environments (``evgrasp/TransparentCubeGrasp-v0``;
imports Gymnasium's registry, not MuJoCo) and picks a headless OpenGL backend for MuJoCo when
none is set and there is no display (EGL; Mesa provides it without a GPU), so rendering works
on servers and in CI. The backend must be chosen before :mod:`mujoco` is first imported, which
is why it lives here.
"""

from __future__ import annotations

import os
import sys

__version__ = "0.1.0"


def _choose_gl_backend() -> None:
    """Set ``MUJOCO_GL=egl`` when it is unset and no display is available."""
    if "MUJOCO_GL" in os.environ:
        return
    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if sys.platform.startswith("linux") and not has_display:
        os.environ["MUJOCO_GL"] = "egl"
        # PyOpenGL must use the same platform as MuJoCo's context.
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        if "mujoco" in sys.modules:
            # mujoco was imported first and picked GLFW, which needs a display: switch its
            # renderer to EGL (it reads the context class when a Renderer is created).
            try:
                from mujoco import egl
                from mujoco.rendering.classic import gl_context

                gl_context.GLContext = egl.GLContext
            except (ImportError, AttributeError):
                pass


_choose_gl_backend()

from evgrasp.envs.registration import register_envs  # noqa: E402  (after the GL choice)

register_envs()

_LAZY_SUBPACKAGES = frozenset({"datasets", "config", "bench", "jobs", "cli", "core"})
"""App-layer subpackages reachable as ``evgrasp.NAME`` after ``import evgrasp`` (imported on
first use, so that ``import evgrasp`` itself stays light)."""


def __getattr__(name: str):
    """``evgrasp.datasets.open(...)`` after a plain ``import evgrasp`` (PEP 562)."""
    if name in _LAZY_SUBPACKAGES:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
