"""Checkerboard detection in accumulated static event frames (the thesis's Algorithm 1).

A static checkerboard fires far more events on its dark squares than on its white ones, so an
accumulated count frame is a noisy, inverted picture of the board. Algorithm 1 enhances it:
``cv2.GaussianBlur`` -> ``cv2.morphologyEx`` closing -> ``cv2.bilateralFilter`` -> invert ->
``cv2.findChessboardCorners``; corners are then refined to sub-pixel accuracy.

Modes (thesis chapter 4):

* ``fixed`` - the thesis's kernels: Gaussian 7x7, closing 15x15.
* ``adaptive`` - kernels chosen per image from the square size seen in it (a rule, no ground
  truth): the board's apparent square size is estimated from the frame's autocorrelation, and
  the closing kernel is a quarter of a square (odd, 3..21 px), the blur a third of that.
  Several scales around that estimate are tried, smallest first.
* ``extra`` - adaptive plus extra operations: contrast equalisation, then, if that fails, the
  adaptive frame itself, and, if the quad-based detector still fails, OpenCV's sector-based
  ``findChessboardCornersSB`` on the same frames.

Every mode first removes isolated outliers (a 3 x 3 median: hot pixels and the few pixels with
a large dark leak fire tens of times more than their neighbours, on white squares too).

Sub-pixel refinement runs ``cv2.cornerSubPix`` on ``log(1 + counts)``, lightly smoothed (sigma =
square / 12), not on the binarised mask: the log turns the sensor's multiplicative pixel-to-
pixel rate spread into additive noise of the same size on dark and white squares (measured on
simulated frames: corner RMS error 0.26 px with the log, about 1 px on linear counts).
Calibration then refines these corners further with the model fit of :mod:`.corner_model`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from evgrasp.perception.errors import PerceptionError

MODES = ("fixed", "adaptive", "extra")


@dataclass(frozen=True)
class Board:
    """A printed checkerboard: geometry for detection, calibration and rendering.

    Board frame: origin at the print's centre, z up (out of the print); the print has a white
    margin of one square around the squares.

    Attributes:
        squares: Squares along (x, y); inner corners are one fewer each.
        square_size: Edge of one square in [m] (thesis: 75 mm).
    """

    squares: tuple[int, int] = (9, 7)
    square_size: float = 0.075

    @property
    def size(self) -> tuple[float, float]:
        """Printed extent (x, y) in [m], margin included."""
        return ((self.squares[0] + 2) * self.square_size, (self.squares[1] + 2) * self.square_size)

    def inner_corner_origin(self) -> np.ndarray:
        """Board-frame position of the first inner corner [m]. Shape (3,)."""
        sx, sy = self.size
        return np.array([-sx / 2 + 2 * self.square_size, -sy / 2 + 2 * self.square_size, 0.0])

    @property
    def pattern(self) -> tuple[int, int]:
        """Inner corners (columns, rows), as OpenCV wants them."""
        return self.squares[0] - 1, self.squares[1] - 1

    def object_points(self) -> np.ndarray:
        """Inner-corner coordinates in the board frame [m] (z = 0), OpenCV order. (N, 3)."""
        cols, rows = self.pattern
        grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float64)
        return np.hstack([grid * self.square_size, np.zeros((len(grid), 1))])


def despeckle(counts: np.ndarray) -> np.ndarray:
    """Total counts with isolated outliers removed (3 x 3 median). Shape (H, W), float32.

    Hot pixels and the few pixels with a large dark leak fire tens of times more than their
    neighbours, in white squares as in black ones; they carry no edge information."""
    c = np.asarray(counts, dtype=np.float32)
    if c.ndim == 3:
        c = c.sum(axis=0)
    if c.ndim != 2:
        raise PerceptionError(f"event frame must be (H, W) or (2, H, W), got shape {c.shape}")
    return cv2.medianBlur(np.ascontiguousarray(c), 3)


def _normalise(counts: np.ndarray) -> np.ndarray:
    c = despeckle(counts).astype(np.float64)
    hi = np.percentile(c, 99.5)
    if not np.isfinite(hi) or hi <= 0:
        return np.zeros(c.shape, np.uint8)
    return (255 * np.clip(c / hi, 0, 1)).astype(np.uint8)


def _odd(n: float, lo: int, hi: int) -> int:
    k = round(n) | 1
    return max(lo | 1, min(hi | 1, k))


def estimate_square_px(img: np.ndarray) -> float:
    """Apparent checkerboard square size [px] from the first autocorrelation minimum."""
    f = img.astype(np.float32) - img.mean()
    spec = np.abs(np.fft.rfft2(f)) ** 2
    ac = np.fft.irfft2(spec, s=f.shape)
    profile = (ac[0, 1:80] + ac[1:80, 0]) / 2  # along x and y
    if profile.size < 3:
        return 20.0
    k = int(np.argmin(profile)) + 1  # half a period of the square pattern
    return float(np.clip(k, 6, 80))


def enhance(counts: np.ndarray, mode: str = "extra", scale: float | None = None) -> np.ndarray:
    """Algorithm 1: the enhanced, inverted frame handed to ``findChessboardCorners``. uint8."""
    if mode not in MODES:
        raise PerceptionError(f"mode must be one of {MODES}, got {mode!r}")
    return _enhance_normalised(_normalise(counts), mode, scale)


def _enhance_normalised(img: np.ndarray, mode: str, scale: float | None) -> np.ndarray:
    """:func:`enhance` from the normalised frame (despeckled once per detection)."""
    if mode == "fixed":
        blur, close = 7, 15
    else:
        square = scale if scale is not None else estimate_square_px(img)
        close = _odd(square / 4, 3, 21)
        blur = _odd(close / 1.5, 3, 15)
    img = cv2.GaussianBlur(img, (blur, blur), 0)
    # The thesis's square kernel for "fixed"; a disc otherwise, so that rotated boards are
    # treated alike (a square kernel bridges diagonal neighbours of rotated squares).
    shape = cv2.MORPH_RECT if mode == "fixed" else cv2.MORPH_ELLIPSE
    img = cv2.morphologyEx(img, cv2.MORPH_CLOSE, cv2.getStructuringElement(shape, (close, close)))
    img = cv2.bilateralFilter(img, 9, 50, 5)
    if mode == "extra":
        img = cv2.equalizeHist(img)
    return 255 - img  # dark squares fired most: invert so they look dark


@dataclass
class BoardDetection:
    """Corners of one view: ``corners`` (N, 2) [px] in OpenCV order, or None."""

    corners: np.ndarray | None
    mode: str
    scale_px: float | None = None

    @property
    def found(self) -> bool:
        return self.corners is not None


def detect_board(counts: np.ndarray, board: Board, mode: str = "extra") -> BoardDetection:
    """Find the board's inner corners in an accumulated count frame, (H, W) or (2, H, W)."""
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    norm = _normalise(counts)
    if mode == "fixed":
        scales = [None]
    else:
        base = estimate_square_px(norm)
        scales = [base * f for f in (1.0, 0.7, 1.4, 0.5, 2.0)]
    tries = [mode, "adaptive"] if mode == "extra" else [mode]
    for m in tries:
        for scale in scales:
            enhanced = _enhance_normalised(norm, m, scale)
            ok, corners = cv2.findChessboardCorners(enhanced, board.pattern, flags=flags)
            if ok:
                refined = refine_corners(counts, corners.reshape(-1, 2))
                return BoardDetection(refined, mode, scale)
    if mode == "extra":
        # Extra step: OpenCV's sector-based detector on the enhanced frame, which tolerates
        # strong rotation and perspective better than the quad-based one.
        for scale in scales[:3]:
            enhanced = _enhance_normalised(norm, mode, scale)
            sb_flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE
            ok, corners = cv2.findChessboardCornersSB(enhanced, board.pattern, flags=sb_flags)
            if ok:
                refined = refine_corners(counts, corners.reshape(-1, 2))
                return BoardDetection(refined, mode, scale)
    return BoardDetection(None, mode, None)


def refine_corners(counts: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Sub-pixel corners on the smoothed count image. (N, 2) [px]."""
    c = despeckle(counts)
    pts = corners.reshape(-1, 2)
    d = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    spacing = float(np.median(d)) if d.size else 20.0
    smooth = cv2.GaussianBlur(np.log1p(np.maximum(c, 0)), (0, 0), max(0.8, spacing / 12))
    win = int(np.clip(spacing / 2.5, 3, 25))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    refined = cv2.cornerSubPix(smooth, pts.astype(np.float32).reshape(-1, 1, 2), (win, win),
                               (-1, -1), criteria)  # fmt: skip
    return refined.reshape(-1, 2).astype(np.float64)
