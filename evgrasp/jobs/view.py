"""``evgrasp view [--object KIND] [--seed N] [--window S]``: MuJoCo's viewer on the randomized
scene, with the event camera's static accumulation in a corner.

The scene is :meth:`SimScene.random(seed) <evgrasp.envs.world.SimScene.random>` (as ``evgrasp
ursim --seed`` and ``evgrasp run`` build it), at ``home``, physics running in real time in
MuJoCo's passive viewer (drag the object with Ctrl + right mouse). The corner image is the event
camera's ON + OFF counts over ``--window`` seconds of the still scene (black where a pixel fired
most), computed once before the window opens.

No display (Linux without ``DISPLAY`` / ``WAYLAND_DISPLAY``, or one GLFW cannot open) is a
:class:`~evgrasp.core.errors.UsageError`: one line, exit 2. On macOS MuJoCo's passive viewer
needs ``mjpython``.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time

import numpy as np

from evgrasp.core.errors import UsageError

OBJECT_KINDS: tuple[str, ...] = ("cube", "cylinder", "prism", "glass", "random")
"""What ``--object`` accepts: the object set of :data:`evgrasp.envs.objects.CHOICES` (kept as
text here so that ``evgrasp --help`` imports no MuJoCo; a test checks they agree)."""

OVERLAY_WIDTH = 320
"""Largest width of the event image in the viewer's corner [px] (at most half the scene's
viewport; height from the sensor's aspect)."""


def check_display() -> None:
    """Raise :class:`UsageError` unless GLFW can open a window here (it probes the display
    without opening one)."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise UsageError(
            "evgrasp view needs a display (DISPLAY and WAYLAND_DISPLAY are unset); "
            "without one, `evgrasp render --out DIR` writes the views as PNGs"
        )
    try:
        import glfw
    except ImportError as exc:
        raise UsageError(f"evgrasp view needs glfw (MuJoCo's viewer uses it): {exc}") from exc
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # glfw reports a failed init as a warning too
        ok = glfw.init()
    if not ok:
        shown = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or "default"
        raise UsageError(f"evgrasp view cannot open the display {shown!r} (GLFW init failed)")


def event_overlay(counts: np.ndarray, width: int = OVERLAY_WIDTH) -> np.ndarray:
    """The accumulated counts (2, H, W) as an RGB image (h, width, 3) uint8 for the viewer:
    black where a pixel fired most, a grey border to set it off from the scene."""
    import cv2

    from evgrasp.perception.events.accumulate import count_image

    gray = count_image(counts)
    h = round(width * gray.shape[0] / gray.shape[1])
    small = cv2.resize(gray, (width, h), interpolation=cv2.INTER_AREA)
    rgb = np.repeat(small[:, :, None], 3, axis=2)
    rgb[:2], rgb[-2:], rgb[:, :2], rgb[:, -2:] = 128, 128, 128, 128
    return np.ascontiguousarray(rgb)


def _accumulate(scene, window_s: float, seed: int) -> np.ndarray:
    """The event camera's counts over ``window_s`` [s] of the still scene. (2, H, W)."""
    from evgrasp.envs.rendering import SceneRenderer
    from evgrasp.envs.sim_robot import static_view
    from evgrasp.perception.events import EventEmulator

    renderer = SceneRenderer(scene.model)
    try:
        return static_view(EventEmulator(seed=seed), renderer, scene.data, window_s)
    finally:
        renderer.close()


def cmd_view(args: argparse.Namespace) -> None:
    if args.object not in OBJECT_KINDS:
        raise UsageError(f"--object {args.object!r}; choose one of {', '.join(OBJECT_KINDS)}")
    if not (np.isfinite(args.window) and 0 <= args.window <= 60):
        raise UsageError(f"--window must be in [0, 60] s, got {args.window}")
    if not (np.isfinite(args.duration) and args.duration >= 0):
        raise UsageError(f"--duration must be >= 0 s, got {args.duration}")
    check_display()
    import mujoco

    try:
        import mujoco.viewer
    except ImportError as exc:
        raise UsageError(f"MuJoCo's viewer is not available: {exc}") from exc
    from evgrasp.envs.episode import sample_options
    from evgrasp.envs.world import SimScene

    scene = SimScene.build(sample_options(np.random.default_rng(args.seed), args.object))
    counts = _accumulate(scene, args.window, args.seed) if args.window else None
    model, data = scene.model, scene.data
    before = set(threading.enumerate())
    try:
        viewer = mujoco.viewer.launch_passive(model, data)
    except RuntimeError as exc:  # macOS without mjpython
        raise UsageError(f"MuJoCo's viewer did not start: {exc}") from exc
    try:
        _look_at_sponge(viewer, model)
        _run_viewer(viewer, model, data, counts, args.duration)
    finally:
        viewer.close()
        # Let the viewer's render thread tear its window down before the interpreter exits
        # (exiting under it crashes in GLFW).
        for thread in set(threading.enumerate()) - before:
            thread.join(timeout=5.0)


def _look_at_sponge(viewer, model) -> None:
    """The viewer's free camera on the sponge, from beyond it, looking back at the arm."""
    with viewer.lock():
        viewer.cam.lookat[:] = model.body("sponge").pos
        viewer.cam.distance, viewer.cam.azimuth, viewer.cam.elevation = 1.5, -90.0, -35.0


def _run_viewer(viewer, model, data, counts: np.ndarray | None, duration_s: float) -> None:
    """Step the physics in real time until the window closes (or ``duration_s`` simulated
    seconds pass, when positive), the event image ``counts`` (2, H, W) in the lower right
    corner of the scene, resized with the viewport."""
    import mujoco

    overlay, shown_for = None, None
    start, sim0 = time.perf_counter(), data.time
    while viewer.is_running():
        if duration_s and data.time - sim0 >= duration_s:
            break
        with viewer.lock():
            mujoco.mj_step(model, data)
        v = viewer.viewport
        if counts is not None and v is not None and (v.width, v.height) != shown_for:
            shown_for = (v.width, v.height)
            width = min(
                OVERLAY_WIDTH, v.width // 2, (v.height // 2) * counts.shape[2] // counts.shape[1]
            )
            if width >= 32:
                overlay = event_overlay(counts, width)
                h = overlay.shape[0]
                viewer.set_images(
                    (mujoco.MjrRect(v.left + v.width - width - 8, v.bottom + 8, width, h), overlay)
                )
        viewer.sync()
        lag = (data.time - sim0) - (time.perf_counter() - start)
        if lag > 0:
            time.sleep(lag)  # real time
