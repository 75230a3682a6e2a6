"""Fit the pixel model of :mod:`.pixel` to a user's own static recordings.

Input: the statistics (:mod:`.recording_stats`) of recordings of a uniform white card at two
or more known illuminances, optionally plus a lens-capped (dark) recording. Output: a
:class:`~.presets.SensorPreset` with the fitted pixel parameters and the camera's own hot
pixels, and a goodness-of-fit report.

Method (per parameter group, what identifies it):

* **Hot pixels**: pixels whose ON rate is >= :data:`HOT_MIN_HZ` with few OFF events in every
  lit recording and >= 20x the median in the brightest (ON-only and persistent, as measured on
  Gen3 sensors). They are listed with their rate and left out of the likelihood below.
* **Tail population**: a fraction of the pixels with an extra, light-independent, ON-only
  leak (``tail_fraction``, log-normal ``tail_rate`` / ``tail_sigma``, below the hot-pixel
  bound), the fast minority that carries a large share of the events in bright light.
* **Refractory period**: the shortest same-pixel intervals (the 1e-4 quantile of those below
  20 ms), when there are enough of them; else the base preset's value.
* **Noise law, threshold ratio, gain spread, leak law**: a simulated-likelihood fit. A fixed
  set of virtual pixels (:data:`VIRTUAL_PIXELS`, stratified normal draws, the same at every
  step) carries the per-pixel mismatch of a candidate parameter vector; for each recording the
  model's renewal-theory rates give each virtual pixel's count distribution over the
  recording's duration: leak events nearly periodic (``floor(a) + Bernoulli(frac(a))``),
  noise events Poisson, both polarities. The fit matches the measured fractions of pixels with
  at least ``k`` ON (and OFF) events, for ``k`` on a log grid, and the mean rates, by weighted
  least squares (``scipy.optimize.least_squares``, residuals in binomial standard errors).
  A parameter is a candidate only where a recording of the kind that identifies it is present
  (:func:`free_parameters`).
* **Uncertainty and identifiability**: the profile likelihood of each candidate in its
  quadratic (Gauss-Newton) approximation at the solution: covariance ``(J^T J)^-1`` of the
  parameters (log space, residuals in standard errors), scaled by the reduced chi-square when
  it exceeds 1. A candidate whose 90 % interval is wider than :data:`MAX_SPAN` (factor, or
  +-0.25 for the exponent) is not identified: it is held at the base preset's value with its
  prior range (:data:`PRIOR`) and the rest refitted. Fitted parameters carry their 90 %
  interval; :mod:`.sensor_check` propagates both into its prediction intervals.

The threshold scale and the noise-bandwidth scale enter the rates only as ``f_max^2 /
theta^2``: ``theta_on`` is held at the base preset's value and ``noise_bandwidth_max`` absorbs
the scale. The signal path's photoreceptor bandwidth does not show in static recordings and is
held too.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.pixel import (
    PixelParams,
    SensorInstance,
    lognormal_mean,
    static_event_split,
    tail_leak,
)
from evgrasp.perception.events.presets import SensorPreset
from evgrasp.perception.events.recording_stats import RecordingStats, static_check

HOT_MIN_HZ = 5.0
"""A hot pixel fires at least this often [Hz] (ON), in every lit recording."""
VIRTUAL_PIXELS = 4000
"""Virtual pixels carrying the mismatch distribution in the fit."""
MIN_DURATION_S = 5.0
"""Shortest lit recording the fit accepts [s] (a dark one, all noise, may be 0.5 s)."""
TAIL_K = np.array([1, 2, 3, 4, 5, 6, 7, 8, 10, 12, 16, 23, 32, 45, 64, 90, 128, 181, 256, 362, 512])
"""Count thresholds ``k`` of the tail fractions ``P(n >= k)`` that are matched."""

PARAMS = (
    "noise_bandwidth_max",
    "noise_exponent",
    "theta_ratio",
    "noise_gain_sigma",
    "leak_rate",
    "leak_sigma",
    "leak_photo",
    "leak_photo_sigma",
    "tail_fraction",
    "tail_rate",
    "tail_sigma",
    "photo_silent_fraction",
)
"""Parameters fitted by the likelihood. ``dead_fraction`` is counted directly (pixels silent in
a noise-rich recording) and ``refractory`` read from the shortest intervals."""
DEAD_PRIOR = 1e-3
"""Upper end of the prior range of a held dead-pixel fraction (an assumption)."""
MAX_SPAN = 2.0
"""A fitted parameter's 90 % interval must lie within x/÷ this factor of its value."""
PRIOR = {
    "noise_bandwidth_max": 1.2,
    "noise_exponent": 0.15,
    "theta_ratio": 1.15,
    "noise_gain_sigma": 1.2,
    "leak_rate": 2.0,
    "leak_sigma": 1.3,
    "leak_photo": 2.0,
    "leak_photo_sigma": 1.5,
    "tail_fraction": 2.0,
    "tail_rate": 1.5,
    "tail_sigma": 1.5,
    "photo_silent_fraction": 2.0,
}
"""Prior range of a held parameter around the base preset's value: x/÷ factor (``+-`` for
the exponent), how well a Gen3-class sensor's published measurements pin it."""
CONFOUNDED = {"photo_silent_fraction": ("leak_photo_sigma",)}
"""Parameters held with another when it is held: the pixels without the light-driven leak and
that leak's spread shape the same slow end of the bright rate distribution, so one fitted
with the other held at the base value takes the other's share (a 1.4x spread on emulated
cameras with 2-7 % photo-silent pixels held at none)."""
PROFILED = {"leak_rate": "tail_fraction"}
"""Parameter whose interval is its profile likelihood's where that is wider, and the free
parameter that makes it so: the dark leak's mean is carried by its fastest pixels, which the
tail population shares, and the quadratic approximation is too narrow there (an emulated
camera's dark-leak mean 18.7 % off, outside its quadratic interval)."""
PROFILE_FACTORS = (1.25, 1.6, 2.0)
"""Factors at which a profiled parameter's likelihood is checked, outward from the fit."""
PROFILE_DCOST = 1.353
"""Cost rise (half the chi-square) at a 90 % profile-likelihood interval's end: the chi-square
quantile 2.706 of one parameter, times the reduced chi-square."""
PROFILE_NFEV = 20
"""Function evaluations of one profile refit at most."""
ABSENT_PRIOR = {"tail_fraction": 0.1, "photo_silent_fraction": 0.1}
"""Upper end of the prior range of a pixel population the base preset does not have (its
fraction 0): a Gen3-class sensor's fast-leak tail and photo-silent pixels (fitted on the
shared real Gen3 data: 8.5 % and 7.9 % of the pixels)."""
IDENTIFIED_BY = {
    "noise_bandwidth_max": "a dim recording where pixels fire both polarities (~0.1-1 lux at "
    "the sensor, 10 s)",
    "theta_ratio": "a dim recording where pixels fire both polarities (~0.1-1 lux, 10 s)",
    "noise_gain_sigma": "a dim recording where pixels fire both polarities (~0.1-1 lux, 10 s)",
    "noise_exponent": "a second noise-rich level 3x or more apart in light (a lens-capped "
    "--dark recording, 1 s)",
    "leak_rate": "a second leak-dominated level 10x dimmer than the brightest (e.g. 100-300 "
    "lux at the sensor, 120 s: the dark leak shows where the light-driven one is small)",
    "leak_sigma": "a second leak-dominated level 10x dimmer than the brightest (e.g. 100-300 "
    "lux at the sensor, 120 s)",
    "leak_photo": "a leak-dominated (bright, few OFF events) level, >= 40 s, and a second one "
    "10x dimmer",
    "leak_photo_sigma": "a brighter leak-dominated level (>= 40 s) where the light-driven leak "
    "dominates",
    "tail_fraction": "a leak-dominated (bright) level, >= 40 s",
    "tail_rate": "a leak-dominated (bright) level, >= 40 s",
    "tail_sigma": "a leak-dominated (bright) level, >= 40 s",
    "photo_silent_fraction": "a leak-dominated (bright) level, >= 40 s",
}
"""Which recording identifies each parameter (for the ``held`` report)."""
_LINEAR = {"noise_exponent"}  # every other parameter is fitted in log space
_BOUNDS = {
    "noise_bandwidth_max": (0.1, 1e4),
    "noise_exponent": (0.5, 2.5),
    "theta_ratio": (0.2, 5.0),
    "noise_gain_sigma": (0.02, 3.0),
    "leak_rate": (1e-6, 50.0),
    "leak_sigma": (0.02, 4.0),
    "leak_photo": (1e-16, 1e-5),
    "leak_photo_sigma": (0.02, 3.0),
    "tail_fraction": (1e-4, 0.3),
    "tail_rate": (0.02, HOT_MIN_HZ),
    "tail_sigma": (0.05, 2.0),
    "photo_silent_fraction": (1e-4, 0.5),
}


