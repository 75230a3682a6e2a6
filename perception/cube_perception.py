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
        """Median z [m] of depth points within ``radius`` of ``xy`` (the sponge under glass).

        ``depth``: Shape (H, W) in [m], 0 = invalid; ``T_world_depth``: the depth camera's pose
        (OpenCV convention) in the base frame; ``xy``: Shape (2,) in [m]."""
        K = self.depth_cam.K
        valid = depth > 0
        if not valid.any():
            return self.support_z
        # World x, y of every pixel on the grid (no point cloud of the whole image): each is
        # ``d * (R[:2] @ ray) + t[:2]``, the ray's terms separable in u and v.
        h, w = depth.shape
        ru = (np.arange(w) - K[0, 2]) / K[0, 0]
        rv = (np.arange(h) - K[1, 2]) / K[1, 1]
        R, t = T_world_depth[:3, :3], T_world_depth[:3, 3]
        d = depth.astype(np.float64)
        dx = d * (R[0, 0] * ru[None, :] + (R[0, 1] * rv + R[0, 2])[:, None]) + (t[0] - xy[0])
        dy = d * (R[1, 0] * ru[None, :] + (R[1, 1] * rv + R[1, 2])[:, None]) + (t[1] - xy[1])
        near = valid & (dx * dx + dy * dy < radius * radius)
        v, u = np.nonzero(near)
        if v.size < 20:
            return self.support_z
        z = depth[v, u] * (R[2, 0] * ru[u] + R[2, 1] * rv[v] + R[2, 2]) + t[2]
        return float(np.median(z))
