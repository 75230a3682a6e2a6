"""The surface model: from a picture's values to the reflectance of the printed surface.

One function for everything that turns a picture into reflectance: ``evgrasp emulate``'s
input PNGs, the printed sheets of the thesis experiments, the calibration board and the
reconstruction's output encoding (its inverse).

Picture files (PNG, JPEG) are sRGB-encoded by convention, so a print value ``v`` in [0, 1] is
first decoded with the sRGB transfer function (IEC 61966-2-1: ``v / 12.92`` below 0.04045,
else ``((v + 0.055) / 1.055) ** 2.4``). A colour-managed print then reflects, relative to a
perfect white diffuser,

    rho = INK_FLOOR + (PAPER_WHITE - INK_FLOOR) * decode(v)

so that value 0 is full black ink and value 1 is bare paper. The ink floor 0.04 is the
reflectance of a black ink at print density ~1.4 (10^-1.4 = 0.04; typical of office laser and
inkjet blacks, 1.3-1.6); paper white 0.85 is the luminous reflectance of white office paper
(ISO 2471-style measurements give 0.8-0.9). Inputs that are already linear reflectance
(MuJoCo renders, EXR / float images) skip the decoding (``linear=True``) and are only clipped
to [0, 1].
"""

from __future__ import annotations

import numpy as np

PAPER_WHITE = 0.85
"""Reflectance of white office paper (print value 1.0)."""
INK_FLOOR = 0.04
"""Reflectance of full black ink (print value 0.0), and of the black plastic plate."""


def srgb_decode(v: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] to linear values in [0, 1] (IEC 61966-2-1)."""
    v = np.clip(np.asarray(v, dtype=np.float64), 0.0, 1.0)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def srgb_encode(x: np.ndarray) -> np.ndarray:
    """Linear values in [0, 1] to sRGB-encoded values in [0, 1] (inverse of
    :func:`srgb_decode`)."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


def print_reflectance(values: np.ndarray, *, linear: bool = False) -> np.ndarray:
    """Reflectance of a print of picture ``values`` in [0, 1] (any shape; float32 out).

    Args:
        values: Picture values, 0 = black, 1 = white. sRGB-encoded unless ``linear``.
        linear: The values are already linear reflectance (renders, float images): no sRGB
            decoding and no ink floor or paper cap, only a clip to [0, 1].

    Returns:
        Reflectance relative to a perfect white diffuser, in [INK_FLOOR, PAPER_WHITE]
        (in [0, 1] when ``linear``).
    """
    v = np.asarray(values, dtype=np.float64)
    if linear:
        return np.clip(v, 0.0, 1.0).astype(np.float32)
    return (INK_FLOOR + (PAPER_WHITE - INK_FLOOR) * srgb_decode(v)).astype(np.float32)


def print_values(reflectance: np.ndarray, *, linear: bool = False) -> np.ndarray:
    """Picture values in [0, 1] that print as ``reflectance`` (inverse of
    :func:`print_reflectance`; reflectance outside the printable range is clipped to it)."""
    rho = np.asarray(reflectance, dtype=np.float64)
    if linear:
        return np.clip(rho, 0.0, 1.0)
    return srgb_encode((rho - INK_FLOOR) / (PAPER_WHITE - INK_FLOOR))
