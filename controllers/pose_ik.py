"""Pose inverse kinematics with mink (offline: joint targets for a desired frame pose).

Used to plan static poses (calibration views, observation poses). The streaming IK controller
of the grasp policy builds on the same tasks.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np

from evgrasp.assets.arm import arm_qpos_indices
from evgrasp.controllers.errors import ControllerError


def solve_pose(
    model: mujoco.MjModel,
    T_world_target: np.ndarray,
    q0: np.ndarray,
    frame: str = "flange",
    frame_type: str = "site",
    iters: int = 300,
    tol_pos: float = 1e-5,
    tol_rot: float = 1e-4,
) -> np.ndarray:
    """Arm joint angles [rad] (UR order, shape (6,)) putting ``frame`` at ``T_world_target``.

    Raises :class:`ControllerError` when the pose is not reached within tolerance (position in
    [m], rotation in [rad]).
    """
    qa = arm_qpos_indices(model)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id) if model.nkey else None
    data.qpos[qa] = q0
    cfg = mink.Configuration(model, data.qpos.copy())
    task = mink.FrameTask(frame, frame_type, position_cost=1.0, orientation_cost=1.0)
    task.set_target(mink.SE3.from_matrix(np.asarray(T_world_target, dtype=float)))
    limits = [mink.ConfigurationLimit(model)]
    for _ in range(iters):
        err = task.compute_error(cfg)
        if np.linalg.norm(err[:3]) < tol_pos and np.linalg.norm(err[3:]) < tol_rot:
            break
        v = mink.solve_ik(cfg, [task], 0.05, "daqp", damping=1e-6, limits=limits)
        cfg.integrate_inplace(v, 0.05)
    err = task.compute_error(cfg)
    if np.linalg.norm(err[:3]) > 1e-3 or np.linalg.norm(err[3:]) > 1e-2:
        raise ControllerError(
            f"pose not reachable for {frame}: residual {np.linalg.norm(err[:3]) * 1e3:.1f} mm, "
            f"{np.degrees(np.linalg.norm(err[3:])):.2f} deg"
        )
    return cfg.q[qa].copy()
