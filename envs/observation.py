"""The observation pose: the event camera straight down above the sponge, and the fallback
pose beside it; and a smooth joint move for scripted simulations."""

from __future__ import annotations

import mujoco
import numpy as np

from evgrasp.assets.arm import HOME_Q, arm_actuator_indices
from evgrasp.controllers.pose_ik import solve_pose
from evgrasp.envs.cameras import camera_to_flange
from evgrasp.envs.scene import SPONGE_SIZE

OBSERVATION_HEIGHT = 0.36
"""Event camera height above the sponge top at the observation pose, [m]."""
FALLBACK_OFFSET = (0.04, -0.03)
"""Second observation: the camera shifted by this (x, y) in [m] when the first one fails."""


def observation_pose(model: mujoco.MjModel, offset_xy=(0.0, 0.0)) -> np.ndarray:
    """Joint targets putting the event camera straight down above the sponge. (6,) [rad]."""
    sponge = model.body("sponge").pos
    T_cam = np.eye(4)
    T_cam[:3, :3] = np.diag([1.0, -1.0, -1.0])  # OpenCV: z down, image x = world x
    T_cam[:3, 3] = [sponge[0] + offset_xy[0], sponge[1] + offset_xy[1],
                    SPONGE_SIZE[2] + OBSERVATION_HEIGHT]  # fmt: skip
    T_fc = camera_to_flange(model, "event_camera")
    return solve_pose(model, T_cam @ np.linalg.inv(T_fc), HOME_Q)


def servo_to(
    model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray, duration: float = 2.0
) -> None:
    """Stream a smooth joint trajectory to the position servos, then hold still."""
    act = arm_actuator_indices(model)
    q0 = data.ctrl[act].copy()
    n = int(duration / model.opt.timestep)
    for i in range(n):
        s = min(1.0, (i + 1) / (0.75 * n))
        data.ctrl[act] = q0 + (q - q0) * s * s * (3 - 2 * s)
        mujoco.mj_step(model, data)


def observation_poses(model: mujoco.MjModel) -> list[np.ndarray]:
    """The first and the fallback observation joint poses. Each (6,) [rad]."""
    return [observation_pose(model), observation_pose(model, FALLBACK_OFFSET)]
