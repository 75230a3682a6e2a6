"""Camera intrinsics and extrinsics of MuJoCo cameras, in OpenCV convention.

OpenCV camera frame: x right, y down, z forward (out of the lens). A MuJoCo camera frame has x
right, y up and looks down its -z axis, so ``R_cv = R_mj @ diag(1, -1, -1)``.

MuJoCo describes a camera with ``resolution``, ``sensorsize`` (in [m]), ``focal`` (in [m]) and
``principal`` (an offset of the principal point from the sensor centre, in [m]). Measured by
projecting rendered points (tests/test_cameras.py): ``cx = (W-1)/2 - px/pitch_x`` and
``cy = (H-1)/2 - py/pitch_y`` in OpenCV pixels (OpenCV puts pixel centres at integers, MuJoCo's
sensor centre is at W/2 in edge coordinates, hence the half pixel).
"""

from __future__ import annotations

import mujoco
import numpy as np

from evgrasp.core.camera import CameraModel
from evgrasp.core.transforms import site_pose_world
from evgrasp.envs.errors import SceneError

MJ_TO_CV = np.diag([1.0, -1.0, -1.0])
"""Rotation from a MuJoCo camera frame to the OpenCV camera frame (and back; it is symmetric)."""


def _camera_id(model: mujoco.MjModel, camera: str) -> int:
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cid < 0:
        raise SceneError(f"camera {camera!r} is not in the model")
    return cid


def camera_intrinsics(model: mujoco.MjModel, camera: str) -> CameraModel:
    """Intrinsics of a camera that was defined with ``sensorsize`` (as evgrasp's are)."""
    cid = _camera_id(model, camera)
    width, height = (int(v) for v in model.cam_resolution[cid])
    sensor = model.cam_sensorsize[cid]
    if sensor[0] <= 0 or sensor[1] <= 0:
        raise SceneError(f"camera {camera!r} has no sensorsize; evgrasp needs explicit intrinsics")
    fx_m, fy_m, px_m, py_m = model.cam_intrinsic[cid]
    pitch_x, pitch_y = sensor[0] / width, sensor[1] / height
    return CameraModel(
        width=width,
        height=height,
        fx=fx_m / pitch_x,
        fy=fy_m / pitch_y,
        cx=(width - 1) / 2 - px_m / pitch_x,
        cy=(height - 1) / 2 - py_m / pitch_y,
    )


def camera_pose_world(model: mujoco.MjModel, data: mujoco.MjData, camera: str) -> np.ndarray:
    """Pose of the OpenCV camera frame in the world (= UR base) frame. Shape (4, 4).

    Requires camera poses to be up to date (``mj_forward``, or ``mj_kinematics`` + ``mj_camlight``).
    """
    cid = _camera_id(model, camera)
    T = np.eye(4)
    T[:3, :3] = data.cam_xmat[cid].reshape(3, 3) @ MJ_TO_CV
    T[:3, 3] = data.cam_xpos[cid]
    return T


def camera_to_flange(model: mujoco.MjModel, camera: str) -> np.ndarray:
    """Pose of the OpenCV camera frame in the ``flange`` (UR tool0) frame. Shape (4, 4).

    Constant for eye-in-hand cameras; computed at the model's ``qpos0``.
    """
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    return np.linalg.inv(site_pose_world(model, data, "flange")) @ camera_pose_world(
        model, data, camera
    )


def world_to_pixels(
    intr: CameraModel, T_world_cam: np.ndarray, points_world: np.ndarray
) -> np.ndarray:
    """Project world points through a camera at pose ``T_world_cam``. (N, 3) -> (N, 2) [px]."""
    p = np.atleast_2d(np.asarray(points_world, dtype=float))
    T_cam_world = np.linalg.inv(T_world_cam)
    pc = p @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    return intr.project(pc)


def mounted_camera(
    model: mujoco.MjModel, camera: str, intrinsics: CameraModel | None = None
) -> CameraModel:
    """The camera model of MuJoCo camera ``camera`` with its pose in the flange frame:
    intrinsics from the model, or ``intrinsics`` (a sensor preset's, a calibration's)."""
    cam = intrinsics if intrinsics is not None else camera_intrinsics(model, camera)
    return cam.with_pose(camera_to_flange(model, camera))
