"""Static event-camera calibration (thesis chapter 4) with OpenCV, and hand-eye calibration.

Pipeline per view: accumulated count frame -> Algorithm 1 (:mod:`.board_detection`) finds the
corners -> an X-junction model fit (:mod:`.corner_model`) refines them, on counts corrected by
an optional two-point flat field. Then Zhang's method, ``cv2.calibrateCamera``
(Levenberg-Marquardt) with k1, k2 (tangential distortion and k3 fixed to 0; skew is not
estimated by OpenCV, so ``skew`` is reported as 0, fixed).

Outlier rule: after a first calibration, views whose own RMS reprojection error exceeds
``max(2.5 x median view RMS, median + 0.25 px)`` are dropped and the calibration is repeated once.

Flat field: the sensor's pixel-to-pixel rate spread (gain, threshold and leak mismatch) is
fixed-pattern noise and the largest corner error. It is not a pure gain: on white paper a
pixel's few events are half leak events, whose rate spread is independent of the shot-noise
gain. Two static captures of uniform surfaces, the board's black ink and its white paper
(:class:`FlatField`, a "two-point" non-uniformity correction as used for thermal cameras), give
each pixel its own expected counts on black and on white, which the corner model uses.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from evgrasp.core.camera import CameraModel
from evgrasp.perception.board_detection import Board, BoardDetection, detect_board
from evgrasp.perception.corner_model import fit_corners
from evgrasp.perception.errors import PerceptionError

CALIB_FLAGS = cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
MIN_VIEWS = 4


@dataclass
class CalibrationResult:
    """Result of :func:`calibrate_views`."""

    intrinsics: CameraModel
    rms_px: float
    width: int
    height: int
    view_rms_px: list[float]
    used_views: list[int]
    dropped_views: list[int] = field(default_factory=list)
    rvecs: list[np.ndarray] = field(default_factory=list, repr=False)
    tvecs: list[np.ndarray] = field(default_factory=list, repr=False)


@dataclass(frozen=True)
class FlatField:
    """Two-point flat field: per-pixel event rates [events/s] on black ink and on white paper.

    Attributes:
        dark_rate: ON + OFF rate of each pixel viewing the black surface. Shape (H, W).
        bright_rate: The same for the white surface. Shape (H, W).
    """

    dark_rate: np.ndarray
    bright_rate: np.ndarray

    @classmethod
    def from_counts(cls, dark: np.ndarray, bright: np.ndarray, dark_s: float,
                    bright_s: float) -> FlatField:  # fmt: skip
        """From two static count frames, (H, W) or (2, H, W), accumulated over ``*_s`` [s]."""
        d, b = (np.asarray(x, dtype=np.float64) for x in (dark, bright))
        d = d.sum(axis=0) if d.ndim == 3 else d
        b = b.sum(axis=0) if b.ndim == 3 else b
        if d.shape != b.shape or d.ndim != 2:
            raise PerceptionError(f"flat-field captures differ in shape: {d.shape} vs {b.shape}")
        if not (dark_s > 0 and bright_s > 0):
            raise PerceptionError(f"flat-field durations must be > 0 s, got {dark_s}, {bright_s}")
        if d.mean() / dark_s <= b.mean() / bright_s:
            raise PerceptionError(
                "the dark flat-field capture fires no more events than the bright one "
                "(swapped, or not a black and a white surface?)"
            )
        return cls(d / dark_s, b / bright_s)

    @property
    def shape(self) -> tuple[int, int]:
        return self.dark_rate.shape

    def levels(self, duration: float) -> tuple[np.ndarray, np.ndarray]:
        """Expected counts (white, black) per pixel over ``duration`` [s]. Two (H, W) arrays."""
        return self.bright_rate * duration, self.dark_rate * duration


def detect_views(frames: list[np.ndarray], board: Board, mode: str = "extra",
                 flat: FlatField | None = None, durations: list[float] | None = None,
                 fit: bool = True, on_view: Callable[[], None] | None = None,
                 beta: float = 1.0) -> list[BoardDetection]:  # fmt: skip
    """Detect the board in every frame; with ``fit`` refine the corners by the model fit.

    Args:
        frames: Count frames, (H, W) or (2, H, W).
        flat: Two-point flat field of the same sensor (optional).
        durations: Accumulation time of each frame [s]; needed with ``flat``.
        fit: Refine by :func:`~evgrasp.perception.corner_model.fit_corners` (else the
            detector's ``cornerSubPix`` corners are kept).
        on_view: Called after each view (progress reporting).
        beta: The sensor's noise exponent (``PixelParams.noise_exponent``) for the corner model.
    """
    if flat is not None and (durations is None or len(durations) != len(frames)):
        raise PerceptionError("a flat field needs the accumulation time of every view")
    out = []
    for i, f in enumerate(frames):
        c = np.asarray(f, dtype=np.float64)
        c = c.sum(axis=0) if c.ndim == 3 else c
        if flat is not None and flat.shape != c.shape:
            raise PerceptionError(f"flat field is {flat.shape[1]}x{flat.shape[0]}, "
                                  f"view {i} is {c.shape[1]}x{c.shape[0]}")  # fmt: skip
        det = detect_board(c, board, mode)
        if det.found and fit:
            low, high = flat.levels(durations[i]) if flat is not None else (None, None)
            corners = fit_corners(c, det.corners, board.pattern, low, high, beta)
            det = BoardDetection(corners, det.mode, det.scale_px)
        out.append(det)
        if on_view is not None:
            on_view()
    return out


def _calibrate(obj, img, size):
    rms, K, D, rvecs, tvecs = cv2.calibrateCamera(obj, img, size, None, None, flags=CALIB_FLAGS)
    errs = []
    for o, i, r, t in zip(obj, img, rvecs, tvecs, strict=True):
        proj, _ = cv2.projectPoints(o, r, t, K, D)
        errs.append(float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - i) ** 2, axis=1)))))
    return rms, K, D, rvecs, tvecs, errs


def calibrate_views(detections: list[BoardDetection], board: Board, size: tuple[int, int],
                    drop_outliers: bool = True) -> CalibrationResult:  # fmt: skip
    """Zhang calibration over the views where the board was found. ``size`` = (W, H)."""
    idx = [i for i, d in enumerate(detections) if d.found]
    if len(idx) < MIN_VIEWS:
        raise PerceptionError(
            f"board found in {len(idx)} of {len(detections)} views; at least {MIN_VIEWS} needed"
        )
    objp = board.object_points().astype(np.float32)
    obj = [objp] * len(idx)
    img = [detections[i].corners.astype(np.float32) for i in idx]
    rms, K, D, rv, tv, errs = _calibrate(obj, img, size)
    dropped: list[int] = []
    if drop_outliers and len(idx) > MIN_VIEWS:
        med = float(np.median(errs))
        limit = max(2.5 * med, med + 0.25)
        keep = [k for k, e in enumerate(errs) if e <= limit]
        if len(keep) < len(idx) and len(keep) >= MIN_VIEWS:
            dropped = [idx[k] for k in range(len(idx)) if k not in keep]
            idx = [idx[k] for k in keep]
            obj, img = [objp] * len(idx), [img[k] for k in keep]
            rms, K, D, rv, tv, errs = _calibrate(obj, img, size)
    intr = CameraModel.from_matrix(K, D, size[0], size[1])
    return CalibrationResult(intr, float(rms), size[0], size[1], errs, idx, dropped, list(rv),
                             list(tv))  # fmt: skip


def calibrate_groups(detections: list[BoardDetection], board: Board, size: tuple[int, int],
                     groups: int = 4) -> list[CalibrationResult | None]:  # fmt: skip
    """The thesis's table 2: calibrate consecutive groups of views separately."""
    bounds = np.linspace(0, len(detections), groups + 1).round().astype(int)
    out: list[CalibrationResult | None] = []
    for a, b in itertools.pairwise(bounds):
        part = detections[a:b]
        try:
            res = calibrate_views(part, board, size)
            res.used_views = [a + i for i in res.used_views]
            res.dropped_views = [a + i for i in res.dropped_views]
            out.append(res)
        except PerceptionError:
            out.append(None)
    return out


def board_pose(detection: BoardDetection, board: Board, intr: CameraModel) -> np.ndarray:
    """Board pose in the OpenCV camera frame by ``cv2.solvePnP``. (4, 4)."""
    if not detection.found:
        raise PerceptionError("no board in this view")
    ok, rvec, tvec = cv2.solvePnP(board.object_points(), detection.corners, intr.K, intr.dist,
                                  flags=cv2.SOLVEPNP_ITERATIVE)  # fmt: skip
    if not ok:
        raise PerceptionError("solvePnP failed")
    T = np.eye(4)
    T[:3, :3], _ = cv2.Rodrigues(rvec)
    T[:3, 3] = tvec.ravel()
    return T


def hand_eye(T_base_flange: list[np.ndarray], T_cam_board: list[np.ndarray],
             method: int = cv2.CALIB_HAND_EYE_PARK) -> np.ndarray:  # fmt: skip
    """Eye-in-hand: camera pose in the flange frame from >= 3 pose pairs (``cv2.calibrateHandEye``).

    Args:
        T_base_flange: Flange (UR tool0) poses in the UR base frame, each (4, 4).
        T_cam_board: Board poses in the OpenCV camera frame, each (4, 4).
    """
    if len(T_base_flange) != len(T_cam_board) or len(T_base_flange) < 3:
        raise PerceptionError(f"hand-eye needs >= 3 pose pairs, got {len(T_base_flange)}")
    R, t = cv2.calibrateHandEye(
        [T[:3, :3] for T in T_base_flange], [T[:3, 3] for T in T_base_flange],
        [T[:3, :3] for T in T_cam_board], [T[:3, 3] for T in T_cam_board], method=method,
    )  # fmt: skip
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = R, t.ravel()
    return out


def pose_error(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """(translation error [mm], rotation error [deg]) between two poses."""
    dt = float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3]) * 1e3)
    c = (np.trace(T_est[:3, :3].T @ T_true[:3, :3]) - 1) / 2
    return dt, math.degrees(math.acos(float(np.clip(c, -1, 1))))
