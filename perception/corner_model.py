"""Sub-pixel checkerboard corners by fitting an X-junction model to static event counts.

A static event count frame is a very nonlinear picture of the board: the noise rate falls
roughly as ``1 / photocurrent`` (:mod:`.events.pixel`), so a pixel half on black and half on
white fires only ~5 % of a black pixel's rate, and the dark squares look shrunk. Gradient-based
refinement (``cv2.cornerSubPix``) copes with the shape but not with the Poisson noise of a few
to a hundred counts per pixel. This module fits, per corner, the expected counts of every
pixel in a disc around it by least squares on Anscombe-transformed counts (``2 sqrt(c +
3/8)``, variance ~1 for Poisson counts, so this is close to the maximum-likelihood fit):

    F   = 1/2 + s/2 erf(d1 / (sqrt(2) sigma)) erf(d2 / (sqrt(2) sigma))   dark area fraction
    u   = 1 - F (1 - 1/rho)                                  photocurrent / white photocurrent
    h   = (u^-beta - 1) / (rho^beta - 1)                    rate, 0 on white, 1 on black
    mu  = low + (a + b h) (high - low)                       expected counts

``d1``, ``d2`` are signed distances [px] to the two board lines through the corner
``(x, y)`` at angles ``t1``, ``t2``; ``sigma`` [px] is the blur (pixel area plus optics);
``rho`` the white/black photocurrent ratio; ``beta`` the preset's noise exponent (the noise
rate falls as ``photocurrent^-beta``, :mod:`.events.pixel`); ``a``, ``b`` absorb level
errors. ``low`` and ``high`` are the per-pixel expected counts on white and on black: from
a two-point flat field (:class:`evgrasp.perception.calibration.FlatField`) they remove the
sensor's fixed-pattern rate spread (gain, threshold and leak mismatch), which otherwise
dominates the corner error; without one they are the window's own levels. 8 parameters per
corner, Levenberg-Marquardt, with weak priors on the angles (the grid's directions) and, with a
flat field, on the levels, blur and contrast: windows of a few counts per pixel otherwise fall
into degenerate fits (both lines folded onto one, or inverted levels).

Measured against the simulation's true corners (``python scripts/corner_accuracy.py --views 16
--seed 0``: EVK1-VGA in the thesis lab's light, 20 s views, 2x supersampled renders, 120 s
flats): RMS corner error 0.105 px with the two-point flat field, 0.31 px without it, and
0.62 px for the detector's ``cornerSubPix`` on log counts. (A black square fires only a few
times in 20 s in that light; the earlier, noisier sensor model gave 0.046 px.)
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.special import erf

WINDOW_FRACTION = 0.45
"""Fit radius as a fraction of the shorter grid spacing at the corner (stays inside the four
squares around it)."""
MAX_RADIUS_PX = 20.0
MAX_SHIFT_PX = 2.0
"""A fit that moves the corner further than this from its start is rejected (start kept)."""
PRIOR_SIGMA = 0.1
ANGLE_PRIOR_RAD = 0.1
"""Prior spread of the two line angles around the grid's local directions [rad]."""
"""Prior spread of the level parameters ``a`` (0) and ``b`` (1) when a flat field is given."""
_SQRT2 = float(np.sqrt(2.0))
_X_SCALE = np.array([1.0, 1.0, 0.05, 0.05, 0.3, 0.1, 0.1, 0.3])


def grid_directions(corners: np.ndarray, pattern: tuple[int, int]) -> tuple[np.ndarray, ...]:
    """Local directions of the board's rows and columns at each corner. Two (N, 2) arrays [px].

    ``corners`` in OpenCV order for ``pattern`` = (columns, rows) inner corners.
    """
    cols, rows = pattern
    g = np.asarray(corners, dtype=np.float64).reshape(rows, cols, 2)
    along_x = np.gradient(g, axis=1).reshape(-1, 2)
    along_y = np.gradient(g, axis=0).reshape(-1, 2)
    return along_x, along_y


def _window(shape: tuple[int, int], q: np.ndarray, radius: float) -> tuple[np.ndarray, ...]:
    h, w = shape
    r = int(np.ceil(radius))
    x0, y0 = round(q[0]), round(q[1])
    ys, xs = np.mgrid[max(0, y0 - r) : min(h, y0 + r + 1), max(0, x0 - r) : min(w, x0 + r + 1)]
    inside = (xs - q[0]) ** 2 + (ys - q[1]) ** 2 <= radius**2
    return ys[inside], xs[inside]


