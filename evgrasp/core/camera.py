"""The camera model: one type for every camera evgrasp knows (presets, MuJoCo cameras,
calibration results and files, perception).

OpenCV convention: x right, y down, z forward; the centre of the top-left pixel is (0, 0);
distortion is OpenCV's radial (k1, k2) model, vector ``(k1, k2, p1, p2, k3)`` with p1 = p2 =
k3 = 0. ``T_flange_cam`` is the camera's pose in the flange (UR tool0) frame, when known.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


@dataclass(frozen=True)
class CameraModel:
    """A camera: image size, pinhole intrinsics, radial distortion, optional mounting pose.

    Attributes:
        width: Image width in [px].
        height: Image height in [px].
        fx: Focal length along x in [px].
        fy: Focal length along y in [px].
        cx: Principal point x in [px].
        cy: Principal point y in [px].
        skew: Skew term of K (0 for every camera here; calibration fixes it to 0).
        k1: Radial distortion k1.
        k2: Radial distortion k2.
        T_flange_cam: Pose of the camera frame in the flange frame, (4, 4), or None.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    skew: float = 0.0
    k1: float = 0.0
    k2: float = 0.0
    T_flange_cam: np.ndarray | None = field(default=None, compare=False, repr=False)

    @classmethod
    def from_matrix(
        cls,
        K: np.ndarray,
        dist: np.ndarray | None,
        width: int,
        height: int,
        T_flange_cam: np.ndarray | None = None,
    ) -> CameraModel:
        """From an OpenCV camera matrix (3, 3) and distortion vector (k1, k2, ...)."""
        d = np.zeros(2) if dist is None else np.asarray(dist, dtype=float).ravel()
        return cls(int(width), int(height), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]),
                   float(K[1, 2]), float(K[0, 1]), float(d[0]) if d.size else 0.0,
                   float(d[1]) if d.size > 1 else 0.0, T_flange_cam)  # fmt: skip

    @property
    def K(self) -> np.ndarray:
        """Camera matrix. Shape (3, 3)."""
        return np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist(self) -> np.ndarray:
        """OpenCV distortion vector (k1, k2, p1, p2, k3). Shape (5,)."""
        return np.array([self.k1, self.k2, 0.0, 0.0, 0.0])

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape (H, W)."""
        return (self.height, self.width)

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Pinhole projection (no distortion) of points in the camera frame. (N, 3) -> (N, 2)."""
        p = np.atleast_2d(np.asarray(points_cam, dtype=float))
        return np.stack(
            [self.fx * p[:, 0] / p[:, 2] + self.cx, self.fy * p[:, 1] / p[:, 2] + self.cy], axis=1
        )

    def with_pose(self, T_flange_cam: np.ndarray | None) -> CameraModel:
        """The same camera mounted at ``T_flange_cam`` (4, 4)."""
        return replace(self, T_flange_cam=T_flange_cam)

    def resized(self, width: int, height: int) -> CameraModel:
        """The camera of the image resized to ``width`` x ``height`` (pixel centres stay at
        integer coordinates); distortion is unchanged in normalised coordinates."""
        sx, sy = width / self.width, height / self.height
        return replace(self, width=int(width), height=int(height), fx=self.fx * sx,
                       fy=self.fy * sy, cx=(self.cx + 0.5) * sx - 0.5,
                       cy=(self.cy + 0.5) * sy - 0.5, skew=self.skew * sx)  # fmt: skip

    def as_dict(self) -> dict[str, float]:
        """The intrinsics as plain numbers (fx, fy, cx, cy, skew, k1, k2)."""
        return {k: float(getattr(self, k)) for k in ("fx", "fy", "cx", "cy", "skew", "k1", "k2")}
