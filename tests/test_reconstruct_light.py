"""The illuminance of a static recording without ``--lux``: its brightest uniform area as white.

Emulated pictures (``evk1-vga``, print values as ``evgrasp emulate`` reads them) with a white
area at 30 and 300 lux: the estimate must be within +-35 % (measured: within 13 %, 10 s), say
how sure it is, and say so when there is no uniform bright area to rest on.
"""

from __future__ import annotations

import numpy as np
import pytest

from evgrasp.core.surface import PAPER_WHITE, print_reflectance
from evgrasp.perception.events import EventEmulator, get_preset
from evgrasp.perception.reconstruct.light import estimate_light

VGA = get_preset("evk1-vga")
WINDOW_S = 10.0


def _ramp_and_band() -> np.ndarray:
    """A 0..255 ramp with its right 10 % paper white (sRGB print values in [0, 1])."""
    v = np.tile(np.linspace(0.0, 1.0, VGA.width, dtype=np.float32), (VGA.height, 1))
    v[:, int(0.9 * VGA.width) :] = 1.0
    return v


def _discs_and_card() -> np.ndarray:
    """Gray discs up to 0.8 (bright grays) on a 0.3 gray, and a white card of 1.6 %."""
    rng = np.random.default_rng(0)
    v = np.full((VGA.height, VGA.width), 0.3, np.float32)
    yy, xx = np.mgrid[0 : VGA.height, 0 : VGA.width]
    for _ in range(30):
        cy, cx, r = rng.uniform(0, VGA.height), rng.uniform(0, VGA.width), rng.uniform(10, 60)
        v[(yy - cy) ** 2 + (xx - cx) ** 2 < r * r] = rng.uniform(0.0, 0.8)
    v[200:260, 300:380] = 1.0
    return v


def _counts(values: np.ndarray, lux: float, seconds: float = WINDOW_S) -> np.ndarray:
    rho = print_reflectance(values)
    em = EventEmulator(VGA, scene_lux=lux, seed=1, distortion=False)
    em.reset(rho)
    return em.accumulate_static(rho, seconds)


def _check(values: np.ndarray, lux: float) -> None:
    est = estimate_light(_counts(values, lux), WINDOW_S, VGA)
    print(f"{lux} lux: estimated {est.lux:.1f} ({100 * (est.lux / lux - 1):+.1f} %)")
    assert est.found, est.reason
    assert abs(est.lux / lux - 1.0) < 0.35
    # How sure: bounds around the estimate, an uncertainty that is neither zero nor useless.
    assert est.lux_low < est.lux < est.lux_high
    assert 0.03 < est.relative_sigma < 0.25
    assert "paper white" in est.reason and est.white_pixels > 0.002 * VGA.width * VGA.height


@pytest.mark.parametrize("lux", [30.0, 300.0])
def test_white_band_gives_the_illuminance(lux) -> None:
    _check(_ramp_and_band(), lux)


@pytest.mark.slow
@pytest.mark.parametrize("lux", [30.0, 300.0])
def test_small_white_card_among_bright_grays_gives_the_illuminance(lux) -> None:
    _check(_discs_and_card(), lux)


def test_no_uniform_bright_area_is_said() -> None:
    """A fine random texture has no uniform area: the estimate says it found none."""
    rng = np.random.default_rng(3)
    tiles = rng.uniform(0.0, 1.0, (VGA.height // 4, VGA.width // 4)).astype(np.float32)
    values = np.kron(tiles, np.ones((4, 4), np.float32))
    est = estimate_light(_counts(values, 30.0), WINDOW_S, VGA)
    assert not est.found and est.lux_low is None
    assert est.reason


def test_reconstruction_without_lux_uses_it_and_puts_white_at_paper() -> None:
    """End to end: the white band comes back as paper white (the old estimate saturated it)."""
    from evgrasp.perception.reconstruct.reconstruction import reconstruct_counts

    values = _ramp_and_band()
    counts = _counts(values, 30.0)
    rec = reconstruct_counts(counts, WINDOW_S, VGA)
    assert rec.lux_estimated and rec.light is not None and rec.light.found
    band = rec.reflectance[:, int(0.92 * VGA.width) :]
    assert abs(float(np.median(band)) - PAPER_WHITE) < 0.15
    mid = rec.reflectance[:, VGA.width // 2 - 10 : VGA.width // 2 + 10]
    assert abs(float(np.median(mid)) - float(print_reflectance(np.float32(0.5)))) < 0.08
