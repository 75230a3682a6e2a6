"""Event frame + depth + robot pose -> a known object's pose in the UR base frame.

:class:`ObjectPerception` is :class:`~evgrasp.perception.cube_perception.CubePerception` for any
kind of :mod:`evgrasp.perception.object_shapes` (the policy's
:class:`~evgrasp.controllers.interfaces.CubeLocator`); the cube keeps its own detector.
"""

from __future__ import annotations

import cv2
import numpy as np

from evgrasp.core.camera import CameraModel
from evgrasp.perception.cube_detection import CubeDetection
from evgrasp.perception.cube_perception import CubePerception
from evgrasp.perception.object_detection import (
    ObjectPose,
    detect_object,
    localise_object,
    object_points,
    project_silhouette,
)
from evgrasp.perception.object_shapes import ObjectShape


class ObjectPerception(CubePerception):
    """Detect and localise a transparent object of known kind and size from one static view.

    Args:
        event: Event camera model (with its pose on the flange).
        depth: Depth camera model (it sees the sponge through the object), or None.
        shape: The object's kind and size.
        support_z: Fallback height of the supporting surface [m] when depth is missing.
    """

    def __init__(self, event: CameraModel, depth: CameraModel | None, shape: ObjectShape,
                 support_z: float) -> None:  # fmt: skip
        super().__init__(event, depth, shape.width, support_z)
        self.shape = shape

    def expected_area(self, T_world_cam: np.ndarray) -> float:
        """Silhouette area [px] of the object below the camera, on the fallback support."""
        e = self.event
        centre = np.array([T_world_cam[0, 3], T_world_cam[1, 3],
                           self.support_z + self.shape.height_z / 2])  # fmt: skip
        pts = object_points(self.shape, centre, 0.3)
        return float(project_silhouette(pts, e.K, e.dist, T_world_cam, e.shape).sum())

    def locate(self, counts: np.ndarray, window_s: float, depth: np.ndarray | None,
               T_base_flange: np.ndarray) -> tuple[CubeDetection, ObjectPose | None]:  # fmt: skip
        """Never raises for bad frames: returns (detection with reason, None)."""
        e = self.event
        T = T_base_flange @ e.T_flange_cam
        det = detect_object(counts, window_s, expected_area_px=self.expected_area(T),
                            shape=e.shape)  # fmt: skip
        if not det.found:
            return det, None
        z = self.support_height(det, T, depth, T_base_flange)
        try:
            return det, localise_object(det, z, self.shape, e.K, e.dist, T)
        except ValueError as exc:
            return CubeDetection(False, str(exc)), None

    def support_height(self, det: CubeDetection, T_world_cam: np.ndarray,
                       depth: np.ndarray | None, T_base_flange: np.ndarray) -> float:  # fmt: skip
        """Height of the support under the detected hole [m]: the depth camera's median
        through the object, or the fallback ``support_z``."""
        e, T = self.event, T_world_cam
        pt = cv2.undistortPoints(np.array([[det.centroid_px]], np.float64), e.K, e.dist)
        pt = pt.reshape(2)
        ray = T[:3, :3] @ np.array([pt[0], pt[1], 1.0])
        guess = (T[:3, 3] + (self.support_z - T[2, 3]) / ray[2] * ray)[:2]
        if depth is None or self.depth_cam is None:
            return self.support_z
        return self.surface_height(depth, T_base_flange @ self.depth_cam.T_flange_cam, guess)
