"""The demo video: what the robot sees, frame by frame, streamed to an MP4.

Each frame is three panels and a caption: the external view (lit by a bright headlight, no
shadows: legible and cheap), the event accumulation frame of the latest static window with the
detection drawn on it (sponge hull in yellow, the fitted cube outline and edge axes in red, the
estimated pose's box in orange and the true cube's in green), and the depth image of that
observation with the cube's footprint drawn (the depth camera sees through the transparent
cube). The caption says
episode, seed, phase and, at the end of each episode, the outcome.

Only the frames written are rendered (``fps`` of simulated time); composing and encoding run
in a writer thread (OpenCV releases the GIL), beside the physics.
"""

from __future__ import annotations

import queue
import threading
from pathlib import Path

import cv2
import mujoco
import numpy as np

from evgrasp.core.files import atomic_path
from evgrasp.envs.cameras import camera_intrinsics, camera_pose_world
from evgrasp.envs.gl_load_order import prepare_gl

PANEL = (300, 400)
"""Panel size (H, W) in [px]."""
CAPTION_H = 36
FPS = 15
"""Frames per second of simulated time (the video plays in real time)."""
END_CARD_S = 1.2
"""How long the outcome stays on screen after each episode [s]."""


def _cube_corners(T_world_cube: np.ndarray, size: float) -> np.ndarray:
    h = size / 2
    c = np.array([[x, y, z] for z in (-h, h) for x, y in ((-h, -h), (h, -h), (h, h), (-h, h))])
    return c @ T_world_cube[:3, :3].T + T_world_cube[:3, 3]


def _project(points_world: np.ndarray, T_world_cam: np.ndarray, K, dist) -> np.ndarray | None:
    pts = (points_world - T_world_cam[:3, 3]) @ T_world_cam[:3, :3]
    if np.any(pts[:, 2] <= 0):
        return None
    uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, dist)
    return uv.reshape(-1, 2)


def _outline(img: np.ndarray, uv: np.ndarray | None, color, scale: float) -> None:
    if uv is None:
        return
    pts = np.round(uv * scale * 16).astype(np.int32)
    for face in (pts[:4], pts[4:]):
        cv2.polylines(img, [face], True, color, 2, cv2.LINE_AA, shift=4)


