"""Event frame + depth + robot pose -> cube pose in the UR base frame (for the grasp policy)."""

from __future__ import annotations

import cv2
import numpy as np

from evgrasp.core.camera import CameraModel
from evgrasp.perception.cube_detection import (
    CubeDetection,
    CubePose,
    detect_cube,
    localise,
    silhouette_mask,
)


class CubePerception:
    """Detect and localise the transparent cube from one static observation.

    Args:
        event: Event camera model.
        depth: Depth camera model (depth sees the sponge through the cube), or None.
        cube_size: Cube edge [m].
        support_z: Fallback height of the supporting surface [m] when depth is missing.
    """

    def __init__(self, event: CameraModel, depth: CameraModel | None, cube_size: float,
                 support_z: float) -> None:  # fmt: skip
        self.event, self.depth_cam, self.size, self.support_z = event, depth, cube_size, support_z

    def locate(self, counts: np.ndarray, window_s: float, depth: np.ndarray | None,
               T_base_flange: np.ndarray) -> tuple[CubeDetection, CubePose | None]:  # fmt: skip
        """Never raises for bad frames: returns (detection with reason, None)."""
        e = self.event
        T = T_base_flange @ e.T_flange_cam
        centre = np.array([T[0, 3], T[1, 3], self.support_z + self.size / 2])
        expected = float(silhouette_mask(centre, 0.3, self.size, e.K, e.dist, T, e.shape).sum())
        det = detect_cube(counts, window_s, expected_area_px=expected, shape=e.shape)
        if not det.found:
            return det, None
        pt = cv2.undistortPoints(np.array([[det.centroid_px]], np.float64), e.K, e.dist).reshape(2)
        ray = T[:3, :3] @ np.array([pt[0], pt[1], 1.0])
        guess = (T[:3, 3] + (self.support_z - T[2, 3]) / ray[2] * ray)[:2]
        z = self.support_z
        if depth is not None and self.depth_cam is not None:
            z = self.surface_height(depth, T_base_flange @ self.depth_cam.T_flange_cam, guess)
        try:
            return det, localise(det, z, self.size, e.K, e.dist, T)
        except ValueError as exc:
            return CubeDetection(False, str(exc)), None

    def surface_height(self, depth: np.ndarray, T_world_depth: np.ndarray, xy: np.ndarray,
                       radius: float = 0.02) -> float:  # fmt: skip
        """Median z [m] of depth points within ``radius`` of ``xy`` (the sponge under glass)."""
        K = self.depth_cam.K
        v, u = np.nonzero(depth > 0)
        if v.size == 0:
            return self.support_z
        d = depth[v, u]
        pc = np.stack([(u - K[0, 2]) / K[0, 0] * d, (v - K[1, 2]) / K[1, 1] * d, d], axis=1)
        pts = pc @ T_world_depth[:3, :3].T + T_world_depth[:3, 3]
        near = np.linalg.norm(pts[:, :2] - xy, axis=1) < radius
        if near.sum() < 20:
            return self.support_z
        return float(np.median(pts[near, 2]))
