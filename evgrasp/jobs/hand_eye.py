"""Simulated eye-in-hand hand-eye calibration: board on the table, the arm moves the camera.

A 9 x 7 board of 20 mm squares lies on the table where the sponge usually is. The camera is
moved to ``n`` static poses 0.30-0.45 m above the board, looking at it with 5-25 deg of tilt
about random axes and -15..15 deg of roll (joint targets by IK on the flange; the planner uses
the bracket's nominal camera mount, the estimate does not). At each pose the arm holds still for
the accumulation window; the board pose comes from ``cv2.solvePnP`` on the event frame, the
flange pose from forward kinematics of the measured joints (what RTDE reports), and
``cv2.calibrateHandEye`` gives camera-to-flange.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from evgrasp.assets.models import compile_spec
from evgrasp.controllers.errors import ControllerError
from evgrasp.controllers.pose_ik import solve_pose
from evgrasp.core.errors import UsageError
from evgrasp.core.progress import Progress
from evgrasp.envs.calibration_scenes import _rotation, add_board_geom, board_radiance_levels
from evgrasp.envs.cameras import camera_pose_world, camera_to_flange, site_pose_world
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.envs.scene import HOME_Q, SceneOptions, arm_qpos_indices, build_spec
from evgrasp.jobs.calibration import SUPERSAMPLE, simulate_flat_field, truth_intrinsics
from evgrasp.perception.board_detection import Board
from evgrasp.perception.calibration import (
    CameraModel,
    board_pose,
    detect_views,
    hand_eye,
    pose_error,
)
from evgrasp.perception.events import EventEmulator

HAND_EYE_BOARD = Board(squares=(9, 7), square_size=0.02)
BOARD_CENTRE = np.array([0.0, 0.5, 0.0005])


def hand_eye_scene() -> mujoco.MjModel:
    """The grasp scene without sponge and cube, a printed board flat on the table."""
    spec = build_spec(SceneOptions(include_cube=False))
    spec.delete(spec.body("sponge"))
    body = spec.worldbody.add_body(name="board_body", pos=BOARD_CENTRE.tolist())
    add_board_geom(spec, body, HAND_EYE_BOARD)
    return compile_spec(spec)


def _camera_targets(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    """Desired OpenCV camera poses in the world looking at the board centre. (4, 4) each."""
    out = []
    while len(out) < n:
        h = rng.uniform(0.30, 0.45)
        tilt = math.radians(rng.uniform(5, 25))
        axis_angle = rng.uniform(0, 2 * math.pi)
        roll = math.radians(rng.uniform(-15, 15))
        # Straight down: camera z (optical axis) = -world z, camera x = world x.
        R_down = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
        axis = np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0])
        R = _rotation(axis, tilt) @ R_down @ _rotation(np.array([0, 0, 1.0]), roll)
        target = BOARD_CENTRE + rng.uniform(-0.03, 0.03, 3) * [1, 1, 0]
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = target - R[:, 2] * h
        out.append(T)
    return out


def run_hand_eye_sim(n: int, seed: int, accumulate: float, quiet: bool = False,
                     intrinsics: CameraModel | None = None, preset="evk1-vga") -> dict:  # fmt: skip
    """Simulate ``n`` static views and calibrate camera-to-flange; errors against the model."""
    if n < 3:
        raise UsageError(f"--poses must be >= 3 for hand-eye, got {n}")
    model = hand_eye_scene()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    qa = arm_qpos_indices(model)
    T_fc_true = camera_to_flange(model, "event_camera")
    rng = np.random.default_rng(seed)
    em = EventEmulator(preset, seed=seed)
    intr = intrinsics or truth_intrinsics(em.preset)
    board = HAND_EYE_BOARD
    renderer = SceneRenderer(model)
    T_world_board = np.eye(4)
    T_world_board[:3, 3] = BOARD_CENTRE
    frames, flanges, levels, q = [], [], [], HOME_Q.copy()
    try:
        with Progress(n, "hand-eye", enabled=not quiet) as bar:
            for T_cam in _camera_targets(rng, 4 * n):
                if len(frames) == n:
                    break
                try:
                    q = solve_pose(model, T_cam @ np.linalg.inv(T_fc_true), q)
                except ControllerError:
                    continue
                data.qpos[qa] = q
                mujoco.mj_forward(model, data)
                rad = renderer.radiance(data, supersample=SUPERSAMPLE)
                T_cam_board = np.linalg.inv(camera_pose_world(model, data, "event_camera"))
                K = em.preset.camera.K
                levels.append(board_radiance_levels(
                    rad, T_cam_board @ T_world_board, HAND_EYE_BOARD, K, SUPERSAMPLE
                ))  # fmt: skip
                em.reset(rad)
                frames.append(em.accumulate_static(rad, accumulate))
                flanges.append(site_pose_world(model, data, "flange"))
                bar.update(1)
    finally:
        renderer.close()
    dark, bright = np.median(np.array(levels), axis=0)
    flat = simulate_flat_field(em, float(dark), float(bright))
    dets = detect_views(
        frames,
        board,
        "extra",
        flat,
        [accumulate] * len(frames),
        beta=em.preset.pixel.noise_exponent,
    )
    pairs = [(F, board_pose(d, board, intr)) for F, d in zip(flanges, dets, strict=True) if d.found]
    # The 8 x 6 inner-corner grid is symmetric under a half turn: keep one orientation
    # (board x axis pointing along the image x axis).
    fixed = []
    for F, T in pairs:
        if T[0, 0] < 0:
            flip = np.diag([-1.0, -1.0, 1.0, 1.0])
            flip[:3, 3] = [(board.pattern[0] - 1) * board.square_size,
                           (board.pattern[1] - 1) * board.square_size, 0]  # fmt: skip
            T = T @ flip
        fixed.append((F, T))
    T_fc = hand_eye([p[0] for p in fixed], [p[1] for p in fixed])
    dt_mm, dr_deg = pose_error(T_fc, T_fc_true)
    return {
        "translation_error_mm": dt_mm,
        "rotation_error_deg": dr_deg,
        "n_views": len(fixed),
        "poses": n,
        "detection_rate": {"extra": len(fixed) / max(len(frames), 1)},
        "T_flange_camera": T_fc.tolist(),
        "ground_truth_T_flange_camera": T_fc_true.tolist(),
    }