@dataclass(frozen=True)
class Recording:
    """One recording of the fit: its statistics and the photocurrent it was made at.

    Attributes:
        name: File name, for messages.
        stats: Streaming statistics of the recording.
        sensor_lux: White-card illuminance at the sensor plane [lux]; 0 for a dark recording.
    """

    name: str
    stats: RecordingStats
    sensor_lux: float


@dataclass
class FitResult:
    """A fitted preset and how well it fits.

    Attributes:
        preset: The fitted sensor preset (base preset with the fitted values).
        fitted: Fitted parameters and their values.
        held: Parameters held at the base preset's values: value, prior range, the reason and
            the recording that would identify it.
        goodness: Per recording: KS distances of the per-pixel ON / OFF rate distributions,
            active fraction and top-1 % share (measured and fitted) over the recording's
            window, largest tail-fraction errors, relative errors of the mean rates.
        hot_pixels: Number of hot pixels found.
        refractory_s: Refractory period [s].
        warnings: Things the user should know.
        cost: Half the sum of squared residuals (standard errors) at the solution.
        interval: 90 % interval per fitted parameter.
        free: Names of the fitted parameters, in the order of ``x`` and ``cov``.
        x: Fitted values in fit space (log, except ``noise_exponent``).
        cov: Their covariance (quadratic profile likelihood), (n, n).
    """

    preset: SensorPreset
    fitted: dict[str, float]
    held: dict[str, dict]
    goodness: dict[str, dict[str, float]]
    hot_pixels: int
    refractory_s: float
    warnings: list[str] = field(default_factory=list)
    cost: float = 0.0
    interval: dict[str, list[float]] = field(default_factory=dict)
    free: list[str] = field(default_factory=list)
    x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cov: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))


def photocurrent(rec: Recording, preset: SensorPreset) -> float:
    """Photocurrent [e-/s] of a white-card pixel in ``rec`` (dark current included)."""
    return rec.sensor_lux * preset.optics.electrons_per_lux + preset.pixel.dark_current


def check_recordings(recs: list[Recording], base: SensorPreset) -> None:
    """Refuse what cannot be fitted (one-line :class:`EventError`)."""
    if not any(r.sensor_lux > 0 for r in recs):
        raise EventError("sensor fit needs at least one lit recording (REC:LUX); two or more "
                         "illuminances identify more")  # fmt: skip
    shapes = {r.stats.shape for r in recs}
    if len(shapes) > 1:
        desc = ", ".join(f"{r.name} {r.stats.shape[1]}x{r.stats.shape[0]}" for r in recs)
        raise EventError(f"recordings differ in geometry: {desc}")
    h, w = recs[0].stats.shape
    if (w, h) != (base.width, base.height):
        raise EventError(f"recordings are {w}x{h}; base preset {base.name!r} is "
                         f"{base.width}x{base.height} (--base-preset)")  # fmt: skip
    lux = [r.sensor_lux for r in recs if r.sensor_lux > 0]
    if len(set(lux)) < len(lux):
        raise EventError("two recordings have the same illuminance; give distinct levels")
    for r in recs:
        need = MIN_DURATION_S if r.sensor_lux > 0 else 0.5
        if r.stats.duration_s < need:
            raise EventError(f"{r.name} lasts {r.stats.duration_s:.2f} s; the fit needs "
                             f">= {need:g} s of it")  # fmt: skip
        chk = static_check(r.stats)
        if not chk.static:
            raise EventError(f"{r.name} is not a static, steadily lit scene: {chk.reason}")


