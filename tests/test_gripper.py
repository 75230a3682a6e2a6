"""Grasp the cube with scripted joint targets, lift 0.2 m, move at 0.5 m/s: slip <= 2 mm."""

from __future__ import annotations

import mujoco
import numpy as np

from evgrasp.envs import SceneOptions, build_scene
from evgrasp.envs.scene import HOME_Q, arm_actuator_indices, reset_home

from helpers import solve_ik, top_down_rotation


def _cube_in_tcp(data: mujoco.MjData) -> np.ndarray:
    R = data.site("tcp").xmat.reshape(3, 3)
    return R.T @ (data.body("cube").xpos - data.site("tcp").xpos)


def test_grasp_lift_and_fast_move_without_slip() -> None:
    yaw = 0.3
    model = build_scene(SceneOptions(cube_yaw=yaw, cube_xy=(0.03, -0.02)))
    data = mujoco.MjData(model)
    reset_home(model, data)
    act, grip = arm_actuator_indices(model), model.actuator("gripper").id
    dt = model.opt.timestep
    cube = data.body("cube").xpos.copy()
    R = top_down_rotation(yaw)

    def move_joints(q_target: np.ndarray, duration: float, command: float) -> None:
        q_start = data.ctrl[act].copy()
        n = int(duration / dt)
        for i in range(n):
            s = (i + 1) / n
            data.ctrl[act] = q_start + (q_target - q_start) * s * s * (3 - 2 * s)
            data.ctrl[grip] = command
            mujoco.mj_step(model, data)

    q_pre = solve_ik(model, HOME_Q, "tcp", cube + [0, 0, 0.12], R)
    move_joints(q_pre, 1.5, 0)
    q_grasp = solve_ik(model, q_pre, "tcp", cube, R)
    move_joints(q_grasp, 1.0, 0)
    move_joints(q_grasp, 0.8, 255)  # close
    rel_before = _cube_in_tcp(data)
    q_up = solve_ik(model, q_grasp, "tcp", cube + [0, 0, 0.2], R)
    move_joints(q_up, 1.0, 255)
    assert data.body("cube").xpos[2] > cube[2] + 0.19, "cube was not lifted 0.2 m"

    # Straight line at 0.5 m/s for 0.3 m, joint targets streamed every step.
    start, q = cube + [0, 0, 0.2], q_up
    for i in range(int(0.8 / dt)):
        x = min(0.5 * (i + 1) * dt, 0.3)
        q = solve_ik(model, q, "tcp", start + [x, 0, 0], R, iters=3)
        data.ctrl[act] = q
        mujoco.mj_step(model, data)
    move_joints(q, 0.3, 255)
    slip = np.linalg.norm(_cube_in_tcp(data) - rel_before)
    assert data.body("cube").xpos[0] > cube[0] + 0.29, "the move did not happen"
    print(f"slip {slip * 1e3:.3f} mm")
    assert slip <= 0.002, f"cube slipped {slip * 1e3:.2f} mm"
