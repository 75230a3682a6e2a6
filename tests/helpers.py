"""Test helpers: a small damped-least-squares IK used where the tests need joint targets
independently of evgrasp's controllers, and random byte damage of event files."""

from __future__ import annotations

import mujoco
import numpy as np

from evgrasp.envs.scene import arm_dof_indices, arm_qpos_indices


def top_down_rotation(yaw: float) -> np.ndarray:
    """Tool frame pointing down (z = -world z), fingers closing along (cos yaw, sin yaw, 0)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


def solve_ik(
    model: mujoco.MjModel,
    q0: np.ndarray,
    site: str,
    pos: np.ndarray,
    rot: np.ndarray,
    iters: int = 200,
) -> np.ndarray:
    """Arm joint angles that put ``site`` at (pos, rot). Shape (6,)."""
    data = mujoco.MjData(model)
    qa, va = arm_qpos_indices(model), arm_dof_indices(model)
    q = np.array(q0, dtype=float)
    sid = model.site(site).id
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    for _ in range(iters):
        data.qpos[qa] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        err_p = pos - data.site_xpos[sid]
        R = data.site_xmat[sid].reshape(3, 3)
        quat_err = np.zeros(4)
        mujoco.mju_mat2Quat(quat_err, (rot @ R.T).ravel())
        err_r = np.zeros(3)
        mujoco.mju_quat2Vel(err_r, quat_err, 1.0)
        err = np.concatenate([err_p, err_r])
        if np.linalg.norm(err) < 1e-9:
            break
        mujoco.mj_jacSite(model, data, jp, jr, sid)
        J = np.vstack([jp[:, va], jr[:, va]])
        q += J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), err)
    return q


def damage_outcomes(path, good: bytes, rng, cases: int, max_flips: int = 3) -> set[str]:
    """Read ``path`` after overwriting 1..``max_flips`` random bytes of ``good``, ``cases``
    times: {"read", "error"} seen (an EventError is the only failure allowed; anything else
    propagates and fails the test)."""
    import warnings

    from evgrasp.perception.events import EventError
    from evgrasp.perception.events.io import EventFileWarning, read_events

    seen = set()
    for _ in range(cases):
        bad = bytearray(good)
        for i in rng.integers(0, len(bad), int(rng.integers(1, max_flips + 1))):
            bad[i] = int(rng.integers(0, 256))
        path.write_bytes(bytes(bad))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", EventFileWarning)
                read_events(path)
            seen.add("read")
        except EventError:
            seen.add("error")
    return seen