def hot_bounds(recs: list[Recording]) -> list[float | None]:
    """The hot-pixel rule's ON-rate bound [Hz] per recording (None for a dark one):
    :data:`HOT_MIN_HZ`, and at the brightest also 20x its median."""
    lit = [r for r in recs if r.sensor_lux > 0]
    bright = max(lit, key=lambda r: r.sensor_lux)
    out: list[float | None] = []
    for r in recs:
        if r.sensor_lux <= 0:
            out.append(None)
        elif r is bright:
            med = float(np.median(r.stats.counts[0]) / r.stats.duration_s)
            out.append(max(HOT_MIN_HZ, 20.0 * med))
        else:
            out.append(HOT_MIN_HZ)
    return out


def find_hot_pixels(recs: list[Recording]) -> tuple[np.ndarray, np.ndarray]:
    """Hot-pixel mask (H, W) and each pixel's extra ON rate [Hz] at the brightest recording:
    ON-only (OFF <= 0.2 ON) above the bounds of :func:`hot_bounds` in every lit recording."""
    mask = np.ones(recs[0].stats.shape, dtype=bool)
    for r, bound in zip(recs, hot_bounds(recs), strict=True):
        if bound is None:
            continue
        on = r.stats.counts[0] / r.stats.duration_s
        off = r.stats.counts[1] / r.stats.duration_s
        mask &= (on >= bound) & (off <= 0.2 * on)
    bright = max((r for r in recs if r.sensor_lux > 0), key=lambda r: r.sensor_lux)
    on = bright.stats.counts[0] / bright.stats.duration_s
    return mask, np.where(mask, on - np.median(on), 0.0)


def noise_rich(r: Recording) -> bool:
    """A recording whose pixels fire plenty of OFF (noise) events (>= 0.3 per pixel)."""
    n = r.stats.counts.shape[1] * r.stats.counts.shape[2]
    return bool(r.stats.counts[1].sum() / n >= 0.3)


def dead_pixels(recs: list[Recording]) -> tuple[np.ndarray, bool]:
    """Dead-pixel mask (H, W): no event in any recording, counted only when a noise-rich
    recording is among them (where every live pixel fires); and whether it was measured."""
    rich = [r for r in recs if noise_rich(r)]
    silent = np.ones(recs[0].stats.shape, dtype=bool)
    for r in recs:
        silent &= r.stats.counts.sum(axis=0) == 0
    if not rich or max(float(np.median(r.stats.counts.sum(axis=0))) for r in rich) < 20:
        return np.zeros_like(silent), False
    return silent, True


def refractory(recs: list[Recording], base: float) -> tuple[float, bool]:
    """Refractory period [s] from the shortest intervals of the noise-rich recordings (the
    leak's nearly periodic intervals say nothing about it), and whether it was measured."""
    recs = [r for r in recs if noise_rich(r)]
    if not recs:
        return base, False
    short = sum(r.stats.short for r in recs)
    total = int(short.sum())
    if total < 1000:
        return base, False
    cum = np.cumsum(short)
    k = int(np.searchsorted(cum, max(5, 1e-4 * total)))
    return k * 1e-6, True


def leak_dominated(r: Recording) -> bool:
    """A lit recording where the leak fires a large share of the events: ON at least twice
    OFF (noise alone gives ON / OFF ~ theta_off / theta_on, 1.3 on Gen3 sensors)."""
    on, off = (float(c.sum()) for c in r.stats.counts)
    return r.sensor_lux > 0 and on > 0 and off <= 0.5 * on


def free_parameters(recs: list[Recording], base: SensorPreset) -> tuple[list[str], dict[str, str]]:
    """Which parameters the recordings can identify (candidates; the fit then drops those its
    profile likelihood does not pin), and why the others are held."""
    informative = [photocurrent(r, base) for r in recs if noise_rich(r)]
    lit = sorted((r for r in recs if r.sensor_lux > 0), key=lambda r: r.sensor_lux)
    leaky = [photocurrent(r, base) for r in lit if leak_dominated(r)]
    free, held = [], {}
    noise = ("noise_bandwidth_max", "theta_ratio", "noise_gain_sigma")
    if informative:
        free += list(noise)
    else:
        held.update(dict.fromkeys(noise, "no recording with enough OFF (noise) events"))
    if len(informative) >= 2 and max(informative) / min(informative) >= 3.0:
        free.append("noise_exponent")
    else:
        held["noise_exponent"] = "noise is measured at one light level only"
    light = ("tail_fraction", "tail_rate", "tail_sigma", "photo_silent_fraction")
    dark, photo = ("leak_rate", "leak_sigma"), ("leak_photo", "leak_photo_sigma")
    if not leaky:
        for k in dark + photo + light:
            held[k] = "no leak-dominated recording (all have many OFF events)"
    elif max(leaky) / min(leaky) >= 10.0:
        free += list(dark + photo + light)
    else:
        # One leak-dominated level (or several close together) shows the dark and the
        # light-driven leak only as their sum: fit the part the base preset says dominates
        # there, hold the other.
        lam = max(leaky)
        p = base.pixel
        share = p.leak_photo * lam / max(p.leak_photo * lam + p.leak_rate, 1e-300)
        fit_part, hold_part = (photo, dark) if share >= 0.5 else (dark, photo)
        free += list(fit_part + light)
        for k in hold_part:
            held[k] = ("one leak-dominated level shows the dark and the light-driven leak "
                       "only as their sum")  # fmt: skip
    return free, held


