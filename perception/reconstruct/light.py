"""The scene illuminance of a static recording, from its brightest uniform area taken as white.

Reflectance and illuminance enter a static pixel only as their product: the photocurrent of
:func:`~evgrasp.perception.events.radiometry.photoelectron_rate` depends on ``E = rho * lux``
(in [lux], the illuminance a perfect white diffuser would need for the same signal). Counts
alone therefore fix ``E`` of every area, never ``lux``; with one known reflectance in the
picture they fix both. :func:`estimate_light` assumes the brightest uniform area is paper white
(:data:`evgrasp.core.surface.PAPER_WHITE`) and says how sure it is:

1. **Find the area** (on the even pixels, ``(x + y) % 2 == 0``): the ON and OFF counts, hot
   pixels left out, are averaged over a Gaussian window that holds about
   :data:`EVENTS_PER_WINDOW` events at the brightest surface, and each window's level ``E`` is
   the one whose mean ON / OFF rates fit it best (in bright light the OFF rate tells levels
   apart far better than the total). The area is the largest connected set (after a closing)
   of levels within :data:`TOLERANCE` noise sigmas of the brightest (the map's 99.5 %
   quantile); the noise is measured, as the even map against the odd pixels' map.
2. **Its level**, from the odd pixels of the area only (independent of the choice, so choosing
   the brightest does not bias it): the likelihood of their ON / OFF counts, each pixel a
   draw from the preset's mismatch law (a mixture of :data:`MIXTURE_DRAWS` draws: the leak's
   wide spread makes the mean rate rest on the tail) with Poisson counts, on a grid of ``E``;
   ``lux = E / PAPER_WHITE`` at the posterior mean.
3. **How sure**: the posterior standard deviation of ``log E``, with
   :data:`SYSTEMATIC_SIGMA` added, is ``relative_sigma``; ``lux_low`` / ``lux_high`` are the
   +-2 sigma bounds. Too small an area, or a level the counts do not pin (a short window in
   bright light, where the leak floor sets the rate), gives ``found = False`` and a reason:
   pass ``--lux`` then.

Measured (``tests/test_reconstruct_light.py``, ``evk1-vga``, 10 s windows, a white band of
10 % or a white card of 1.6 % of the picture): within 13 % at 30 and 300 lux. A 2 s window at
300 lux (0.03 events per white pixel) can miss a small card by 60 %.

Nothing here can tell a white area from a uniform gray one: a scene without white gets an
illuminance too low by the gray's reflectance over paper white's (the reason says so).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from evgrasp.core.surface import PAPER_WHITE
from evgrasp.perception.events.pixel import SensorInstance, expected_static_rates
from evgrasp.perception.events.presets import SensorPreset
from evgrasp.perception.events.radiometry import photoelectron_rate

EVENTS_PER_WINDOW = 150.0
"""Events the averaging window should hold at the brightest area (Poisson error ~8 %)."""
MAX_WINDOW_SIGMA_PX = 24.0
"""Widest averaging window (Gaussian sigma) [px]."""
LOW_QUANTILE = 0.005
"""The brightest level: this upper quantile of the smoothed map (the white's upper noise)."""
TOLERANCE = 2.0
"""The area: levels down to the brightest minus this many noise sigmas of the map (the
brightest is about 2.6 sigma above the white's mean: this takes the white's brighter part
and leaves out bright grays, which at high light differ from white by little)."""
MIN_AREA_FRACTION = 0.002
"""Smallest white area accepted, as a fraction of the image (600 px at VGA)."""
MAX_SIGMA = 0.25
"""Largest standard deviation of ``log(lux)`` at which the level counts as identified."""
SYSTEMATIC_SIGMA = 0.05
"""Added (in quadrature) to the counts' own error: the area is uniform only so far."""
MIXTURE_DRAWS = 4096
"""Mismatch draws of the mixture: the leak's spread is wide, and the mean rate of an area
(what its counts measure) rests on the tail: 256 draws put it 40 % low at 300 lux."""
COARSE_SIZE = 100
MAP_SIZE = 720
FINE_SIZE = 41
E_RANGE = (1e-3, 1e6)
"""Range of ``E = rho * lux`` [lux] of the inverted curve."""


@dataclass(frozen=True)
class LightEstimate:
    """The illuminance a recording implies if its brightest uniform area is paper white.

    Attributes:
        lux: The estimate [lux] (``None`` when nothing could be estimated).
        lux_low: Lower bound (-2 sigma) [lux], or None.
        lux_high: Upper bound (+2 sigma) [lux], or None.
        relative_sigma: Standard deviation of ``log(lux)`` (about the relative error), or None.
        found: A white area large enough was found and its level identified.
        white_pixels: Pixels of the area.
        white_events: Events (ON + OFF) in the area.
        reason: What the estimate rests on, or why it could not be made.
    """

    lux: float | None
    lux_low: float | None
    lux_high: float | None
    relative_sigma: float | None
    found: bool
    white_pixels: int
    white_events: int
    reason: str

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def rate_curves(
    preset: SensorPreset, e: np.ndarray, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """ON and OFF rates [Hz] at ``E`` (shape (K,), [lux]) for :data:`MIXTURE_DRAWS` pixels
    drawn from ``preset``'s mismatch law (hot pixels left out). Shapes (K, M)."""
    pixel = dataclasses.replace(preset.pixel, hot_fraction=0.0)
    sensor = SensorInstance.sample((1, MIXTURE_DRAWS), pixel, np.random.default_rng(seed))
    lam = photoelectron_rate(e.astype(np.float32)[:, None], 1.0, preset.optics, pixel.dark_current)
    return expected_static_rates(lam.astype(np.float64), sensor, pixel)


def area_log_likelihood(
    n_on: np.ndarray, n_off: np.ndarray, duration: float, on: np.ndarray, off: np.ndarray
) -> np.ndarray:
    """log P(the area's counts | E) on the grid, shape (K,): each pixel an independent draw
    from the mismatch law (a mixture over the ``M`` draws), Poisson ON / OFF counts given it.
    ``n_on`` / ``n_off``: the area's per-pixel counts, shape (N,)."""
    pairs, mult = np.unique(np.stack([n_on, n_off], axis=1), axis=0, return_counts=True)
    mu_on, mu_off = on * duration, off * duration  # (K, M)
    l_on, l_off = np.log(np.maximum(mu_on, 1e-300)), np.log(np.maximum(mu_off, 1e-300))
    out = np.zeros(on.shape[0])
    for (a, b), w in zip(pairs, mult, strict=True):
        ll = a * l_on - mu_on + b * l_off - mu_off  # (K, M)
        top = ll.max(axis=1, keepdims=True)
        out += w * (top[:, 0] + np.log(np.mean(np.exp(ll - top), axis=1)))
    return out


def _hot(total: np.ndarray) -> np.ndarray:
    """Pixels far above their neighbourhood (hot pixels): not part of any surface."""
    local = cv2.medianBlur(np.minimum(total, 65535).astype(np.uint16), 5).astype(np.float32)
    return (total >= 20) & (total > 10.0 * np.maximum(local, 1.0))


def _white_area(top_map: np.ndarray, other: np.ndarray, sigma: float) -> np.ndarray:
    """Step 1: mask of the brightest uniform area of the level map ``top_map`` (log E, from
    the even pixels); ``other``: the same map from the odd pixels, for its noise."""
    finite = top_map[np.isfinite(top_map)]
    if finite.size == 0:
        return np.zeros(top_map.shape, bool)
    top = float(np.quantile(finite, 1.0 - LOW_QUANTILE))
    # The map's own noise where it is bright: the even map against the odd one (Poisson,
    # mismatch and its spatial texture, whatever they are).
    bright = np.isfinite(top_map) & np.isfinite(other) & (top_map >= np.quantile(finite, 0.95))
    d = (top_map[bright] - other[bright]) / np.sqrt(2.0)
    noise = 1.4826 * float(np.median(np.abs(d - np.median(d)))) if d.size else 1.0
    cand = (top_map >= top - TOLERANCE * max(noise, 0.01)).astype(np.uint8)
    # Inside a uniform area the noise scatters the candidates: closing joins them.
    r = max(2, int(np.ceil(sigma)))
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    cand = cv2.morphologyEx(cand, cv2.MORPH_CLOSE, disc, borderType=cv2.BORDER_REFLECT)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(cand, connectivity=8)
    if n <= 1:
        return np.zeros(top_map.shape, bool)
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == best


def _window_sigma(total: np.ndarray, ok: np.ndarray) -> float:
    """Gaussian sigma [px] whose window holds EVENTS_PER_WINDOW events of one parity at the
    brightest surface (counted as the 1 % of pixels with the fewest events nearby)."""
    local = cv2.blur(np.where(ok, total, 0).astype(np.float32), (9, 9))
    n = cv2.blur(ok.astype(np.float32), (9, 9))
    per_px = np.where(n > 0.5, local / np.maximum(n, 1e-6), np.inf)
    low = max(float(np.quantile(per_px[np.isfinite(per_px)], 0.01)), 1e-3)
    return float(
        np.clip(np.sqrt(EVENTS_PER_WINDOW / (2.0 * np.pi * low)), 1.5, MAX_WINDOW_SIGMA_PX)
    )


def _level_map(
    counts: np.ndarray, duration: float, use: np.ndarray, sigma: float, log_e, m_on, m_off
) -> np.ndarray:
    """log E [lux] of each pixel's neighbourhood (Gaussian window of the ``use`` pixels): the
    level whose mean ON / OFF rates (``m_on``, ``m_off``: shape (K,), at ``log_e``) best
    explain the window's ON and OFF counts (Poisson). -inf where the window is empty."""
    w = use.astype(np.float32)
    den = cv2.GaussianBlur(w, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    rates = []
    for c in counts:
        num = cv2.GaussianBlur(
            c.astype(np.float32) * w, (0, 0), sigma, borderType=cv2.BORDER_REFLECT
        )
        rates.append(num / np.maximum(den, 1e-6) / duration)
    # The window is smooth at its own scale: solve on a grid of sigma / 2, then interpolate.
    step = int(np.clip(sigma // 2, 1, 8))
    r_on, r_off = (r[::step, ::step].astype(np.float64) for r in rates)
    best = np.full(r_on.shape, -np.inf)
    out = np.empty(r_on.shape)
    for k in range(log_e.size):
        score = r_on * np.log(m_on[k]) - m_on[k] + r_off * np.log(m_off[k]) - m_off[k]
        better = score > best
        best[better], out[better] = score[better], log_e[k]
    h, w = use.shape
    full = cv2.resize(out.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    if (
        step > 1
    ):  # resize aligns pixel centres: shift so that sample (i, j) sits at (i*step, j*step)
        m = np.float32([[1, 0, -(step - 1) / 2], [0, 1, -(step - 1) / 2]])
        full = cv2.warpAffine(full, m, (w, h), borderMode=cv2.BORDER_REPLICATE)
    return np.where(den > 1e-3, full, -np.inf)


def estimate_light(counts: np.ndarray, duration: float, preset: SensorPreset) -> LightEstimate:
    """The scene illuminance of ON / OFF ``counts`` (2, H, W) over ``duration`` [s], if the
    brightest uniform area is paper white (see the module docstring)."""
    total = counts.sum(axis=0).astype(np.float32)
    ok = ~_hot(total)
    h, w = total.shape
    even = np.add.outer(np.arange(h), np.arange(w)) % 2 == 0
    # Mean rates over the mismatch law on a coarse grid: a window's counts are a sum over
    # many pixels. ON and OFF both: in bright light the OFF rate tells levels apart best.
    log_e = np.linspace(*np.log(E_RANGE), COARSE_SIZE)
    on, off = rate_curves(preset, np.exp(log_e))
    m_on, m_off = np.maximum(on.mean(axis=1), 1e-12), np.maximum(off.mean(axis=1), 1e-12)
    sigma = _window_sigma(total, ok)
    # The maps on a finer grid (their noise estimate needs levels finer than the coarse grid).
    fine = np.linspace(log_e[0], log_e[-1], MAP_SIZE)
    m_on = np.exp(np.interp(fine, log_e, np.log(m_on)))
    m_off = np.exp(np.interp(fine, log_e, np.log(m_off)))
    # Found on the even pixels, measured on the odd ones: their counts are independent, so
    # choosing the brightest does not bias the measured level.
    top_map = _level_map(counts, duration, ok & even, sigma, fine, m_on, m_off)
    other = _level_map(counts, duration, ok & ~even, sigma, fine, m_on, m_off)
    area = _white_area(top_map, other, sigma)
    measure = area & ~even & ok
    n = int(area.sum())
    events = int(total[measure].sum())
    none = LightEstimate(None, None, None, None, False, n, events, "")
    if n < MIN_AREA_FRACTION * total.size:
        why = f"no uniform bright area (largest {n} px, need {MIN_AREA_FRACTION:.1%} of the image)"
        return dataclasses.replace(none, reason=why)
    n_on, n_off = counts[0][measure], counts[1][measure]
    # The coarse grid over all of E_RANGE, then a fine one around its best level.
    ll = area_log_likelihood(n_on, n_off, duration, on, off)
    k = int(np.argmax(ll))
    step = log_e[1] - log_e[0]
    log_e = np.linspace(log_e[k] - 4 * step, log_e[k] + 4 * step, FINE_SIZE)
    ll = area_log_likelihood(n_on, n_off, duration, *rate_curves(preset, np.exp(log_e)))
    post = np.exp(ll - ll.max())
    post /= post.sum()
    mean = float((post * log_e).sum())
    sigma = float(np.sqrt(max((post * (log_e - mean) ** 2).sum(), 0.0)))
    sigma = float(np.hypot(sigma, SYSTEMATIC_SIGMA))
    lux = float(np.exp(mean) / PAPER_WHITE)
    if sigma > MAX_SIGMA:
        why = (
            f"the brightest area ({n} px, {events} events) does not pin its level "
            f"(log sigma {sigma:.2f}; too bright or too short a window)"
        )
        return dataclasses.replace(none, lux=lux, relative_sigma=sigma, reason=why)
    return LightEstimate(
        lux,
        lux * float(np.exp(-2 * sigma)),
        lux * float(np.exp(2 * sigma)),
        sigma,
        True,
        n,
        events,
        f"brightest uniform area ({n} px, {events} events) taken as paper white "
        f"({PAPER_WHITE:g}); a scene without white gives too low a value: pass --lux",
    )
