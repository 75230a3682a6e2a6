"""Calibration files: OpenCV FileStorage YAML and ROS ``camera_info`` YAML (written atomically)."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from evgrasp.core.camera import CameraModel
from evgrasp.core.files import atomic_path
from evgrasp.perception.errors import PerceptionError


def write_opencv_yaml(path: str | os.PathLike, intr: CameraModel, width: int, height: int,
                      rms_px: float | None = None, T_flange_camera: np.ndarray | None = None,
                      ) -> Path:  # fmt: skip
    """``camera_matrix``, ``distortion_coefficients``, size, RMS and optional hand-eye 4x4."""
    p = Path(path)
    with atomic_path(p, ".yaml") as tmp:
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
        fs.write("image_width", int(width))
        fs.write("image_height", int(height))
        fs.write("camera_matrix", intr.K)
        fs.write("distortion_coefficients", intr.dist.reshape(1, 5))
        fs.write("skew_fixed_zero", 1)
        if rms_px is not None:
            fs.write("rms_reprojection_error_px", float(rms_px))
        if T_flange_camera is not None:
            fs.write("T_flange_camera", np.asarray(T_flange_camera, dtype=np.float64))
        fs.release()
    return p


def read_opencv_yaml(path: str | os.PathLike) -> tuple[CameraModel, int, int, np.ndarray | None]:
    """(intrinsics, width, height, T_flange_camera or None) from :func:`write_opencv_yaml`."""
    p = Path(path)
    if not p.is_file():
        raise PerceptionError(f"calibration file {path!r} does not exist")
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    try:
        K = fs.getNode("camera_matrix").mat()
        D = fs.getNode("distortion_coefficients").mat()
        w = int(fs.getNode("image_width").real())
        h = int(fs.getNode("image_height").real())
        T = fs.getNode("T_flange_camera").mat()
    finally:
        fs.release()
    if K is None or D is None or K.shape != (3, 3):
        raise PerceptionError(f"{path}: not an evgrasp/OpenCV calibration file (no camera_matrix)")
    d = D.ravel()
    intr = CameraModel.from_matrix(K, d, w, h)
    return intr, w, h, T if T is not None and T.shape == (4, 4) else None


def read_rms(path: str | os.PathLike) -> float | None:
    """The ``rms_reprojection_error_px`` of a calibration file, or None if it has none."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        node = fs.getNode("rms_reprojection_error_px")
        return None if node.empty() else float(node.real())
    finally:
        fs.release()


def write_ros_camera_info(path: str | os.PathLike, intr: CameraModel, width: int, height: int,
                          camera_name: str = "event_camera") -> Path:  # fmt: skip
    """ROS ``camera_info`` YAML (plumb_bob), as camera_calibration_parsers reads it."""

    def mat(rows: int, cols: int, values) -> str:
        data = ", ".join(f"{float(v):.10g}" for v in np.ravel(values))
        return f"\n  rows: {rows}\n  cols: {cols}\n  data: [{data}]"

    P = np.hstack([intr.K, np.zeros((3, 1))])
    text = (
        f"image_width: {int(width)}\nimage_height: {int(height)}\ncamera_name: {camera_name}\n"
        f"camera_matrix:{mat(3, 3, intr.K)}\ndistortion_model: plumb_bob\n"
        f"distortion_coefficients:{mat(1, 5, intr.dist)}\n"
        f"rectification_matrix:{mat(3, 3, np.eye(3))}\nprojection_matrix:{mat(3, 4, P)}\n"
    )
    p = Path(path)
    with atomic_path(p, ".yaml") as tmp:
        tmp.write_text(text)
    return p
