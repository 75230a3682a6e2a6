"""Image quality against the true reflectance: PSNR and SSIM after one affine fit.

Every method's image ``x`` is mapped to ``a x + b`` with (a, b) the least-squares fit to the
truth over all pixels (reconstructions recover reflectance up to the illuminance scale, and
accumulation frames are in counts), then clipped to [0, 1]; PSNR and SSIM use data range 1.
SSIM is Wang et al. (2004): Gaussian window sigma 1.5 px, K1 = 0.01, K2 = 0.03.
"""

from __future__ import annotations

import cv2
import numpy as np


def affine_fit(x: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``a x + b`` fitted to ``truth`` by least squares, clipped to [0, 1]."""
    xf, tf = x.astype(np.float64).ravel(), truth.astype(np.float64).ravel()
    A = np.stack([xf, np.ones_like(xf)], axis=1)
    (a, b), *_ = np.linalg.lstsq(A, tf, rcond=None)
    return np.clip(a * x + b, 0.0, 1.0)


def psnr(x: np.ndarray, truth: np.ndarray) -> float:
    """PSNR [dB] of an already fitted image (data range 1)."""
    mse = float(np.mean((x.astype(np.float64) - truth) ** 2))
    return float("inf") if mse == 0 else 10.0 * np.log10(1.0 / mse)


def ssim(x: np.ndarray, truth: np.ndarray) -> float:
    """Mean SSIM of an already fitted image (data range 1)."""
    c1, c2 = 0.01**2, 0.03**2
    a, b = x.astype(np.float64), truth.astype(np.float64)

    def blur(v):
        return cv2.GaussianBlur(v, (11, 11), 1.5)

    ma, mb = blur(a), blur(b)
    va, vb, cov = blur(a * a) - ma**2, blur(b * b) - mb**2, blur(a * b) - ma * mb
    s = ((2 * ma * mb + c1) * (2 * cov + c2)) / ((ma**2 + mb**2 + c1) * (va + vb + c2))
    return float(s[5:-5, 5:-5].mean())


def scores(x: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """PSNR and SSIM of ``x`` after the affine fit."""
    fitted = affine_fit(x, truth)
    return {"psnr_db": psnr(fitted, truth), "ssim": ssim(fitted, truth)}
