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
    """

    rho: np.ndarray
    on: np.ndarray
    off: np.ndarray
    peak: int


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
    total = np.median(on + off, axis=1)
    return RateTable(rho, on, off, int(np.argmax(total)))


def median_rates(preset: SensorPreset, lux: float) -> tuple[np.ndarray, np.ndarray]:
    """(reflectance grid, total rate [Hz] of the median pixel): the "mean-rate curve"."""
    t = rate_table(preset, lux)
    return t.rho, np.median(t.on + t.off, axis=1)
