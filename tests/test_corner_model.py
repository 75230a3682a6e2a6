"""X-junction model fit: sub-pixel corners from noisy, fixed-pattern-noisy static counts."""

from __future__ import annotations

import numpy as np

from evgrasp.perception.board_detection import refine_corners
from evgrasp.perception.corner_model import fit_corner, fit_corners

SS = 8  # supersampling of the synthetic renders


def dark_fraction(shape, q, t1, t2) -> np.ndarray:
    """Area fraction of each pixel on the black quadrants of an X-junction at ``q``. (H, W)."""
    h, w = shape
    ys, xs = np.mgrid[0 : h * SS, 0 : w * SS]
    x = (xs + 0.5) / SS - 0.5 - q[0]
    y = (ys + 0.5) / SS - 0.5 - q[1]
    d1 = -x * np.sin(t1) + y * np.cos(t1)
    d2 = -x * np.sin(t2) + y * np.cos(t2)
    fine = (d1 * d2 > 0).astype(float)
    return fine.reshape(h, SS, w, SS).mean(axis=(1, 3))


def expected_counts(frac, gain, leak, seconds=20.0) -> np.ndarray:
    """Static-noise counts: rate ~ gain / photocurrent plus leak (as the emulator's pixels)."""
    lam = 2.2e6 - frac * (2.2e6 - 1.0e5)  # white -> black photocurrent [e-/s]
    return seconds * (gain * 2.0e5 / lam + leak)


def test_fit_recovers_corners_under_fixed_pattern_and_shot_noise() -> None:
    rng = np.random.default_rng(11)
    shape = (48, 48)
    gain = np.exp(0.6 * rng.standard_normal(shape))
    leak = 0.1 * np.exp(0.5 * rng.standard_normal(shape))
    low = expected_counts(np.zeros(shape), gain, leak)
    high = expected_counts(np.ones(shape), gain, leak)
    fit_err, subpix_err = [], []
    for _ in range(12):
        q = np.array([24.0, 24.0]) + rng.uniform(-0.5, 0.5, 2)
        t1 = rng.uniform(-0.3, 0.3)
        t2 = t1 + np.pi / 2 + rng.uniform(-0.4, 0.4)  # perspective: lines not orthogonal
        counts = rng.poisson(expected_counts(dark_fraction(shape, q, t1, t2), gain, leak))
        start = q + rng.uniform(-0.7, 0.7, 2)
        dirs = np.array([np.cos(t1), np.sin(t1)]), np.array([np.cos(t2), np.sin(t2)])
        got = fit_corner(counts.astype(float), low, high, start, *dirs, radius=14.0)
        assert got is not None
        fit_err.append(np.linalg.norm(got - q))
        sp = refine_corners(counts / np.maximum(low, 1e-3), start[None])[0]
        subpix_err.append(np.linalg.norm(sp - q))
    fit_rms = float(np.sqrt(np.mean(np.square(fit_err))))
    assert fit_rms < 0.08, fit_rms
    # The model fit beats gradient refinement on the same data by a wide margin.
    assert fit_rms < 0.5 * float(np.sqrt(np.mean(np.square(subpix_err))))


def test_window_levels_without_flat_field() -> None:
    rng = np.random.default_rng(5)
    shape = (40, 40)
    q = np.array([19.3, 20.6])
    ones = np.ones(shape)
    counts = rng.poisson(expected_counts(dark_fraction(shape, q, 0.2, 1.9), ones, 0.1 * ones))
    got = fit_corner(counts.astype(float), None, None, q + [0.6, -0.5],
                     np.array([np.cos(0.2), np.sin(0.2)]), np.array([np.cos(1.9), np.sin(1.9)]),
                     radius=12.0)  # fmt: skip
    assert got is not None and np.linalg.norm(got - q) < 0.15


def test_structureless_window_keeps_the_start() -> None:
    rng = np.random.default_rng(2)
    counts = rng.poisson(5.0, (60, 80)).astype(float)
    start = np.array([[30.0 + 10 * i, 20.0 + 10 * j] for j in range(2) for i in range(2)])
    out = fit_corners(counts, start, (2, 2))
    moved = np.linalg.norm(out - start, axis=1)
    # Either the fit is rejected (start kept) or it stays within the allowed shift.
    assert np.all(moved <= 2.0)


def test_fit_that_moves_too_far_is_rejected_and_the_start_kept() -> None:
    rng = np.random.default_rng(9)
    shape = (48, 48)
    ones = np.ones(shape)
    q = np.array([24.2, 23.7])
    counts = rng.poisson(expected_counts(dark_fraction(shape, q, 0.1, 1.7), ones, 0.1 * ones))
    dirs = np.array([np.cos(0.1), np.sin(0.1)]), np.array([np.cos(1.7), np.sin(1.7)])
    # Started 1 px off, the fit finds the corner; started 3 px off (beyond MAX_SHIFT_PX) the
    # same fit would move too far, so it is refused.
    near = fit_corner(counts.astype(float), None, None, q + [1.0, 0.0], *dirs, radius=14.0)
    assert near is not None and np.linalg.norm(near - q) < 0.2
    far_start = q + [3.0, 0.0]
    assert fit_corner(counts.astype(float), None, None, far_start, *dirs, radius=14.0) is None
