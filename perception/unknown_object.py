"""An object never seen before: its footprint, height and a parallel grasp from two static views.

Neither kind nor size is known, and the depth camera sees straight through the object (only the
support's height under it is measured). What one static event frame gives is the object's
silhouette: back-projected onto the support plane it is the union of the footprint ``F`` and
the top's outline scaled away from the camera's nadir ``n`` by ``k = H / (H - h)`` (``H``:
camera height above the support, ``h``: the object's height). One view cannot tell a tall
object from a wide one; two views from camera positions a few centimetres apart can.

Model: an upright object with vertical walls (its top outline = its footprint). For a trial
height ``h`` the footprint must lie inside each back-projected silhouette ``S_i`` and inside
``S_i`` shrunk towards ``n_i`` by ``1 / k_i``; ``G(h)`` is the intersection of these four
convex polygons, and the height is the one whose predicted silhouettes
``hull(G u (n_i + k_i (G - n_i)))`` best overlap both observed ones (summed IoU). An object that
narrows towards its top (a prism lying on a face) fits a lower height, which keeps the grasp
low and the palm clear of it.

The grasp: the narrowest antipodal width of ``G`` (rotating calipers over its edges), closing
across it at the middle of the footprint, the TCP at the height a known object of that height
would be grasped (:meth:`ObjectShape.grasp_height` rules). A footprint wider than
:data:`GRIPPER_MAX_WIDTH` in every direction is "too wide for the gripper", not a grasp.

:class:`UnknownObjectPerception` keeps the first view and answers "needs a second view" (so the
grasp policy moves to its fallback observation pose); the second view gives the estimate, and
the views are then forgotten (a retry starts afresh).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from evgrasp.core.camera import CameraModel
from evgrasp.perception.cube_detection import CubeDetection
from evgrasp.perception.cube_perception import CubePerception
from evgrasp.perception.object_detection import closing_yaw, detect_object
from evgrasp.perception.object_shapes import (
    GRIPPER_MAX_WIDTH,
    PAD_CLEARANCE,
    PAD_HALF_HEIGHT,
    PALM_ABOVE_TCP,
    PALM_CLEARANCE,
)

MIN_BASELINE = 0.02
"""Least distance between the two views' camera centres [m]."""
HEIGHT_RANGE = (0.01, 0.13)
"""Heights tried [m]."""
HEIGHT_MARGIN = 0.004
"""Added to the fitted height before the grasp height is chosen [m] (palm clearance)."""
AREA_RANGE_M2 = (2.0e-4, 1.2e-2)
"""Footprint areas of a graspable object [m^2] (a 16 mm to a 120 mm disc)."""


@dataclass
class UnknownObjectEstimate:
    """An unknown object in the UR base frame.

    Attributes:
        outline: Footprint outline on the support, (N, 2) [m] (convex, counter-clockwise).
        height: Fitted height above the support [m].
        support_z: Support height under the object [m].
        width: Narrowest antipodal width of the footprint [m].
        yaw: Direction the fingers close along [rad] about base z.
        position: Footprint centre at mid height, (3,) [m].
        iou: Mean overlap of the predicted silhouettes with the observed ones.
    """

    outline: np.ndarray
    height: float
    support_z: float
    width: float
    yaw: float
    position: np.ndarray
    iou: float
    views: int = 2
    extra: dict = field(default_factory=dict)

    @property
    def grasp_position(self) -> np.ndarray:
        """TCP goal of the grasp, (3,) [m]."""
        h = self.height + HEIGHT_MARGIN
        z = max(h / 2, PAD_HALF_HEIGHT + PAD_CLEARANCE, h - PALM_ABOVE_TCP + PALM_CLEARANCE)
        return np.array([self.position[0], self.position[1], self.support_z + z])

    @property
    def grasp_yaw(self) -> float:
        """Direction the fingers close along [rad], in [-pi/2, pi/2) (see
        :attr:`ObjectPose.grasp_yaw`)."""
        return closing_yaw(self.yaw)


@dataclass
class _View:
    silhouette: np.ndarray  # (N, 2) on the support plane [m]
    camera: np.ndarray  # (3,) camera centre [m]
    support_z: float
    detection: CubeDetection


def back_project(contour_px: np.ndarray, K: np.ndarray, dist: np.ndarray,
                 T_world_cam: np.ndarray, z: float) -> np.ndarray:  # fmt: skip
    """Image points (N, 2) [px] onto the plane at height ``z`` [m]: (N, 2) base-frame x, y."""
    pts = cv2.undistortPoints(contour_px.reshape(-1, 1, 2).astype(np.float64), K, dist)
    rays = np.c_[pts.reshape(-1, 2), np.ones(len(pts))] @ T_world_cam[:3, :3].T
    lam = (z - T_world_cam[2, 3]) / rays[:, 2]
    return (T_world_cam[:3, 3] + lam[:, None] * rays)[:, :2]


