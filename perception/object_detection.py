"""Transparent objects of any known kind in static event frames, and their pose in the base frame.

The static-event principle of :mod:`evgrasp.perception.cube_detection` holds for any shape: on
the black sponge a transparent object is an event-poor hole in the dense event field. The
sponge and its holes are segmented the same way (:func:`segment_holes`, Algorithm 1); what
changes per kind is which hole is the object and how its pose is fitted:

1. A candidate hole is filled (a glass's hole can be a ring: its walls and base darken the
   field more than its open middle), must have the area the known object would have at the
   support's height (0.4-2.2x), be convex (area / convex-hull area >= 0.8) and darker than its
   surroundings (relative contrast >= 0.3).
2. Its mask is re-segmented on a lightly smoothed rate (sharper edges).
3. Localisation (:func:`localise_object`): with the support height from the depth camera
   (which sees the sponge through the object), intrinsics, distortion and camera pose, the
   object's (x, y) and, where the shape has one, its yaw are fitted so that the projected
   silhouette (convex hull of :meth:`ObjectShape.hull_points`) best overlaps the hole
   (pattern search on the IoU).

Assumptions: known kind and size, object resting on the sponge as its kind says, camera looking
down at it. Bad frames give ``found=False`` with a reason, never an exception.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from evgrasp.perception.cube_detection import (
    CubeDetection,
    _fine_mask,
    _hough_angle,
    refine_pose,
    segment_holes,
)
from evgrasp.perception.object_shapes import ObjectShape


@dataclass
class ObjectPose:
    """An object's pose in the UR base frame.

    Attributes:
        shape: Its kind and size.
        position: Bounding-box centre (3,) in [m].
        yaw: Rotation about base z in [rad], modulo the shape's symmetry (0 for round shapes).
        iou: Overlap of the fitted silhouette with the detected hole.
    """

    shape: ObjectShape
    position: np.ndarray
    yaw: float
    iou: float

    @property
    def grasp_position(self) -> np.ndarray:
        """Where the TCP closes on the object, (3,) [m] in the base frame."""
        return np.asarray(self.position, dtype=float) + self.shape.grasp_offset()

    @property
    def grasp_yaw(self) -> float:
        """Direction the fingers close along, [rad] about base z in [-pi/2, pi/2): the object's
        x axis, either way round (the parallel gripper is symmetric under a half turn; the
        smaller turn of the wrist keeps the approach within the arm's reach)."""
        return closing_yaw(self.yaw)


def closing_yaw(yaw: float) -> float:
    """A closing direction [rad] modulo pi, in [-pi/2, pi/2)."""
    return float((yaw + math.pi / 2) % math.pi - math.pi / 2)


def rotation_z(yaw: float) -> np.ndarray:
    """Rotation about z by ``yaw`` [rad]. Shape (3, 3)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def project_silhouette(points_world: np.ndarray, K: np.ndarray, dist: np.ndarray,
                       T_world_cam: np.ndarray, shape: tuple[int, int]) -> np.ndarray:  # fmt: skip
    """Mask of the convex hull of ``points_world`` (N, 3) [m] in the (distorted) image.
    (H, W) uint8."""
    T = np.linalg.inv(T_world_cam)
    rvec, _ = cv2.Rodrigues(T[:3, :3])
    uv, _ = cv2.projectPoints(points_world.astype(np.float64), rvec, T[:3, 3], K, dist)
    hull = cv2.convexHull(uv.reshape(-1, 2).astype(np.float32))
    mask = np.zeros(shape, np.uint8)
    cv2.fillConvexPoly(mask, np.round(hull.reshape(-1, 2) * 8).astype(np.int32), 1, shift=3)
    return mask


def object_points(shape: ObjectShape, position: np.ndarray, yaw: float) -> np.ndarray:
    """The hull points of ``shape`` at bounding-box centre ``position`` [m] and ``yaw`` [rad]
    in the world. Shape (N, 3)."""
    return shape.hull_points() @ rotation_z(yaw).T + np.asarray(position, dtype=float)


def detect_object(counts: np.ndarray, window_s: float, expected_area_px: float | None = None,
                  shape: tuple[int, int] | None = None,
                  min_solidity: float = 0.8) -> CubeDetection:  # fmt: skip
    """Find a convex object's hole in an accumulated frame, (H, W) or (2, H, W) counts over
    ``window_s`` [s]. ``expected_area_px``: the silhouette area the object should have (None:
    any hole over 80 px). The result's ``angle_deg`` is the dominant edge direction modulo
    90 deg (meaningful for straight-edged shapes only)."""
    frame = segment_holes(counts, window_s, shape)
    if isinstance(frame, CubeDetection):
        return frame
    rate, inside = frame.rate, frame.inside
    hn, hl, hs, _ = cv2.connectedComponentsWithStats(frame.holes, connectivity=4)
    best = None
    for k in range(1, hn):
        if hs[k, cv2.CC_STAT_AREA] < 80:
            continue
        mask = _filled((hl == k).astype(np.uint8))
        area = float(mask.sum())
        if expected_area_px is not None and not (
            0.4 * expected_area_px <= area <= 2.2 * expected_area_px
        ):
            continue
        cnts, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        contour = max(cnts, key=cv2.contourArea)
        hull_area = cv2.contourArea(cv2.convexHull(contour))
        solidity = area / hull_area if hull_area > 0 else 0.0
        if solidity < min_solidity:
            continue
        dark = mask & (hl == k)
        ring = (cv2.dilate(mask, np.ones((9, 9), np.uint8)) - mask) & inside
        outside = rate[ring > 0].mean() if ring.any() else rate.mean()
        contrast = (outside - rate[dark > 0].mean()) / max(outside, 1e-9)
        if contrast < 0.3:
            continue
        score = contrast * solidity
        if best is None or score > best[0]:
            best = (score, mask, contour, area)
    if best is None:
        return CubeDetection(False, "no object-sized event-poor hole inside the sponge")
    score, mask, contour, area = best
    mask = _filled(_fine_mask(frame.counts / window_s, mask, inside))
    rect = cv2.minAreaRect(contour)
    angle = _hough_angle(mask, rect[2])
    return CubeDetection(True, "", cv2.boxPoints(rect), (float(rect[0][0]), float(rect[0][1])),
                         angle, float(np.clip(score, 0, 1)), mask.astype(bool), area,
                         frame.outline, False)  # fmt: skip


def _filled(mask: np.ndarray) -> np.ndarray:
    """The region inside the outer contours of ``mask`` (uint8 0/1)."""
    cnts, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    out = np.zeros(mask.shape, np.uint8)
    cv2.drawContours(out, cnts, -1, 1, thickness=cv2.FILLED)
    return out


def localise_object(det: CubeDetection, z_support: float, shape: ObjectShape, K: np.ndarray,
                    dist: np.ndarray, T_world_cam: np.ndarray) -> ObjectPose:  # fmt: skip
    """Fit the object's (x, y[, yaw]) to the detected hole; ``z_support`` [m] from depth."""
    if not det.found or det.mask is None or det.centroid_px is None:
        raise ValueError("localise_object needs a found detection")
    size = det.mask.shape
    z = z_support + shape.height_z / 2
    T = T_world_cam
    pt = cv2.undistortPoints(np.array([[det.centroid_px]], np.float64), K, dist).reshape(2)
    ray = T[:3, :3] @ np.array([pt[0], pt[1], 1.0])
    # The hole's centroid lies between the object's bottom and top: start at mid height.
    xy = (T[:3, 3] + (z - T[2, 3]) / ray[2] * ray)[:2]
    target = det.mask.astype(bool)
    ys, xs = np.nonzero(target)
    y0, y1 = max(ys.min() - 20, 0), min(ys.max() + 20, size[0])
    x0, x1 = max(xs.min() - 20, 0), min(xs.max() + 20, size[1])
    tgt = target[y0:y1, x0:x1]
    period = shape.yaw_period

    def iou(p: np.ndarray) -> float:
        yaw = p[2] if period is not None else 0.0
        pts = object_points(shape, np.array([p[0], p[1], z]), yaw)
        m = project_silhouette(pts, K, dist, T, size)[y0:y1, x0:x1].astype(bool)
        union = np.count_nonzero(m | tgt)
        return np.count_nonzero(m & tgt) / union if union else 0.0

    n = 3 if period is not None else 2
    best = np.array([xy[0], xy[1], 0.0])
    if period is not None:
        cam_yaw = math.atan2(T[1, 0], T[0, 0])
        a = math.radians(det.angle_deg or 0.0) + cam_yaw
        # The edge angle is modulo 90 deg; a prism's yaw is modulo 180 deg: try each branch.
        branches = np.arange(0.0, period, math.pi / 2)
        cands = [(a + b) % period for b in branches] + [(-a + b) % period for b in branches]
        best = max((np.array([xy[0], xy[1], c]) for c in cands), key=iou)
    best, best_val = refine_pose(iou, best, iou(best), n)
    yaw = float(best[2] % period) if period is not None else 0.0
    return ObjectPose(shape, np.array([best[0], best[1], z]), yaw, float(best_val))