def fit_corner(counts: np.ndarray, low: np.ndarray | None, high: np.ndarray | None,
               q0: np.ndarray, dir1: np.ndarray, dir2: np.ndarray,
               radius: float, beta: float = 1.0,
               prior_scale: float = 1.0) -> np.ndarray | None:  # fmt: skip
    """Fit one corner; returns (2,) [px], or None when the fit is unusable.

    Args:
        counts: Event counts (ON + OFF). Shape (H, W).
        low, high: Expected counts on white / black per pixel, (H, W); None: window levels.
        q0: Starting corner [px]. dir1, dir2: Directions of the two board lines there.
        radius: Fit radius [px].
        beta: Exponent of the noise rate's fall with photocurrent (the preset's
            ``noise_exponent``).
        prior_scale: Multiplies the spreads of the flat-field priors (smaller: stiffer).
    """
    iy, ix = _window(counts.shape, q0, radius)
    if iy.size < 30:
        return None
    c = counts[iy, ix].astype(np.float64)
    if low is None or high is None:
        lo_v, hi_v = np.percentile(c, [10, 90])
        lo, hi = np.full(c.shape, lo_v), np.full(c.shape, max(hi_v, lo_v + 1.0))
    else:
        lo, hi = low[iy, ix].astype(np.float64), high[iy, ix].astype(np.float64)
    span = np.maximum(hi - lo, 1e-3)
    xs, ys = ix.astype(np.float64), iy.astype(np.float64)
    target = 2.0 * np.sqrt(c + 0.375)

    def terms(p: np.ndarray) -> tuple[np.ndarray, ...]:
        dx, dy = xs - p[0], ys - p[1]
        sg = np.exp(p[4]) * _SQRT2
        s1, c1, s2, c2 = np.sin(p[2]), np.cos(p[2]), np.sin(p[3]), np.cos(p[3])
        d1, d2 = -dx * s1 + dy * c1, -dx * s2 + dy * c2
        e1, e2 = erf(d1 / sg), erf(d2 / sg)
        return dx, dy, sg, (s1, c1, s2, c2), d1, d2, e1, e2

    p0 = np.array([q0[0], q0[1], np.arctan2(dir1[1], dir1[0]), np.arctan2(dir2[1], dir2[0]),
                   np.log(0.6), 0.0, 1.0, np.log(20.0)])  # fmt: skip
    # Which pair of opposite quadrants is black: the one where the counts are above the
    # per-pixel midpoint between the white and black levels.
    t0 = terms(p0)
    sign = 1.0 if np.mean((c - 0.5 * (lo + hi)) * t0[6] * t0[7]) > 0 else -1.0

    last: list = [None, None]  # Levenberg-Marquardt asks for the Jacobian where it just
    # evaluated the residual: compute the model once per parameter vector.

    def model(p: np.ndarray):
        key = p.tobytes()
        if last[0] != key:
            last[0], last[1] = key, _evaluate(p)
        return last[1]

    def _evaluate(p: np.ndarray):
        t = terms(p)
        dark = 0.5 + 0.5 * sign * t[6] * t[7]
        rho = np.exp(p[7])
        u = 1.0 - dark * (1.0 - 1.0 / rho)
        h = (u**-beta - 1.0) / (rho**beta - 1.0)
        mu = np.maximum(lo + (p[5] + p[6] * h) * span, 0.0)
        return t, dark, rho, u, h, mu

    # With a flat field the levels are known (a = 0, b = 1 up to the flats' own noise) and the
    # black / white rate ratio gives rho (rate ~ photocurrent^-beta): weak priors keep sparse
    # windows (a few counts per pixel) from degenerate fits (inverted levels with rho -> 0, or
    # rho -> infinity with no blur).
    # The two line angles stay near the grid's directions at the corner (sd ANGLE_PRIOR_RAD);
    # otherwise a sparse window can fold both lines onto one.
    prior = low is not None and high is not None
    idx = [2, 3]
    centre = p0[[2, 3]].copy()
    scale = np.full(2, ANGLE_PRIOR_RAD * prior_scale)
    if prior:
        ratio = float(np.median(hi) / max(np.median(lo), 1e-9))
        centre = np.concatenate(
            [centre, [0.0, 1.0, np.log(0.6), np.log(np.clip(ratio, 2.0, 1e3) ** (1 / beta))]]
        )
        scale = np.concatenate(
            [scale, prior_scale * np.array([PRIOR_SIGMA, PRIOR_SIGMA, 0.7, 1.0])]
        )
        idx = [2, 3, 5, 6, 4, 7]

    def residual(p: np.ndarray) -> np.ndarray:
        r = target - 2.0 * np.sqrt(model(p)[5] + 0.375)
        return np.concatenate([r, (p[idx] - centre) / scale])

    def jacobian(p: np.ndarray) -> np.ndarray:
        (dx, dy, sg, (s1, c1, s2, c2), d1, d2, e1, e2), dark, rho, u, h, mu = model(p)
        dr_dmu = np.where(mu > 0, -1.0 / np.sqrt(mu + 0.375), 0.0)
        g1 = (2.0 / np.sqrt(np.pi)) * np.exp(-((d1 / sg) ** 2)) / sg  # d erf(d1/sg) / d d1
        g2 = (2.0 / np.sqrt(np.pi)) * np.exp(-((d2 / sg) ** 2)) / sg
        # d mu / d(product of erfs), through dark -> u -> h.
        rb = rho**beta - 1.0
        dh_du = -beta * u ** (-beta - 1.0) / rb
        k = -dr_dmu * p[6] * span * (1.0 - 1.0 / rho) * 0.5 * sign * dh_du
        jac = np.empty((c.size, 8))
        jac[:, 0] = k * (e2 * g1 * s1 + e1 * g2 * s2)
        jac[:, 1] = k * (-e2 * g1 * c1 - e1 * g2 * c2)
        jac[:, 2] = k * e2 * g1 * (-dx * c1 - dy * s1)
        jac[:, 3] = k * e1 * g2 * (-dx * c2 - dy * s2)
        jac[:, 4] = k * -(e2 * g1 * d1 + e1 * g2 * d2)
        jac[:, 5] = dr_dmu * span
        jac[:, 6] = dr_dmu * span * h
        dh_drho = -dh_du * dark / (rho * rho) - h * beta * rho ** (beta - 1.0) / rb
        jac[:, 7] = dr_dmu * p[6] * span * dh_drho * rho
        extra = np.zeros((len(idx), 8))
        extra[np.arange(len(idx)), idx] = 1.0 / scale
        jac = np.vstack([jac, extra])
        return jac

    try:
        res = least_squares(residual, p0, jac=jacobian, method="lm", x_scale=_X_SCALE,
                            max_nfev=200)  # fmt: skip
    except (ValueError, np.linalg.LinAlgError):
        return None
    q = res.x[:2]
    if not np.all(np.isfinite(res.x)) or np.linalg.norm(q - q0) > MAX_SHIFT_PX:
        return None
    if not 0.05 < np.exp(res.x[4]) < 5.0 or np.exp(res.x[7]) <= 1.0:
        return None
    if abs(np.sin(res.x[2] - res.x[3])) < np.sin(np.radians(20.0)):  # the lines folded together
        return None
    return q


def fit_corners(counts: np.ndarray, corners: np.ndarray, pattern: tuple[int, int],
                low: np.ndarray | None = None, high: np.ndarray | None = None,
                beta: float = 1.0) -> np.ndarray:  # fmt: skip
    """Refine all inner corners of one view by :func:`fit_corner`. (N, 2) [px].

    Corners whose fit is unusable keep their starting position.
    """
    c = np.asarray(counts, dtype=np.float64)
    c = c.sum(axis=0) if c.ndim == 3 else c
    start = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    d1, d2 = grid_directions(start, pattern)
    out = start.copy()
    for i, q in enumerate(start):
        spacing = min(np.linalg.norm(d1[i]), np.linalg.norm(d2[i]))
        radius = min(WINDOW_FRACTION * spacing, MAX_RADIUS_PX)
        fitted = fit_corner(c, low, high, q, d1[i], d2[i], radius, beta)
        if fitted is None and low is not None:
            # A sparse window can still run off to a degenerate shape: refit with the
            # flat field's levels, blur and contrast held close to their priors.
            fitted = fit_corner(c, low, high, q, d1[i], d2[i], radius, beta, prior_scale=0.1)
        if fitted is not None:
            out[i] = fitted
    return out