def prior_range(name: str, value: float) -> list[float]:
    """Prior range [lo, hi] of a held parameter around ``value`` (:data:`PRIOR`; from 0 to
    :data:`ABSENT_PRIOR` for a population the base preset does not have)."""
    f = PRIOR[name]
    if name in _LINEAR:
        return [value - f, value + f]
    if value <= 0 and name in ABSENT_PRIOR:
        return [0.0, ABSENT_PRIOR[name]]
    return [value / f, value * f]


def param_value(p: PixelParams, name: str) -> float:
    """A fit parameter's value in ``p`` (``theta_ratio`` = theta_off / theta_on)."""
    return p.theta_off / p.theta_on if name == "theta_ratio" else float(getattr(p, name))


def with_values(p: PixelParams, vals: dict[str, float]) -> PixelParams:
    """``p`` with fit parameters replaced (natural units)."""
    vals = dict(vals)
    ratio = vals.pop("theta_ratio", None)
    if ratio is not None:
        vals["theta_off"] = p.theta_on * ratio
    return dataclasses.replace(p, **vals)


@dataclass(frozen=True)
class Population:
    """Virtual pixels at one light level over one duration: weights and expected counts.

    Attributes:
        w: Weight of each virtual pixel (sums to the population's share of the sensor), (M,).
        mu_on: Expected noise ON events, (M,).
        mu_off: Expected noise OFF events, (M,).
        leak: Expected leak events (nearly periodic), (M,).
        duration: The duration [s].
    """

    w: np.ndarray
    mu_on: np.ndarray
    mu_off: np.ndarray
    leak: np.ndarray
    duration: float

    def sf(self, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """P(n_on >= k) and P(n_off >= k) over the population, for counts ``k`` (K,)."""
        from scipy.special import gammainc

        k = np.asarray(k, np.float64)[:, None]
        mfl = np.floor(self.leak)
        phi = self.leak - mfl

        def sf(j, mu):  # P(Poisson(mu) >= j), 1 for j <= 0 (only pixels that matter computed)
            jj = np.broadcast_to(j, (j.shape[0], mu.size))
            mm = np.broadcast_to(mu, jj.shape)
            # Far from the mean the answer is 0 or 1 to double precision (a Chernoff bound
            # below 1e-20 at 12 standard deviations plus 12 counts): the incomplete gamma
            # function, the fit's costliest call, is evaluated only in the band between.
            band = 12.0 * np.sqrt(mm) + 12.0
            out = (jj <= mm - band).astype(np.float64)
            out[jj <= 0] = 1.0
            need = (jj > 0) & (np.abs(jj - mm) < band) & (self.w > 0) & (mm > 1e-12)
            out[need] = gammainc(np.maximum(jj[need], 1.0), mm[need])
            return out

        j = np.broadcast_to(k - mfl, (k.shape[0], mfl.size))
        f_on = (1 - phi) * sf(j, self.mu_on) + phi * sf(j - 1, self.mu_on)
        total = max(float(self.w.sum()), 1e-300)
        return f_on @ self.w / total, sf(np.broadcast_to(k, j.shape), self.mu_off) @ self.w / total

    def means(self) -> tuple[float, float]:
        """Mean ON and OFF rates [Hz]."""
        total = max(float(self.w.sum()), 1e-300)
        on = float(self.w @ (self.mu_on + self.leak)) / total
        return on / self.duration, float(self.w @ self.mu_off) / total / self.duration

    def p_silent(self) -> np.ndarray:
        """Per virtual pixel: P(no event of either polarity)."""
        return np.where(self.leak < 1.0, 1.0 - self.leak, 0.0) * np.exp(-self.mu_on - self.mu_off)

    def counts(self) -> np.ndarray:
        """Expected events per virtual pixel (both polarities)."""
        return self.mu_on + self.mu_off + self.leak


class TailModel:
    """Count distributions predicted for a parameter vector (fixed virtual pixels).

    Three components of virtual pixels, weighted by the population fractions so that they
    enter smoothly: the typical pixels (:data:`VIRTUAL_PIXELS`, weight ``1 - tail_fraction -
    photo_silent_fraction``), the tail population (with its extra leak) and the pixels without
    the light-driven leak (a quarter as many each)."""

    def __init__(self, base: SensorPreset, recs: list[Recording] | None = None,
                 seed: int = 0) -> None:  # fmt: skip
        from scipy.special import ndtri

        self.base = base
        self.recs = recs or []
        rng = np.random.default_rng(seed)
        self.z = {}
        for comp, m in (("base", VIRTUAL_PIXELS), ("tail", VIRTUAL_PIXELS // 4),
                        ("silent", VIRTUAL_PIXELS // 4)):  # fmt: skip
            q = ndtri((np.arange(m) + 0.5) / m)  # stratified normal quantiles, shuffled
            self.z[comp] = {k: rng.permutation(q) for k in ("on", "off", "g", "d", "p", "t")}
        self.lam = np.array([photocurrent(r, base) for r in self.recs])

    def sensor(self, p: PixelParams, comp: str = "base") -> SensorInstance:
        z = self.z[comp]
        shape = (1, z["on"].size)
        s = SensorInstance.from_normals(
            p, *(z[k].reshape(shape) for k in ("on", "off", "g", "d", "p")), np.zeros(shape)
        )
        if comp == "tail":
            s.leak_dark = s.leak_dark + tail_leak(p, z["t"]).reshape(shape)
        elif comp == "silent":
            s.leak_photo = np.zeros(shape)
        return s

    def population(self, p: PixelParams, lam: float, duration: float,
                   truncate: bool = False) -> Population:  # fmt: skip
        """All components at photocurrent ``lam`` [e-/s] over ``duration`` [s].
        ``truncate``: drop the virtual pixels whose dark leak exceeds ``leak_max`` (as
        :meth:`SensorInstance.sample` redraws them)."""
        weights = {"base": 1.0 - p.tail_fraction - p.photo_silent_fraction,
                   "tail": p.tail_fraction, "silent": p.photo_silent_fraction}  # fmt: skip
        parts = []
        for comp, weight in weights.items():
            m = self.z[comp]["on"].size
            w = np.full(m, max(weight, 0.0) / m)
            if weight <= 0:
                parts.append((w, np.zeros(m), np.zeros(m), np.zeros(m)))
                continue
            s = self.sensor(p, comp)
            lam_a = np.full((1, m), lam)
            n_on, n_off, leak = (a.ravel() for a in static_event_split(lam_a, s, p))
            if truncate and math.isfinite(p.leak_max):
                dark = lognormal_mean(p.leak_rate, p.leak_sigma, self.z[comp]["d"])
                w[dark > p.leak_max] = 0.0
            parts.append((w, n_on * duration, n_off * duration, leak * duration))
        w, a, b, c = (np.concatenate(v) for v in zip(*parts, strict=True))
        if truncate:
            w = w * (1.0 / max(w.sum(), 1e-300))
        return Population(w, a, b, c, duration)

    def predict(self, p: PixelParams, bounds: list[float | None]):
        """Per recording: (P(n_on >= k), P(n_off >= k)) over TAIL_K and the mean ON / OFF
        rates [Hz], over the virtual pixels the hot-pixel rule would keep (``bounds``: its
        ON bound per lit recording [Hz], None if dark)."""
        pops = [self.population(p, lam, r.stats.duration_s)
                for lam, r in zip(self.lam, self.recs, strict=True)]  # fmt: skip
        hot = np.ones(pops[0].w.size, dtype=bool)
        for pop, bound in zip(pops, bounds, strict=True):
            if bound is not None:
                e_on = (pop.mu_on + pop.leak) / pop.duration
                hot &= (e_on >= bound) & (pop.mu_off <= 0.2 * (pop.mu_on + pop.leak))
        out = []
        for pop in pops:
            kept = dataclasses.replace(pop, w=np.where(hot, 0.0, pop.w))
            f_on, f_off = kept.sf(TAIL_K)
            out.append((f_on, f_off, *kept.means()))
        return out, pops, hot


ALT_START = {
    "leak_sigma": 1.5,
    "tail_fraction": 0.04,
    "tail_rate": 1.0,
    "tail_sigma": 0.5,
    "photo_silent_fraction": 0.02,
}
"""The fit's second start (with the dark leak's mean halved): a narrower dark leak and more
tail pixels than a Gen3-class base preset, the other side of their trade-off."""


def alternative_start(p: PixelParams, free: list[str]) -> dict[str, float]:
    """Values of ``free`` for the fit's second start (:data:`ALT_START`), the rest as ``p``."""
    vals = {k: param_value(p, k) for k in free}
    vals.update({k: v for k, v in ALT_START.items() if k in vals})
    if "leak_rate" in vals:
        vals["leak_rate"] *= 0.5
    return vals


def _leak_grid_start(free: list[str], x: np.ndarray, cost, lo: np.ndarray, hi: np.ndarray):
    """Best point of coarse grids over the free leak parameters and, separately, the tail
    population's (others at ``x``), or None when none is free or no grid point beats ``x``."""
    import itertools

    grids = [
        {"photo_silent_fraction": [math.log(v) for v in (0.003, 0.02, 0.06)]},
        {"leak_rate": [math.log(f) for f in (0.5, 1.0, 2.0)],
         "leak_sigma": [math.log(v) for v in (0.4, 0.8, 1.4)]},
        {"leak_photo": [math.log(f) for f in (0.5, 1.0, 2.0)],
         "leak_photo_sigma": [math.log(v) for v in (0.1, 0.3)]},
        {"tail_fraction": [math.log(v) for v in (0.005, 0.02, 0.06)],
         "tail_rate": [math.log(v) for v in (0.4, 1.2, 3.0)],
         "tail_sigma": [math.log(v) for v in (0.3, 0.7)]},
    ]  # fmt: skip
    best, best_cost = None, cost(x)
    for axes in grids:
        idx = {k: free.index(k) for k in axes if k in free}
        names = list(idx)
        if not names:
            continue
        centre = x if best is None else best
        for combo in itertools.product(*(axes[k] for k in names)):
            y = centre.copy()
            for k, v in zip(names, combo, strict=True):
                # Scale factors move the means around the solution; the rest are absolute.
                y[idx[k]] = centre[idx[k]] + v if k in ("leak_rate", "leak_photo") else v
            y = np.clip(y, lo + 1e-9, hi - 1e-9)
            c = cost(y)
            if c < best_cost:
                best, best_cost = y, c
    return best


def measured_tails(rec: Recording, keep: np.ndarray):
    """Measured P(n_on >= k), P(n_off >= k) over TAIL_K, mean ON / OFF rates [Hz], the pixel
    count and the standard errors of the two mean rates [Hz], over the pixels in ``keep``.

    The mean's standard error is the spread of the per-pixel counts over the square root of
    the pixel count: the pixels are one draw of the mismatch population, and a heavy-tailed
    one (a few fast pixels carry a large share of the events) leaves the mean uncertain by
    more than the events' Poisson noise."""
    on = rec.stats.counts[0][keep]
    off = rec.stats.counts[1][keep]
    f_on = np.array([(on >= k).mean() for k in TAIL_K])
    f_off = np.array([(off >= k).mean() for k in TAIL_K])
    t = rec.stats.duration_s
    n = int(keep.sum())
    root = math.sqrt(max(n, 1))
    return (f_on, f_off, float(on.mean() / t), float(off.mean() / t), n,
            float(on.std() / t / root), float(off.std() / t / root))  # fmt: skip


def _k_grid(kmax: int) -> np.ndarray:
    """Counts at which the KS distance is taken: every count to 400, log-spaced above."""
    dense = np.arange(0, min(kmax, 400) + 1)
    if kmax <= 400:
        return dense
    return np.unique(np.concatenate([dense, np.geomspace(400, kmax, 200).astype(np.int64)]))


def top_share(counts: np.ndarray, w: np.ndarray | None = None, top: float = 0.01) -> float:
    """Share of all events carried by the ``top`` fraction of pixels (weighted pixels: ``w``)."""
    c = np.asarray(counts, np.float64).ravel()
    w = np.full(c.size, 1.0 / c.size) if w is None else np.asarray(w, np.float64) / np.sum(w)
    order = np.argsort(-c, kind="stable")
    c, w = c[order], w[order]
    cw = np.cumsum(w)
    take = np.clip(top - (cw - w), 0.0, w)  # the weight of each pixel inside the top share
    total = float(c @ w)
    return float(c @ take / total) if total > 0 else 0.0


def goodness_of(rec: Recording, pop: Population, keep_virtual: np.ndarray, hot: np.ndarray,
                hot_rate: np.ndarray, dead: np.ndarray) -> dict[str, float]:  # fmt: skip
    """Fitted against measured over the recording's window (its duration): KS distances of
    the per-pixel ON and OFF rate (count) distributions over the pixels neither hot nor dead,
    and the active fraction and the top-1 % share over all pixels (the listed hot pixels
    counted with their listed rate on top of the population's mean, the dead ones silent)."""
    on, off = rec.stats.counts[0], rec.stats.counts[1]
    kept = dataclasses.replace(pop, w=np.where(keep_virtual, pop.w, 0.0))
    out = {"window_s": rec.stats.duration_s}
    live = ~hot & ~dead
    for name, meas, idx in (("ks_on", on[live], 0), ("ks_off", off[live], 1)):
        k = _k_grid(int(meas.max(initial=0)) + 1)
        model_cdf = 1.0 - kept.sf(k + 1)[idx]
        meas_cdf = np.searchsorted(np.sort(meas.ravel()), k, side="right") / max(meas.size, 1)
        out[name] = float(np.max(np.abs(model_cdf - meas_cdf)))
    n = on.size
    share_hot, share_dead = hot.sum() / n, dead.sum() / n
    wk = kept.w / max(kept.w.sum(), 1e-300) * (1.0 - share_hot - share_dead)
    mean_count = float(wk @ kept.counts()) / max(1.0 - share_hot - share_dead, 1e-300)
    hot_counts = hot_rate[hot] * rec.stats.duration_s + mean_count
    counts = np.concatenate([kept.counts(), hot_counts])
    w = np.concatenate([wk, np.full(hot_counts.size, 1.0 / n)])
    total = (on + off).ravel()
    out["active_fraction_measured"] = float((total > 0).mean())
    out["active_fraction_fitted"] = float(wk @ (1.0 - kept.p_silent()) + share_hot)
    out["top1_share_measured"] = top_share(total)
    out["top1_share_fitted"] = top_share(counts, w)
    return out


def fit(recs: list[Recording], base: SensorPreset, name: str = "fitted") -> FitResult:
    """Fit ``base``'s pixel model to the recordings (see the module docstring)."""
    from scipy.optimize import least_squares

    check_recordings(recs, base)
    warnings: list[str] = []
    hot_mask, hot_rate = find_hot_pixels(recs)
    dead, measured_dead = dead_pixels(recs)
    keep = ~hot_mask & ~dead
    R, measured_R = refractory(recs, base.pixel.refractory)
    free, held_why = free_parameters(recs, base)
    p0 = dataclasses.replace(base.pixel, refractory=R, hot_fraction=0.0, dead_fraction=0.0)
    start_p = p0
    if p0.tail_fraction == 0.0:  # a base without a tail: start the fit from a small one
        start_p = dataclasses.replace(p0, tail_fraction=0.02, tail_rate=1.0, tail_sigma=0.5)
    if p0.photo_silent_fraction == 0.0:
        start_p = dataclasses.replace(start_p, photo_silent_fraction=0.01)
    model = TailModel(base, recs)
    meas = [measured_tails(r, keep) for r in recs]
    bounds = hot_bounds(recs)

    def to_x(k: str, v: float) -> float:
        return v if k in _LINEAR else math.log(max(v, _BOUNDS[k][0]))

    def params(x: np.ndarray, names: list[str]) -> PixelParams:
        vals = {k: (v if k in _LINEAR else math.exp(v)) for k, v in zip(names, x, strict=True)}
        return with_values(p0, vals)

    def residuals(x: np.ndarray, names: list[str]) -> np.ndarray:
        return residuals_at(params(x, names))

    def residuals_at(p: PixelParams) -> np.ndarray:
        out = []
        pred, _, _ = model.predict(p, bounds)
        for (m_on, m_off, mean_on, mean_off, n, se_on, se_off), (f_on, f_off, e_on, e_off) in zip(
            meas, pred, strict=True
        ):
            for fm, fp in ((m_on, f_on), (m_off, f_off)):
                se = np.sqrt(np.maximum(fm * (1 - fm), 1.0 / n) / n) + 0.005 * fm
                # Tail points beyond the data carry nothing, except that the model must not
                # put events where none were measured (the first point).
                use = (fm > 0) | (np.arange(fm.size) == 0)
                out.append(np.where(use, (fp - fm) / se, 0.0))
            for em_, mm, se in ((e_on, mean_on, se_on), (e_off, mean_off, se_off)):
                if mm > 0:
                    out.append(np.array([(em_ - mm) / max(0.01 * mm + 1e-6, se)]))
        return np.concatenate(out)

    def limits(names: list[str]) -> tuple[np.ndarray, np.ndarray]:
        lo = np.array([_BOUNDS[k][0] if k in _LINEAR else math.log(_BOUNDS[k][0]) for k in names])
        hi = np.array([_BOUNDS[k][1] if k in _LINEAR else math.log(_BOUNDS[k][1]) for k in names])
        return lo, hi

    def solve(names: list[str], x0: np.ndarray, nfev: int, grid: bool):
        lo, hi = limits(names)
        x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
        fun = lambda v: residuals(v, names)  # noqa: E731
        sol = least_squares(fun, x0, bounds=(lo, hi), x_scale=1.0, diff_step=1e-3,
                            max_nfev=nfev, ftol=1e-6, xtol=1e-6)  # fmt: skip
        # The leak spreads have local minima (a wide dark leak can stand in for a wide photo
        # leak or the tail): restart from the best point of a coarse grid when it is better.
        grid_x = None
        if grid:
            cost_of = lambda v: 0.5 * float(np.sum(fun(v) ** 2))  # noqa: E731
            grid_x = _leak_grid_start(names, sol.x, cost_of, lo, hi)
        if grid_x is not None:
            sol2 = least_squares(fun, grid_x, bounds=(lo, hi), x_scale=1.0, diff_step=1e-3,
                                 max_nfev=nfev, ftol=1e-6, xtol=1e-6)  # fmt: skip
            if sol2.cost < sol.cost:
                sol = sol2
        return sol

    def held_covariance(names: list[str], x: np.ndarray, sol) -> np.ndarray:
        """Covariance the held parameters' prior ranges add to the fitted ones: the
        linearised least-squares shift of the fitted parameters when a held one moves to
        either end of its range (one residual evaluation per end); the larger shift, x 0.9
        (a uniform prior's 90 % half-width), is a 90 % half-width per held parameter."""
        pinv = np.linalg.pinv(np.asarray(sol.jac, np.float64), rcond=1e-10)
        at = params(x, names)  # the solution: its residuals are sol.fun
        out = np.zeros((len(names), len(names)))
        for k in PARAMS:
            if k in names:
                continue
            v = param_value(p0, k)
            shifts = [-(pinv @ (residuals_at(with_values(at, {k: end})) - sol.fun))
                      for end in prior_range(k, v) if end != v]  # fmt: skip
            if shifts:
                d = max(shifts, key=lambda s: float(s @ s)) * (0.9 / 1.645)
                out += np.outer(d, d)
        return out

    class _Reached(Exception):
        """The profile's cost fell below its target: the value is compatible."""

    def profile_cost(names: list[str], x: np.ndarray, i: int, value: float,
                     target: float) -> float:  # fmt: skip
        """Lowest cost found with parameter ``i`` fixed at ``value`` (fit space), the others
        refitted from ``x``; stops as soon as it is below ``target``."""
        fixed = x.copy()
        fixed[i] = value
        move = [j for j in range(len(names)) if j != i]
        best = [math.inf]

        def fun(v: np.ndarray) -> np.ndarray:
            y = fixed.copy()
            y[move] = v
            r = residuals(y, names)
            best[0] = min(best[0], 0.5 * float(r @ r))
            if best[0] < target:
                raise _Reached
            return r

        lo, hi = (b[move] for b in limits(names))
        with contextlib.suppress(_Reached):
            least_squares(fun, np.clip(fixed[move], lo + 1e-9, hi - 1e-9), bounds=(lo, hi),
                          diff_step=1e-3, max_nfev=PROFILE_NFEV, ftol=1e-4, xtol=1e-4)  # fmt: skip
        return best[0]

    def profile_widened(names: list[str], x: np.ndarray, cost0: float, s2: float,
                        cov: np.ndarray, i: int) -> np.ndarray:  # fmt: skip
        """``cov`` with parameter ``i``'s variance raised (correlations kept) to the widest
        of :data:`PROFILE_FACTORS` on either side where the profile likelihood stays within
        the 90 % cost rise (:data:`PROFILE_DCOST` x the reduced chi-square)."""
        lo, hi = limits(names)
        target = cost0 + PROFILE_DCOST * s2
        reach = 0.0
        for sign in (1.0, -1.0):
            for f in PROFILE_FACTORS:
                v = x[i] + sign * math.log(f)
                if not lo[i] < v < hi[i] or profile_cost(names, x, i, v, target) >= target:
                    break
                reach = max(reach, math.log(f))
        h = 1.645 * math.sqrt(max(cov[i, i], 1e-300))
        if reach <= h:
            return cov
        scale = np.ones(len(names))
        scale[i] = reach / h
        return cov * np.outer(scale, scale)

    held: dict[str, dict] = {}
    x = np.array([to_x(k, param_value(start_p, k)) for k in free])
    sol, cov = None, np.zeros((0, 0))
    while free:
        first = sol is None
        sol = solve(free, x, 400 if first else 150, grid=first)
        if first:
            # A wide dark leak and the tail population trade against each other (both add
            # light-independent fast pixels): start once more from the tail's side of the
            # trade and keep the better solution.
            x_alt = np.array([to_x(k, v) for k, v in alternative_start(start_p, free).items()])
            sol_alt = solve(free, x_alt, 400, grid=False)
            if sol_alt.cost < sol.cost:
                sol = sol_alt
        x = sol.x
        cov = _covariance(sol)
        span = np.sqrt(np.maximum(np.diag(cov), 0.0)) * 1.645
        limit = np.array([0.25 if k in _LINEAR else math.log(MAX_SPAN) for k in free])
        worst = int(np.argmax(span / limit))
        if span[worst] <= limit[worst]:
            break
        # Hold the worst one, and with it every one that is far out (10x its limit).
        hold = [free[i] for i in {worst, *np.flatnonzero(span > 10 * limit).tolist()}]
        for k in hold:
            i = free.index(k)
            wide = (f"+-{span[i]:.2g}" if k in _LINEAR
                    else f"x/÷ {math.exp(min(span[i], 50.0)):.3g}")  # fmt: skip
            held_why[k] = f"not pinned by these recordings (90 % interval {wide})"
        for k in list(hold):
            for partner in CONFOUNDED.get(k, ()):
                if partner in free and partner not in hold:
                    held_why[partner] = (f"confounded with {k}, which these recordings do not "
                                         "pin: fitted alone it would absorb it")  # fmt: skip
                    hold.append(partner)
        keep = [j for j, k in enumerate(free) if k not in hold]
        free, x = [free[j] for j in keep], x[keep]
    if free:
        # The held parameters are known only to their prior ranges: what they do to the
        # fitted ones (the dark leak fitted at one leak-dominated level absorbs a wrong
        # light-driven one) widens these. (Not a reason to hold: a population held at a
        # base value of none would be lost from every prediction.)
        cov = cov + held_covariance(free, x, sol)
        for k, partner in PROFILED.items():
            if k in free and partner in free:
                cov = profile_widened(free, x, float(sol.cost), _reduced_chi2(sol), cov,
                                      free.index(k))  # fmt: skip
    pixel = params(x, free) if free else p0
    cost = float(sol.cost) if sol is not None and free else 0.0
    interval = {}
    for i, k in enumerate(free):
        h = 1.645 * math.sqrt(max(cov[i, i], 0.0))
        lo_hi = [x[i] - h, x[i] + h] if k in _LINEAR else [math.exp(x[i] - h), math.exp(x[i] + h)]
        interval[k] = lo_hi
    for k in PARAMS:
        if k in free:
            continue
        v = param_value(p0, k)
        held[k] = {"value": v, "prior": prior_range(k, v), "reason": held_why.get(k, "held"),
                   "identify_with": IDENTIFIED_BY[k]}  # fmt: skip
    if not measured_dead:
        held["dead_fraction"] = {"value": base.pixel.dead_fraction,
                                 "prior": [0.0, max(DEAD_PRIOR, base.pixel.dead_fraction)],
                                 "reason": "dead pixels show only where every live pixel fires",
                                 "identify_with": "a dim recording where pixels fire both "
                                 "polarities (~0.1-1 lux, 10 s)"}  # fmt: skip
    if not measured_R:
        held["refractory"] = {"value": R, "prior": [0.5 * R, 2.0 * R],
                              "reason": "too few short intervals to measure it",
                              "identify_with": "a brighter or longer recording"}  # fmt: skip
    _, pops, hot_v = model.predict(pixel, bounds)
    goodness = {}
    for rec, pop, (m_on, m_off, mean_on, mean_off, *_), (f_on, f_off, e_on, e_off) in zip(
        recs, pops, meas, model.predict(pixel, bounds)[0], strict=True
    ):
        g = goodness_of(rec, pop, ~hot_v, hot_mask, hot_rate, dead)
        g.update({
            "tail_on_max_abs": float(np.max(np.abs(f_on - m_on))),
            "tail_off_max_abs": float(np.max(np.abs(f_off - m_off))),
            "mean_on_rel_err": (e_on - mean_on) / mean_on if mean_on > 0 else 0.0,
            "mean_off_rel_err": (e_off - mean_off) / mean_off if mean_off > 0 else 0.0,
            "mean_rel_err": ((e_on + e_off - mean_on - mean_off) / (mean_on + mean_off)
                             if mean_on + mean_off > 0 else 0.0),
        })  # fmt: skip
        goodness[rec.name] = g
    ys, xs = np.nonzero(hot_mask)
    hot = tuple(
        (int(a), int(b), float(max(hot_rate[b, a], HOT_MIN_HZ)))
        for a, b in zip(xs, ys, strict=True)
    )
    n_pix = hot_mask.size
    pixel = dataclasses.replace(
        pixel,
        leak_max=HOT_MIN_HZ,  # pixels above it are listed as hot pixels
        hot_fraction=len(hot) / n_pix,
        dead_fraction=float(dead.mean()) if measured_dead else base.pixel.dead_fraction,
        hot_rate=float(np.median([h[2] for h in hot])) if hot else base.pixel.hot_rate,
    )
    preset = dataclasses.replace(base, name=name, pixel=pixel, hot_pixels=hot, sensor_seed=0)
    fitted = {k: param_value(pixel, k) for k in free}
    if measured_R:
        fitted["refractory"] = R
    if measured_dead:
        fitted["dead_fraction"] = float(dead.mean())
    for k, v in goodness.items():
        if max(v["ks_on"], v["ks_off"]) > 0.05:
            warnings.append(f"{k}: the model fits this recording poorly (KS distance of the "
                            f"per-pixel rates {max(v['ks_on'], v['ks_off']):.2f})")  # fmt: skip
    return FitResult(preset, fitted, held, goodness, len(hot), R, warnings, cost, interval,
                     list(free), np.asarray(x, np.float64), cov)  # fmt: skip


def _reduced_chi2(sol) -> float:
    """Reduced chi-square of a least-squares solution, at least 1 (how much worse than its
    standard errors the model fits)."""
    J = np.asarray(sol.jac, np.float64)
    used = np.any(J != 0, axis=1) | (sol.fun != 0)
    dof = max(int(used.sum()) - J.shape[1], 1)
    return max(1.0, 2.0 * float(sol.cost) / dof)


def _covariance(sol) -> np.ndarray:
    """Parameter covariance at a least-squares solution: ``(J^T J)^-1`` scaled by the reduced
    chi-square when above 1 (the quadratic approximation of the profile likelihood)."""
    J = np.asarray(sol.jac, np.float64)
    return np.linalg.pinv(J.T @ J, rcond=1e-12) * _reduced_chi2(sol)
