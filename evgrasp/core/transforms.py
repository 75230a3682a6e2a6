"""Rigid transforms: one convention per name. 4x4 homogeneous matrices ``T_a_b`` map points in
frame b to frame a (``p_a = T_a_b @ p_b``); positions in [m], angles in [rad].

* :func:`pose_from_rotvec`: RTDE pose ``(x, y, z, rx, ry, rz)`` (rotation vector) -> T.
* :func:`pose_from_quat`: ``(x, y, z, qw, qx, qy, qz)`` (MuJoCo's scalar-first quaternion) -> T.
* :func:`site_pose_world`: a MuJoCo site's pose in the world (the UR base frame) from a model
  and its data, without importing MuJoCo here.
"""

from __future__ import annotations

import numpy as np

from evgrasp.core.errors import EvgraspError


def rotation_from_rotvec(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector ``w`` [rad] (Rodrigues). Shape (3,) -> (3, 3)."""
    w = np.asarray(w, dtype=float)
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3)
    k = w / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def rotation_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion ``(w, x, y, z)`` (normalised here). Shape (4,) -> (3, 3)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose_from_rotvec(pose: np.ndarray | list[float]) -> np.ndarray:
    """4x4 transform of an RTDE pose ``(x, y, z, rx, ry, rz)`` (UR base frame)."""
    T = np.eye(4)
    T[:3, :3] = rotation_from_rotvec(np.asarray(pose[3:6], dtype=float))
    T[:3, 3] = pose[:3]
    return T


def pose_from_quat(pose7: np.ndarray | list[float]) -> np.ndarray:
    """4x4 transform of ``(x, y, z, qw, qx, qy, qz)``."""
    T = np.eye(4)
    T[:3, :3] = rotation_from_quat(np.asarray(pose7[3:7], dtype=float))
    T[:3, 3] = pose7[:3]
    return T


def site_pose_world(model, data, site: str) -> np.ndarray:
    """Pose of MuJoCo site ``site`` in the world frame. Shape (4, 4).

    Args:
        model: A ``mujoco.MjModel``.
        data: Its ``mujoco.MjData`` after kinematics.
        site: Site name.
    """
    try:
        sid = model.site(site).id
    except KeyError:
        raise EvgraspError(f"site {site!r} is not in the model") from None
    T = np.eye(4)
    T[:3, :3] = data.site_xmat[sid].reshape(3, 3)
    T[:3, 3] = data.site_xpos[sid]
    return T
