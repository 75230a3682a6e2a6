"""The forward model a reconstruction inverts: reflectance -> ON / OFF counts of a static pixel.

A pixel of reflectance ``rho`` under scene illuminance ``lux`` gets the photocurrent
:func:`~evgrasp.perception.events.radiometry.photoelectron_rate` gives an image value ``rho``
and fires at the mean static rates of :func:`~evgrasp.perception.events.pixel.
expected_static_rates` (shot noise, leak, refractory period). Its own mismatch (noise gain,
thresholds, leak) is unknown, so the likelihood of its counts is a mixture over ``M`` pixels
drawn from the preset's mismatch law: that mixture is the over-dispersion seen across a real
sensor. With a flat field the gain is known per pixel and drops out of the mixture.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from evgrasp.perception.events.pixel import SensorInstance, expected_static_rates
from evgrasp.perception.events.presets import SensorPreset
from evgrasp.perception.events.radiometry import photoelectron_rate

GRID_SIZE = 96
"""Reflectance levels of the likelihood grid (log-spaced)."""
RHO_RANGE = (0.003, 2.0)
"""Reflectance range of the grid: black ink to above paper white (glossy highlights)."""
MIXTURE_SIZE = 48
"""Mismatch draws of the likelihood mixture."""


@dataclass(frozen=True)
class RateTable:
    """Mean ON / OFF rates [Hz] over the reflectance grid for ``M`` mismatch draws.

    Attributes:
        rho: Reflectance grid, shape (K,), increasing.
        on: ON rates, shape (K, M).
        off: OFF rates, shape (K, M).
        peak: Index of the grid level with the highest median total rate: levels below it
            are the dark branch of a non-monotone rate curve (0 when the curve is monotone).
        floor: Variance of ``log(rho)`` that no window length removes, per level, shape
            (K,): the spread of the levels at which the mismatch draws give the same total
            rate (see :func:`mismatch_floor`).
    """

    rho: np.ndarray
    on: np.ndarray
    off: np.ndarray
    peak: int
    floor: np.ndarray


def rate_table(
    preset: SensorPreset, lux: float, *, gain_sigma: float | None = None, seed: int = 0
) -> RateTable:
    """The table for ``preset`` at scene illuminance ``lux``. ``gain_sigma`` replaces the
    preset's noise-gain spread in the mixture (a flat field leaves only its residual). Hot
    pixels are left out (the estimator treats them as outliers)."""
    rho = np.geomspace(*RHO_RANGE, GRID_SIZE)
    p = preset.pixel
    sigma = p.noise_gain_sigma if gain_sigma is None else gain_sigma
    pixel = dataclasses.replace(p, hot_fraction=0.0, noise_gain_sigma=sigma)
    sensor = SensorInstance.sample((1, MIXTURE_SIZE), pixel, np.random.default_rng(seed))
    lam = photoelectron_rate(rho.astype(np.float32)[:, None], lux, preset.optics, p.dark_current)
    on, off = expected_static_rates(lam.astype(np.float64), sensor, pixel)
    peak = int(np.argmax(np.median(on + off, axis=1)))
    return RateTable(rho, on, off, peak, mismatch_floor(np.log(rho), on + off, peak))


def mismatch_floor(z: np.ndarray, total: np.ndarray, peak: int, n_rates: int = 64) -> np.ndarray:
    """Per-level variance of ``z`` among mismatch draws that give one total rate. Shape (K,).

    A pixel's counts pin its rates ever more tightly as the window grows, but not its gain:
    pixels of the same total rate sit at levels spread by this variance however long one
    records. A finite mixture can put a pixel's posterior below it (its ON / OFF split then
    selects a handful of draws, and their levels are a small random sample): the estimator
    holds each pixel's variance at or above it, so the spatial prior does not trust such
    pixels more than the sensor allows.

    Args:
        z: Log reflectance grid, shape (K,), increasing.
        total: Total rate [Hz] per level and draw, shape (K, M).
        peak: First level of the bright branch (the one inverted here).
    """
    zb = z[peak:]
    # The bright branch's rate falls with light; a draw's bumps are flattened so that each
    # one inverts (rate -> level) uniquely.
    L = np.minimum.accumulate(np.log(np.maximum(total[peak:], 1e-300)), axis=0)
    lo, hi = L.min(axis=0).max(), L.max(axis=0).min()
    if not hi > lo:
        return np.zeros(z.size)
    rates = np.linspace(lo, hi, n_rates)
    levels = np.array([np.interp(rates, L[::-1, m], zb[::-1]) for m in range(L.shape[1])])
    centre, var = np.median(levels, axis=0), levels.var(axis=0)
    order = np.argsort(centre)
    return np.interp(z, centre[order], var[order])


def median_rates(preset: SensorPreset, lux: float) -> tuple[np.ndarray, np.ndarray]:
    """(reflectance grid, total rate [Hz] of the median pixel): the "mean-rate curve"."""
    t = rate_table(preset, lux)
    return t.rho, np.median(t.on + t.off, axis=1)
