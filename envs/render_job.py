"""Render the scene from both cameras and write PNGs (the ``evgrasp render`` command)."""

from __future__ import annotations

from pathlib import Path

import cv2
import mujoco
import numpy as np

from evgrasp.core.files import write_png
from evgrasp.envs.gl_load_order import prepare_gl
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.envs.scene import SceneOptions, build_scene, reset_home


def depth_to_color(depth: np.ndarray, z_max: float | None = None) -> np.ndarray:
    """Colour-map depth in [m] for viewing; invalid (0) pixels are black. (H, W) -> (H, W, 3)."""
    valid = depth > 0
    hi = z_max or (float(depth[valid].max()) if valid.any() else 1.0)
    lo = float(depth[valid].min()) if valid.any() else 0.0
    scaled = np.clip((depth - lo) / max(hi - lo, 1e-6), 0, 1)
    img = cv2.applyColorMap((255 * (1 - scaled)).astype(np.uint8), cv2.COLORMAP_TURBO)[..., ::-1]
    img[~valid] = 0
    return img


def render_views(out_dir: Path, options: SceneOptions, seed: int = 0) -> dict:
    """Write ``event_camera.png``, ``depth_camera.png``, ``depth.png`` and ``external.png``."""
    model = build_scene(options)
    data = mujoco.MjData(model)
    reset_home(model, data)
    renderer = SceneRenderer(model, shadows=True)
    rng = np.random.default_rng(seed)
    files = {}
    try:
        for camera in ("event_camera", "depth_camera"):
            files[camera] = str(write_png(out_dir / f"{camera}.png", renderer.rgb(data, camera)))
        depth = renderer.depth(data, rng)
        files["depth"] = str(write_png(out_dir / "depth.png", depth_to_color(depth)))
        external = _external_view(model, data)
        files["external"] = str(write_png(out_dir / "external.png", external))
    finally:
        renderer.close()
    valid = depth > 0
    return {
        "files": files,
        "depth_valid_fraction": float(valid.mean()),
        "depth_median_m": float(np.median(depth[valid])) if valid.any() else 0.0,
    }


def _external_view(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    cam = mujoco.MjvCamera()
    cam.lookat[:] = [0.0, 0.35, 0.2]
    cam.distance, cam.azimuth, cam.elevation = 1.6, 135.0, -25.0
    prepare_gl()  # before the first GL context: see gl_load_order
    r = mujoco.Renderer(model, 480, 640)
    try:
        r.update_scene(data, cam)
        return r.render()
    finally:
        r.close()