class EpisodeVideo:
    """Composite video of simulated episodes (see the module docstring).

    Args:
        path: Output MP4 (written to a temporary file, renamed when closed).
        model: The compiled scene the episodes run in.
    """

    def __init__(self, path: str | Path, model: mujoco.MjModel) -> None:
        self.path, self.model = Path(path), model
        h, w = PANEL
        # No multisampling for the viewer's panel (the context reads it when created): on
        # llvmpipe the MSAA resolve is half the frame's cost (9 -> 4 ms at 400x300, measured).
        quality = model.vis.quality
        samples, quality.offsamples = quality.offsamples, 0
        try:
            prepare_gl()  # before the first GL context: see gl_load_order
            self._renderer = mujoco.Renderer(model, h, w)
        finally:
            quality.offsamples = samples
        self._cam = mujoco.MjvCamera()
        self._cam.lookat[:] = [0.0, 0.45, 0.15]
        self._cam.distance, self._cam.azimuth, self._cam.elevation = 1.25, 140.0, -28.0
        self._every = max(1, round(1.0 / (FPS * model.opt.timestep)))
        self._n = 0
        self._tmp_ctx = atomic_path(self.path, ".mp4")
        self._tmp = self._tmp_ctx.__enter__()
        size = (3 * w, h + CAPTION_H)
        self._writer = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter_fourcc(*"mp4v"), FPS, size)
        if not self._writer.isOpened():
            self._tmp_ctx.__exit__(OSError, OSError("video writer"), None)
            raise OSError(f"cannot open a video writer for {path}")
        self._queue: queue.Queue = queue.Queue(maxsize=64)
        self._thread = threading.Thread(target=self._write_loop, daemon=True)
        self._thread.start()
        self.frames = 0
        self._blank = np.full((h, w, 3), 40, np.uint8)
        self._event_panel = self._depth_panel = self._blank
        self._caption = ""
        self._policy = None
        self._seen_detection = None

    # -- episode hooks -------------------------------------------------------------------
    def start_episode(self, label: str, policy, data: mujoco.MjData, event_camera,
                      cube_size: float) -> None:  # fmt: skip
        """Before an episode: what to caption and where its perception results appear."""
        self._label, self._policy, self._data = label, policy, data
        self._event_camera, self._cube_size = event_camera, cube_size
        self._event_panel = self._depth_panel = self._blank
        self._seen_detection = None

    def on_step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Physics-step callback: render and queue a frame every ``1 / FPS`` s."""
        self._n += 1
        if self._n % self._every:
            return
        det = getattr(self._policy, "last_detection", None)
        if det is not None and det is not self._seen_detection:
            self._seen_detection = det
            self._update_panels(data, det)
        phase = getattr(self._policy, "phase", "")
        self._put(self._render(data), f"{self._label}   phase: {phase}")

    def end_episode(self, success: bool, reason: str) -> None:
        """Hold the last view with the outcome for :data:`END_CARD_S`."""
        outcome = "SUCCESS" if success else f"FAILED: {reason}"
        frame = self._render(self._data)
        for _ in range(round(END_CARD_S * FPS)):
            self._put(frame, f"{self._label}   {outcome}", success)

    def close(self) -> None:
        """Finish writing and move the file into place."""
        self._queue.put(None)
        self._thread.join()
        self._writer.release()
        self._renderer.close()
        self._tmp_ctx.__exit__(None, None, None)

    # -- drawing -------------------------------------------------------------------------
    def _render(self, data: mujoco.MjData) -> np.ndarray:
        r = self._renderer
        r.update_scene(data, self._cam)
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        light = r.scene.lights[0]  # the headlight: brighter for the viewer only
        light.ambient[:] = 0.35
        light.diffuse[:] = 0.7
        return r.render().copy()

    def _update_panels(self, data: mujoco.MjData, det) -> None:
        from evgrasp.perception.detection_image import annotate

        h, w = PANEL
        counts = self._policy.last_counts
        # A smoothed count image (a panel is smaller than the sensor): the transparent cube's
        # event hole stays visible where a binary frame would alias away.
        # (A 3 x 3 median first: hot pixels would otherwise be the brightest blobs.)
        total = cv2.medianBlur(counts.sum(axis=0).astype(np.float32), 3)
        total = cv2.GaussianBlur(total, (0, 0), 2.5)
        top = float(np.percentile(total, 99.5)) or 1.0
        gray = (255 * np.clip(total / top, 0, 1)).astype(np.uint8)
        img = annotate(counts, det)
        plain = (img[..., 0] == img[..., 1]) & (img[..., 1] == img[..., 2])  # not a drawing
        img[plain] = gray[plain, None]
        if det.observable is not None:  # the sponge's hull, where a hole could be seen
            hull = det.observable.astype(np.uint8)
            contours, _ = cv2.findContours(hull, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(img, contours, -1, (255, 200, 0), 1)
        cam = self._event_camera
        T_cam = camera_pose_world(self.model, data, "event_camera")
        T_cube = np.eye(4)
        T_cube[:3, :3] = data.body("cube").xmat.reshape(3, 3)
        T_cube[:3, 3] = data.body("cube").xpos
        scale = 1.0
        _outline(img, _project(_cube_corners(T_cube, self._cube_size), T_cam, cam.K, cam.dist),
                 (0, 220, 0), scale)  # fmt: skip
        pose = getattr(self._policy, "last_pose", None)
        if pose is not None:
            c, s = np.cos(pose.yaw), np.sin(pose.yaw)
            T_est = np.eye(4)
            T_est[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
            T_est[:3, 3] = pose.position
            uv = _project(_cube_corners(T_est, self._cube_size), T_cam, cam.K, cam.dist)
            _outline(img, uv, (255, 150, 0), scale)
        self._event_panel = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
        depth = getattr(self._policy, "last_depth", None)
        if depth is not None:
            self._depth_panel = self._depth_image(depth, data, T_cube)

    def _depth_image(self, depth: np.ndarray, data, T_cube) -> np.ndarray:
        h, w = PANEL
        valid = depth > 0
        lo, hi = np.percentile(depth[valid], (2, 98)) if valid.any() else (0.0, 1.0)
        v = np.clip((depth - lo) / max(hi - lo, 1e-6), 0, 1)
        img = cv2.applyColorMap((255 * (1 - v)).astype(np.uint8), cv2.COLORMAP_TURBO)[..., ::-1]
        img = np.ascontiguousarray(img)
        img[~valid] = 0
        intr = camera_intrinsics(self.model, "depth_camera")
        T_depth = camera_pose_world(self.model, data, "depth_camera")
        uv = _project(_cube_corners(T_cube, self._cube_size), T_depth, intr.K, np.zeros(5))
        sx = depth.shape[1] / intr.width
        _outline(img, uv, (255, 255, 255), sx)
        cv2.putText(img, "depth: the cube is invisible", (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                    (255, 255, 255), 2)  # fmt: skip
        return cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)

    # -- writer thread ---------------------------------------------------------------------
    def _put(self, external: np.ndarray, caption: str, success: bool | None = None) -> None:
        self._queue.put((external, self._event_panel, self._depth_panel, caption, success))
        self.frames += 1

    def _write_loop(self) -> None:
        h, w = PANEL
        while (item := self._queue.get()) is not None:
            external, events, depth, caption, success = item
            frame = np.zeros((h + CAPTION_H, 3 * w, 3), np.uint8)
            frame[:h] = np.concatenate([external, events, depth], axis=1)
            color = {True: (80, 230, 80), False: (240, 80, 80)}.get(success, (235, 235, 235))
            cv2.putText(frame, caption, (10, h + 25), cv2.FONT_HERSHEY_SIMPLEX, 0.65, color, 2,
                        cv2.LINE_AA)  # fmt: skip
            self._writer.write(np.ascontiguousarray(frame[..., ::-1]))
