"""Transparent cube detection in static event frames, and its pose in the robot base frame.

On the black sponge the transparent cube returns more photons (its specular, partly reflecting
faces), so in a static accumulation it is an event-poor hole in a dense event field
(thesis chapter 5). Detection on an accumulated count frame:

1. Rate image = counts / window after a 3 x 3 median when the frame is dense (90th percentile
   >= DENSE_COUNTS): the few pixels with a large dark leak and the hot pixels fire tens of
   times more than their neighbours (on the table as on the sponge) and would otherwise
   dominate the blurred rate. A sparse frame (short window) is used as the binary frame the
   thesis printed (a median would erase its events); binary frames of long windows saturate
   on the sponge and lose the cube's edge where it overhangs the sponge (measured: 3.3 mm
   median error at 20 s, against 1.0 mm with the median). Algorithm 1's chapter-5 variant:
   Gaussian blur 15x15, closing 15x15, erosion 5x5.
2. Otsu threshold splits dense (sponge) from sparse; the sponge is the largest dense region, and
   candidate cubes are sparse regions fully enclosed by it (holes), so the table or the image
   border never count.
3. The candidate must have the area the known cube would have at the measured depth (0.4-2.2x)
   and be rectangular (area / minAreaRect area >= 0.7); ``cv2.HoughLinesP`` on its edges gives the
   dominant edge direction (modulo 90 deg), cross-checked with ``minAreaRect``.
4. Localisation (:func:`localise`): the cube rests on the sponge, whose height under the cube the
   depth camera measures THROUGH the glass; with known cube size, intrinsics, distortion and
   camera pose, (x, y, yaw) are fitted so that the projected silhouette of the cube (convex hull
   of its 8 vertices) best overlaps the detected hole (pattern search on the IoU).

Assumptions: known cube edge, cube resting flat on the sponge, camera looking down at it.
A result is never an exception for bad frames: empty, saturated or wrong-size frames give
``found=False`` with a reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np


@dataclass
class CubeDetection:
    """Image-space detection. Pixel coordinates in the (distorted) event image."""

    found: bool
    reason: str = ""
    corners_px: np.ndarray | None = None  # (4, 2) minAreaRect corners
    centroid_px: tuple[float, float] | None = None
    angle_deg: float | None = None  # in-plane edge angle modulo 90
    confidence: float = 0.0
    mask: np.ndarray | None = field(default=None, repr=False)
    area_px: float = 0.0
    observable: np.ndarray | None = field(default=None, repr=False)
    """Where the hole could be seen (inside the sponge's hull); None = everywhere."""
    clipped: bool = False
    """The hole touches the sponge's outline (the cube's silhouette may extend beyond it)."""


@dataclass
class CubePose:
    """Cube pose in the UR base frame: centre [m] and yaw [rad] modulo pi/2."""

    position: np.ndarray
    yaw: float
    iou: float


DENSE_COUNTS = 3
"""A frame whose 90th-percentile pixel has at least this many events is dense."""


def _enhance(rate: np.ndarray) -> np.ndarray:
    img = cv2.GaussianBlur(rate.astype(np.float32), (15, 15), 0)
    img = cv2.morphologyEx(img, cv2.MORPH_CLOSE, np.ones((15, 15), np.uint8))
    return cv2.erode(img, np.ones((5, 5), np.uint8))


@dataclass
class HoleFrame:
    """A frame segmented into sponge and holes (:func:`segment_holes`). All (H, W).

    Attributes:
        counts: Counts per pixel after the dense-frame median or the binary sparse frame.
        rate: Algorithm 1's enhanced rate image [events/s].
        holes: Sparse regions inside the sponge's hull (uint8 0/1), opened.
        inside: The sponge's hull, eroded (uint8 0/1).
        outline: The sponge's hull (bool).
        border: The hull's inner 5-pixel border (bool).
    """

    counts: np.ndarray
    rate: np.ndarray
    holes: np.ndarray
    inside: np.ndarray
    outline: np.ndarray
    border: np.ndarray


def segment_holes(counts: np.ndarray, window_s: float,
                  shape: tuple[int, int] | None = None) -> HoleFrame | CubeDetection:  # fmt: skip
    """Steps 1-2 of the detection on (H, W) or (2, H, W) counts over ``window_s`` [s]: the
    sponge and the sparse holes inside it, or a not-found :class:`CubeDetection` saying why."""
    try:
        c = np.asarray(counts, dtype=np.float64)
    except (TypeError, ValueError):
        return CubeDetection(False, "frame is not numeric")
    if c.ndim == 3:
        c = c.sum(axis=0)
    if c.ndim != 2 or min(c.shape) < 32:
        return CubeDetection(False, f"frame has unusable shape {c.shape}")
    if shape is not None and c.shape != tuple(shape):
        return CubeDetection(False, f"frame is {c.shape[1]}x{c.shape[0]}, expected "
                             f"{shape[1]}x{shape[0]}")  # fmt: skip
    if not np.all(np.isfinite(c)) or window_s <= 0:
        return CubeDetection(False, "frame has NaN/inf values or the window is not positive")
    if c.max() <= 0:
        return CubeDetection(False, "empty frame (no events)")
    if np.percentile(c, 90) >= DENSE_COUNTS:
        c = cv2.medianBlur(c.astype(np.float32), 3).astype(np.float64)
    else:  # a few events per pixel: the binary frame (a median would erase them)
        c = np.minimum(c, 1.0)
    rate = _enhance(c / window_s)
    lo, hi = np.percentile(rate, [2, 98])
    if hi - lo < 1e-6 or ((c > 0).mean() > 0.999 and np.ptp(rate) < 1e-3 * max(hi, 1e-9)):
        return CubeDetection(False, "frame has no contrast (saturated or uniform)")
    img8 = (255 * np.clip((rate - lo) / (hi - lo), 0, 1)).astype(np.uint8)
    _, dense = cv2.threshold(img8, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(dense, connectivity=4)
    if n < 2:
        return CubeDetection(False, "no dense (sponge-like) region")
    sponge_label = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    sponge = (labels == sponge_label).astype(np.uint8)
    # Candidates: sparse pixels inside the sponge's convex hull (a cube near the sponge's edge
    # still counts, the table around the sponge never does).
    filled = np.zeros_like(sponge)
    contours, _ = cv2.findContours(sponge, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    hull = cv2.convexHull(np.vstack(contours))
    cv2.fillConvexPoly(filled, hull, 1)
    outline = filled.astype(bool)
    filled = cv2.erode(filled, np.ones((5, 5), np.uint8))
    holes = (filled > 0) & (sponge == 0)
    # Opening drops thin sparse strips along the sponge's outline, which would otherwise join
    # a cube near the edge into one long non-rectangular region.
    holes = cv2.morphologyEx(holes.astype(np.uint8), cv2.MORPH_OPEN, np.ones((9, 9), np.uint8))
    border = (filled - cv2.erode(filled, np.ones((5, 5), np.uint8))).astype(bool)
    return HoleFrame(c, rate, holes, filled, outline, border)


def detect_cube(counts: np.ndarray, window_s: float, expected_area_px: float | None = None,
                shape: tuple[int, int] | None = None) -> CubeDetection:  # fmt: skip
    """Find the cube's hole in an accumulated frame, (H, W) or (2, H, W) counts over
    ``window_s`` seconds. ``expected_area_px``: silhouette area the cube should have."""
    frame = segment_holes(counts, window_s, shape)
    if isinstance(frame, CubeDetection):
        return frame
    c, rate, holes, filled = frame.counts, frame.rate, frame.holes, frame.inside
    outline, border = frame.outline, frame.border
    hn, hl, hs, _ = cv2.connectedComponentsWithStats(holes, connectivity=4)
    best = None
    for k in range(1, hn):
        area = float(hs[k, cv2.CC_STAT_AREA])
        if area < 80:
            continue
        if (
            expected_area_px is not None
            and not 0.4 * expected_area_px <= area <= 2.2 * expected_area_px
        ):
            continue
        mask = (hl == k).astype(np.uint8)
        cnts, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        rect = cv2.minAreaRect(max(cnts, key=cv2.contourArea))
        rect_area = rect[1][0] * rect[1][1]
        fill = area / rect_area if rect_area > 0 else 0.0
        # A hole cut by the sponge's outline (cube near the edge, its silhouette reaching the
        # table) is a clipped rectangle: a second chance with a lower fill, but only with
        # strong contrast; its pose is then fitted only where the sponge is seen.
        clipped = fill < 0.7
        if clipped and (fill < 0.55 or not np.any(mask & border)):
            continue
        inside = rate[mask > 0].mean()
        # Surroundings inside the sponge's hull only (the table beyond is event-poor too).
        ring = (cv2.dilate(mask, np.ones((9, 9), np.uint8)) - mask) & filled
        outside = rate[ring > 0].mean() if ring.any() else rate.mean()
        contrast = (outside - inside) / max(outside, 1e-9)
        score = contrast * fill
        if contrast < (0.45 if clipped else 0.3):
            continue
        if best is None or score > best[0]:
            best = (score, mask, rect, area, clipped)
    if best is None:
        return CubeDetection(False, "no cube-sized event-free hole inside the sponge")
    score, mask, rect, area, clipped = best
    mask = _fine_mask(c / window_s, mask, filled)
    angle = _hough_angle(mask, rect[2])
    corners = cv2.boxPoints(rect)
    return CubeDetection(True, "", corners, (float(rect[0][0]), float(rect[0][1])), angle,
                         float(np.clip(score, 0, 1)), mask.astype(bool), area, outline,
                         clipped)  # fmt: skip


def _fine_mask(rate: np.ndarray, coarse: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Re-segment the hole on a lightly smoothed rate image (sharper edges than Algorithm 1's
    output): threshold halfway between the hole's and its surroundings' mean rate."""
    roi = cv2.dilate(coarse, np.ones((25, 25), np.uint8)) > 0
    smooth = cv2.GaussianBlur(rate.astype(np.float32), (0, 0), 2.0)
    ring = roi & ~(cv2.dilate(coarse, np.ones((9, 9), np.uint8)) > 0) & (inside > 0)
    inner = cv2.erode(coarse, np.ones((9, 9), np.uint8)) > 0
    if ring.sum() < 20 or inner.sum() < 20:
        return coarse
    thr = 0.5 * (smooth[ring].mean() + smooth[inner].mean())
    cand = (roi & (smooth < thr)).astype(np.uint8)
    cand = cv2.morphologyEx(cand, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, lab, st, _ = cv2.connectedComponentsWithStats(cand, connectivity=4)
    if n < 2:
        return coarse
    k = 1 + int(np.argmax(st[1:, cv2.CC_STAT_AREA]))
    fine = (lab == k).astype(np.uint8)
    cnts, _ = cv2.findContours(fine, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    out = np.zeros_like(fine)
    cv2.drawContours(out, cnts, -1, 1, thickness=cv2.FILLED)
    return out


def _hough_angle(mask: np.ndarray, rect_angle: float) -> float:
    """Dominant edge direction modulo 90 deg from HoughLinesP, falling back to minAreaRect."""
    edges = cv2.Canny(mask * 255, 50, 150)
    lines = cv2.HoughLinesP(edges, 1, np.pi / 360, threshold=10, minLineLength=8, maxLineGap=3)
    if lines is None:
        return float(rect_angle % 90)
    ang = []
    w = []
    for x1, y1, x2, y2 in lines.reshape(-1, 4):
        ang.append(math.degrees(math.atan2(y2 - y1, x2 - x1)) % 90)
        w.append(math.hypot(x2 - x1, y2 - y1))
    # Circular mean with period 90 deg.
    a = np.radians(np.array(ang) * 4)
    mean = math.degrees(math.atan2(np.sum(np.sin(a) * w), np.sum(np.cos(a) * w))) / 4
    hough = mean % 90
    diff = (hough - rect_angle % 90 + 45) % 90 - 45
    return float(hough if abs(diff) < 10 else rect_angle % 90)


def cube_vertices(position: np.ndarray, yaw: float, size: float) -> np.ndarray:
    """The 8 vertices of a cube (centre, yaw about z) in the world. (8, 3)."""
    h = size / 2
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    corners = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    return corners @ R.T + position


def silhouette_mask(position, yaw, size, K, dist, T_world_cam, shape) -> np.ndarray:
    """Mask of the cube's projected silhouette in the (distorted) image. (H, W) uint8."""
    T = np.linalg.inv(T_world_cam)
    rvec, _ = cv2.Rodrigues(T[:3, :3])
    uv, _ = cv2.projectPoints(cube_vertices(position, yaw, size), rvec, T[:3, 3], K, dist)
    hull = cv2.convexHull(uv.reshape(-1, 2).astype(np.float32))
    mask = np.zeros(shape, np.uint8)
    cv2.fillConvexPoly(mask, np.round(hull.reshape(-1, 2) * 8).astype(np.int32), 1, shift=3)
    return mask


def localise(det: CubeDetection, z_bottom: float, size: float, K: np.ndarray, dist: np.ndarray,
             T_world_cam: np.ndarray) -> CubePose:  # fmt: skip
    """Fit the cube's (x, y, yaw) to the detected hole; ``z_bottom`` from depth [m]."""
    if not det.found or det.mask is None:
        raise ValueError("localise needs a found detection")
    shape = det.mask.shape
    z = z_bottom + size / 2
    # Initial guess: back-project the hole centroid onto the plane through the cube's centre.
    T = T_world_cam
    pt = cv2.undistortPoints(np.array([[det.centroid_px]], np.float64), K, dist).reshape(2)
    ray = T[:3, :3] @ np.array([pt[0], pt[1], 1.0])
    lam = (z - T[2, 3]) / ray[2]
    xy = (T[:3, 3] + lam * ray)[:2]
    # Yaw: image edge angle mapped to the world via the camera's rotation about its axis.
    cam_yaw = math.atan2(T[1, 0], T[0, 0])
    yaw = math.radians(det.angle_deg or 0.0) + cam_yaw
    target = det.mask.astype(bool)
    ys, xs = np.nonzero(target)
    pad = 40 if det.clipped else 20
    y0, y1 = max(ys.min() - pad, 0), min(ys.max() + pad, shape[0])
    x0, x1 = max(xs.min() - pad, 0), min(xs.max() + pad, shape[1])
    tgt = target[y0:y1, x0:x1]

    # Only where the hole could be seen counts: a silhouette part beyond the sponge's outline
    # (over the event-poor table) is neither evidence for nor against a pose.
    seen = None
    if det.clipped and det.observable is not None:
        seen = det.observable[y0:y1, x0:x1]
        tgt = tgt & seen

    def iou(p):
        m = silhouette_mask(np.array([p[0], p[1], z]), p[2], size, K, dist, T, shape)[y0:y1, x0:x1]
        m = m.astype(bool)
        if seen is not None:
            m &= seen
        inter = np.count_nonzero(m & tgt)
        union = np.count_nonzero(m | tgt)
        return inter / union if union else 0.0

    best = np.array([xy[0], xy[1], yaw % (math.pi / 2)])
    best_val = iou(best)
    # Also try the other yaw branch (image angle sign ambiguity between conventions).
    for cand in (-yaw % (math.pi / 2), (yaw + math.pi / 4) % (math.pi / 2)):
        p = np.array([xy[0], xy[1], cand])
        v = iou(p)
        if v > best_val:
            best, best_val = p, v
    best, best_val = refine_pose(iou, best, best_val)
    return CubePose(np.array([best[0], best[1], z]), float(best[2] % (math.pi / 2)), best_val)


def refine_pose(score, start: np.ndarray, start_score: float, n: int = 3):
    """Pattern search maximising ``score(p)`` over ``p`` = (x [m], y [m], yaw [rad]) from
    ``start`` (scoring ``start_score``): steps of 4 mm / 4 deg on the first ``n`` coordinates,
    halved whenever none improves, down to 0.05 mm. Returns (best p, its score)."""
    best, best_val = start, start_score
    steps = np.array([0.004, 0.004, math.radians(4)])
    while steps[0] > 5e-5:
        improved = False
        for i in range(n):
            for sgn in (1, -1):
                p = best.copy()
                p[i] += sgn * steps[i]
                v = score(p)
                if v > best_val:
                    best, best_val, improved = p, v, True
        if not improved:
            steps /= 2
    return best, best_val
