"""The two baselines a reconstruction is compared with, on the same events.

(a) The thesis's accumulation frame: inverted total counts. (b) Per-pixel inversion of the
preset's mean-rate curve (the median pixel's total rate vs reflectance, bright branch). Each
is blurred with the Gaussian of :data:`BLURS` that scores best against the truth: the
baselines get the truth's help, the estimator does not.
"""

from __future__ import annotations

import cv2
import numpy as np

from evgrasp.perception.events.presets import SensorPreset
from evgrasp.perception.reconstruct.forward import median_rates
from evgrasp.perception.reconstruct.metrics import scores

BLURS = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0)
"""Gaussian sigmas [px] the baselines choose from."""


def accumulation(counts: np.ndarray) -> np.ndarray:
    """Baseline (a) before blurring: inverted total counts. Shape (H, W)."""
    total = counts.sum(axis=0).astype(np.float32)
    return total.max() - total


def curve_inversion(
    counts: np.ndarray, duration: float, preset: SensorPreset, lux: float
) -> np.ndarray:
    """Baseline (b) before blurring: the reflectance whose median-pixel rate equals the
    pixel's rate (bright branch of the curve; clamped at its ends). Shape (H, W)."""
    rho, rate = median_rates(preset, lux)
    peak = int(np.argmax(rate))
    rho, rate = rho[peak:], rate[peak:]  # decreasing with reflectance
    measured = counts.sum(axis=0) / duration
    # np.interp needs increasing x: walk the curve from bright to dark.
    return np.interp(measured, rate[::-1], rho[::-1]).astype(np.float32)


def best_blur(image: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, float, dict]:
    """(blurred image, sigma, scores) of the best sigma of :data:`BLURS` against ``truth``."""
    best = None
    for s in BLURS:
        x = image if s == 0 else cv2.GaussianBlur(image, (0, 0), s)
        sc = scores(x, truth)
        if best is None or sc["psnr_db"] > best[2]["psnr_db"]:
            best = (x, s, sc)
    return best