def _hull(points: np.ndarray) -> np.ndarray:
    return cv2.convexHull(points.astype(np.float32)).reshape(-1, 2).astype(float)


def _area(poly: np.ndarray) -> float:
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2)


def _ccw(poly: np.ndarray) -> np.ndarray:
    x, y = poly[:, 0], poly[:, 1]
    signed = np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))
    return poly if signed >= 0 else poly[::-1]


def _intersect(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection of two convex polygons (Sutherland-Hodgman clipping of ``a`` by ``b``'s
    edges, on Python floats: the polygons are small). (M, 2), empty when they do not overlap.
    (cv2.intersectConvexConvex returned areas above either polygon's for some of these
    near-coincident outlines.)"""
    if len(a) < 3 or len(b) < 3:
        return np.zeros((0, 2))
    out = _ccw(np.asarray(a, dtype=float)).tolist()
    clip = _ccw(np.asarray(b, dtype=float)).tolist()
    for (px, py), (qx, qy) in zip(clip, clip[1:] + clip[:1], strict=True):
        if not out:
            break
        ex, ey = qx - px, qy - py
        side = [ex * (y - py) - ey * (x - px) for x, y in out]  # >= 0: inside
        pts = []
        n = len(out)
        for i in range(n):
            (cx, cy), sc = out[i], side[i]
            (nx, ny), sn = out[(i + 1) % n], side[(i + 1) % n]
            if sc >= 0:
                pts.append((cx, cy))
            if (sc >= 0) != (sn >= 0):
                t = sc / (sc - sn)
                pts.append((cx + t * (nx - cx), cy + t * (ny - cy)))
        out = pts
    return np.array(out) if len(out) >= 3 else np.zeros((0, 2))


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    inter = _area(_intersect(a, b))
    union = _area(a) + _area(b) - inter
    return inter / union if union > 0 else 0.0


def _simplify(poly: np.ndarray, tol: float) -> np.ndarray:
    """A convex polygon with fewer vertices (Douglas-Peucker, ``tol`` in its units)."""
    out = cv2.approxPolyDP(poly.astype(np.float32).reshape(-1, 1, 2), tol, True).reshape(-1, 2)
    return out.astype(float) if len(out) >= 3 else poly


def _score(h: float, sil, nadir, above) -> tuple[float, np.ndarray]:
    """(summed-IoU score, footprint G(h)) of a trial height ``h`` [m]."""
    ks = [H / (H - h) for H in above]
    g = sil[0]
    for s, n, k in zip(sil, nadir, ks, strict=True):
        g = _intersect(g, s)
        g = _intersect(g, n + (s - n) / k)
    if _area(g) <= 0:
        return -1.0, g
    pairs = zip(sil, nadir, ks, strict=True)
    return float(np.mean([_iou(_hull(np.r_[g, n + k * (g - n)]), s) for s, n, k in pairs])), g


def fit_height(views: list[_View]) -> tuple[float, np.ndarray, float]:
    """(height [m], footprint (N, 2) [m], mean IoU) of the vertical-walled object that best
    explains the views' silhouettes (module docstring): a 4 mm grid over
    :data:`HEIGHT_RANGE`, refined to 0.5 mm round its best. Footprint empty when none fits."""
    # Polygons in [mm] about the first silhouette's centre, simplified to 0.1 mm.
    o = views[0].silhouette.mean(axis=0)
    sil = [_simplify((v.silhouette - o) * 1e3, 0.1) for v in views]
    nadir = [(v.camera[:2] - o) * 1e3 for v in views]
    above = [v.camera[2] - v.support_z for v in views]
    best = (0.0, np.zeros((0, 2)), -1.0)
    grid = np.arange(HEIGHT_RANGE[0], HEIGHT_RANGE[1] + 1e-9, 0.004)
    for hs in (grid, None):
        if hs is None:
            if best[2] < 0:
                break
            hs = best[0] + np.arange(-0.0035, 0.0036, 0.0005)
        for h in hs:
            if not HEIGHT_RANGE[0] <= h <= HEIGHT_RANGE[1]:
                continue
            score, g = _score(float(h), sil, nadir, above)
            if score > best[2]:
                best = (float(h), g / 1e3 + o, score)
    return best


def narrowest_width(poly: np.ndarray) -> tuple[float, float, np.ndarray]:
    """(width [m], closing direction [rad], grasp centre (2,) [m]) of a convex polygon's
    narrowest antipodal pair: the minimum over its edges of the extent across each edge."""
    best = (math.inf, 0.0, poly.mean(axis=0))
    for i in range(len(poly)):
        e = poly[(i + 1) % len(poly)] - poly[i]
        norm = float(np.hypot(*e))
        if norm < 1e-9:
            continue
        u = e / norm
        nrm = np.array([-u[1], u[0]])
        across, along = poly @ nrm, poly @ u
        w = float(across.max() - across.min())
        if w < best[0]:
            c = 0.5 * (across.max() + across.min()) * nrm + 0.5 * (along.max() + along.min()) * u
            best = (w, math.atan2(nrm[1], nrm[0]) % math.pi, c)
    return best


class UnknownObjectPerception(CubePerception):
    """The policy's locator for an object of unknown kind and size (two views; see the module
    docstring).

    Args:
        event: Event camera model (with its pose on the flange).
        depth: Depth camera model, or None.
        support_z: Fallback height of the supporting surface [m] when depth is missing.
    """

    def __init__(self, event: CameraModel, depth: CameraModel | None, support_z: float) -> None:
        super().__init__(event, depth, 0.05, support_z)
        self.views: list[_View] = []

    def locate(
        self, counts: np.ndarray, window_s: float, depth: np.ndarray | None,
        T_base_flange: np.ndarray,
    ) -> tuple[CubeDetection, UnknownObjectEstimate | None]:  # fmt: skip
        """Never raises for bad frames: returns (detection with reason, None)."""
        e = self.event
        T = T_base_flange @ e.T_flange_cam
        det = detect_object(counts, window_s, shape=e.shape)
        if not det.found:
            return det, None
        view = self._view(det, T, depth, T_base_flange)
        area = _area(view.silhouette)
        if not AREA_RANGE_M2[0] <= area <= AREA_RANGE_M2[1]:
            return CubeDetection(False, f"the hole's footprint ({area * 1e4:.0f} cm^2) is not "
                                 "an object's"), None  # fmt: skip
        self.views = [v for v in self.views
                      if np.linalg.norm(v.camera - view.camera) >= MIN_BASELINE]  # fmt: skip
        self.views = self.views[-1:] + [view]
        if len(self.views) < 2:
            return CubeDetection(False, "unknown object seen once: its height needs a second "
                                 "view"), None  # fmt: skip
        est = self.estimate()
        self.views = []
        if est is None or est.extra.get("too_wide"):
            return CubeDetection(False, self.last_reason), None
        return det, est

    def _view(self, det: CubeDetection, T: np.ndarray, depth: np.ndarray | None,
              T_base_flange: np.ndarray) -> _View:  # fmt: skip
        e = self.event
        cnts, _ = cv2.findContours(det.mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)  # fmt: skip
        contour = max(cnts, key=cv2.contourArea).reshape(-1, 2)
        z = self.support_z
        pt = cv2.undistortPoints(np.array([[det.centroid_px]], np.float64), e.K, e.dist)
        pt = pt.reshape(2)
        ray = T[:3, :3] @ np.array([pt[0], pt[1], 1.0])
        guess = (T[:3, 3] + (z - T[2, 3]) / ray[2] * ray)[:2]
        if depth is not None and self.depth_cam is not None:
            z = self.surface_height(depth, T_base_flange @ self.depth_cam.T_flange_cam, guess)
        # The pixel contour runs along pixel centres: half a pixel inside the region's edge.
        c = contour.mean(axis=0)
        d = contour - c
        r = np.linalg.norm(d, axis=1, keepdims=True)
        contour = contour + 0.5 * d / np.maximum(r, 1e-9)
        sil = _hull(back_project(contour, e.K, e.dist, T, z)).astype(np.float64)
        return _View(sil, T[:3, 3].copy(), z, det)

    def estimate(self) -> UnknownObjectEstimate | None:
        """The estimate from the two kept views (None: none fits; see ``last_reason``)."""
        h, foot, iou = fit_height(self.views)
        if len(foot) < 3:
            self.last_reason = "the two views' silhouettes do not overlap"
            return None
        width, yaw, centre = narrowest_width(foot)
        zs = float(np.mean([v.support_z for v in self.views]))
        est = UnknownObjectEstimate(foot, h, zs, width, yaw,
                                    np.array([centre[0], centre[1], zs + h / 2]), iou)  # fmt: skip
        if width > GRIPPER_MAX_WIDTH:
            self.last_reason = (
                f"the object is {width * 1e3:.0f} mm across at its narrowest, "
                f"wider than the gripper's {GRIPPER_MAX_WIDTH * 1e3:.0f} mm"
            )
            est.extra["too_wide"] = True
        return est
