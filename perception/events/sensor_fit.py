"""Fit the pixel model of :mod:`.pixel` to a user's own static recordings.

Input: the statistics (:mod:`.recording_stats`) of recordings of a uniform white card at two
or more known illuminances, optionally plus a lens-capped (dark) recording. Output: a
:class:`~.presets.SensorPreset` with the fitted pixel parameters and the camera's own hot
pixels, and a goodness-of-fit report.

Method (per parameter group, what identifies it):

* **Hot pixels**: pixels whose ON rate is >= :data:`HOT_MIN_HZ` and >= 20x the median in every
  lit recording, with few OFF events (ON-only and persistent, as measured on Gen3 sensors).
  They are listed with their rate and left out of everything below.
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
  A parameter is fitted only where the recordings identify it (see :func:`free_parameters`);
  the others keep the base preset's values and are listed as held.

The threshold scale and the noise-bandwidth scale enter the rates only as ``f_max^2 /
theta^2``: ``theta_on`` is held at the base preset's value and ``noise_bandwidth_max`` absorbs
the scale. The signal path's photoreceptor bandwidth does not show in static recordings and is
held too.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.pixel import PixelParams, SensorInstance, static_event_split
from evgrasp.perception.events.presets import SensorPreset
from evgrasp.perception.events.recording_stats import RecordingStats, static_check

HOT_MIN_HZ = 5.0
"""A hot pixel fires at least this often [Hz] (ON), in every lit recording."""
VIRTUAL_PIXELS = 4000
"""Virtual pixels carrying the mismatch distribution in the fit."""
MIN_DURATION_S = 5.0
"""Shortest lit recording the fit accepts [s] (a dark one, all noise, may be 0.5 s)."""
TAIL_K = np.array([1, 2, 3, 4, 6, 8, 11, 16, 23, 32, 45, 64, 90, 128, 181, 256, 362, 512])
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
)
"""Fitted parameters (``theta_ratio`` = ``theta_off / theta_on``)."""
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
        fitted: Names of the fitted parameters, with values.
        held: Names of the parameters held at the base preset's values, with the reason.
        goodness: Per recording: largest tail-fraction error (ON, OFF), relative error of the
            mean ON and OFF rates.
        hot_pixels: Number of hot pixels found.
        warnings: Things the user should know (e.g. a parameter the recordings do not
            identify).
    """

    preset: SensorPreset
    fitted: dict[str, float]
    held: dict[str, str]
    goodness: dict[str, dict[str, float]]
    hot_pixels: int
    refractory_s: float
    warnings: list[str] = field(default_factory=list)
    cost: float = 0.0
    """Half the sum of squared residuals (binomial standard errors) at the solution."""


def photocurrent(rec: Recording, preset: SensorPreset) -> float:
    """Photocurrent [e-/s] of a white-card pixel in ``rec`` (dark current included)."""
    return rec.sensor_lux * preset.optics.electrons_per_lux + preset.pixel.dark_current


def check_recordings(recs: list[Recording], base: SensorPreset) -> None:
    """Refuse what cannot be fitted (one-line :class:`EventError`)."""
    if sum(r.sensor_lux > 0 for r in recs) < 2:
        raise EventError("sensor fit needs recordings at two or more illuminances (REC:LUX)")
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
    """The hot-pixel rule's ON-rate bound [Hz] per recording (None for a dark one)."""
    return [
        max(HOT_MIN_HZ, 20.0 * float(np.median(r.stats.counts[0]) / r.stats.duration_s))
        if r.sensor_lux > 0 else None
        for r in recs
    ]  # fmt: skip


def find_hot_pixels(recs: list[Recording]) -> tuple[np.ndarray, np.ndarray]:
    """Hot-pixel mask (H, W) and each pixel's extra ON rate [Hz] at the brightest recording."""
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


def refractory(recs: list[Recording], base: float) -> tuple[float, bool]:
    """Refractory period [s] from the shortest intervals, and whether it was measured."""
    short = sum(r.stats.short for r in recs)
    total = int(short.sum())
    if total < 1000:
        return base, False
    cum = np.cumsum(short)
    k = int(np.searchsorted(cum, max(5, 1e-4 * total)))
    return k * 1e-6, True


def free_parameters(recs: list[Recording], base: SensorPreset) -> tuple[list[str], dict[str, str]]:
    """Which parameters the recordings identify, and why the others are held."""
    informative = []  # recordings where noise (OFF events) is plentiful
    for r in recs:
        n = r.stats.counts.shape[1] * r.stats.counts.shape[2]
        if r.stats.counts[1].sum() / n >= 0.3:
            informative.append(photocurrent(r, base))
    lit = sorted((r for r in recs if r.sensor_lux > 0), key=lambda r: r.sensor_lux)
    bright = lit[-1]
    b_on, b_off = (float(c.sum()) for c in bright.stats.counts)
    free, held = [], {}
    if informative:
        free += ["noise_bandwidth_max", "theta_ratio", "noise_gain_sigma"]
    else:
        for k in ("noise_bandwidth_max", "theta_ratio", "noise_gain_sigma"):
            held[k] = "no recording with enough OFF (noise) events: add a dimmer one"
    if len(informative) >= 2 and max(informative) / min(informative) >= 3.0:
        free.append("noise_exponent")
    else:
        held["noise_exponent"] = ("needs two noise-rich recordings 3x apart in light (a dim "
                                  "one and --dark)")  # fmt: skip
    if b_off <= 0.1 * b_on:  # the brightest recording is leak-dominated
        free += ["leak_rate", "leak_sigma"]
        ratio = photocurrent(bright, base) / photocurrent(lit[0], base)
        photo = base.pixel.leak_photo * photocurrent(bright, base)
        share = photo / max(photo + base.pixel.leak_rate, 1e-300)
        if ratio >= 10.0:
            free.append("leak_photo")
            if share >= 0.2:
                free.append("leak_photo_sigma")
            else:
                held["leak_photo_sigma"] = (
                    f"the light-driven leak is only ~{share:.0%} of the leak at the brightest "
                    "level: add a brighter recording to measure its spread"
                )
        else:
            held["leak_photo"] = held["leak_photo_sigma"] = (
                "needs lit recordings 10x apart in light"
            )
    else:
        for k in ("leak_rate", "leak_sigma", "leak_photo", "leak_photo_sigma"):
            held[k] = "no leak-dominated recording: add a brighter one"
    return free, held


class TailModel:
    """Tail fractions and mean rates predicted for a parameter vector (fixed virtual pixels)."""

    def __init__(self, base: SensorPreset, recs: list[Recording], seed: int = 0) -> None:
        self.base = base
        self.recs = recs
        rng = np.random.default_rng(seed)
        m = VIRTUAL_PIXELS
        # Stratified normal quantiles, independently shuffled per variable.
        from scipy.special import ndtri

        q = ndtri((np.arange(m) + 0.5) / m)
        self.z = {k: rng.permutation(q) for k in ("on", "off", "g", "d", "p")}
        self.lam = np.array([photocurrent(r, base) for r in recs])

    def sensor(self, p: PixelParams) -> SensorInstance:
        z, shape = self.z, (1, VIRTUAL_PIXELS)
        return SensorInstance.from_normals(
            p, *(z[k].reshape(shape) for k in ("on", "off", "g", "d", "p")), np.zeros(shape)
        )

    def rates(self, p: PixelParams, rec_index: int, duration: float):
        """Per virtual pixel: expected noise ON and OFF counts and leak events over
        ``duration`` [s], and the mean ON rate [Hz]. Four (M,) arrays."""
        lam = np.full((1, VIRTUAL_PIXELS), self.lam[rec_index])
        noise_on, noise_off, leak = static_event_split(lam, self.sensor(p), p)
        mu_on, mu_off, leak = noise_on.ravel(), noise_off.ravel(), leak.ravel()
        return mu_on * duration, mu_off * duration, leak * duration, mu_on + leak

    @staticmethod
    def tails(mu_on, mu_off, leak_events, keep):
        """(P(n_on >= k), P(n_off >= k)) over TAIL_K and the mean (ON, OFF) counts, over
        the virtual pixels in ``keep``."""
        from scipy.special import gammainc

        mu_on, mu_off, leak_events = mu_on[keep], mu_off[keep], leak_events[keep]
        mfl = np.floor(leak_events)
        phi = leak_events - mfl
        k = TAIL_K[:, None].astype(np.float64)

        def sf(j, mu):  # P(Poisson(mu) >= j), 1 for j <= 0
            return np.where(j <= 0, 1.0, gammainc(np.maximum(j, 1.0), np.maximum(mu, 1e-300)))

        f_on = ((1 - phi) * sf(k - mfl, mu_on) + phi * sf(k - mfl - 1, mu_on)).mean(axis=1)
        f_off = sf(k, mu_off).mean(axis=1)
        return f_on, f_off, float((mu_on + leak_events).mean()), float(mu_off.mean())

    def predict(self, p: PixelParams, bounds: list[float | None]):
        """Per recording: tails and mean rates [Hz], over the virtual pixels the hot-pixel
        rule would keep (``bounds``: its ON bound per lit recording [Hz], None if dark)."""
        per = [self.rates(p, i, r.stats.duration_s) for i, r in enumerate(self.recs)]
        hot = np.ones(VIRTUAL_PIXELS, dtype=bool)
        for (mu_on, mu_off, leak, e_on), bound in zip(per, bounds, strict=True):
            if bound is not None:
                hot &= (e_on >= bound) & (mu_off <= 0.2 * (mu_on + leak))
        keep = ~hot
        out = []
        for (mu_on, mu_off, leak, _), r in zip(per, self.recs, strict=True):
            f_on, f_off, n_on, n_off = self.tails(mu_on, mu_off, leak, keep)
            out.append((f_on, f_off, n_on / r.stats.duration_s, n_off / r.stats.duration_s))
        return out


def _leak_grid_start(free: list[str], x: np.ndarray, cost, lo: np.ndarray, hi: np.ndarray):
    """Best point of a coarse grid over the free leak parameters (others at ``x``), or None
    when no leak parameter is free or no grid point beats ``x``."""
    import itertools

    axes = {
        "leak_rate": [math.log(f) for f in (0.5, 1.0, 2.0)],
        "leak_sigma": [math.log(v) for v in (1.0, 1.6, 2.2, 2.8)],
        "leak_photo": [math.log(f) for f in (0.5, 1.0, 2.0)],
        "leak_photo_sigma": [math.log(v) for v in (0.15, 0.3, 0.6)],
    }
    idx = {k: free.index(k) for k in axes if k in free}
    if not idx:
        return None
    best, best_cost = None, cost(x)
    names = list(idx)
    for combo in itertools.product(*(axes[k] for k in names)):
        y = x.copy()
        for k, v in zip(names, combo, strict=True):
            # Scale factors move the means around the first solution; spreads are absolute.
            y[idx[k]] = x[idx[k]] + v if k in ("leak_rate", "leak_photo") else v
        y = np.clip(y, lo + 1e-9, hi - 1e-9)
        c = cost(y)
        if c < best_cost:
            best, best_cost = y, c
    return best


def measured_tails(rec: Recording, keep: np.ndarray):
    """Measured P(n_on >= k), P(n_off >= k) over TAIL_K, mean ON / OFF rates [Hz] and the
    pixel count, over the pixels in ``keep``."""
    on = rec.stats.counts[0][keep]
    off = rec.stats.counts[1][keep]
    f_on = np.array([(on >= k).mean() for k in TAIL_K])
    f_off = np.array([(off >= k).mean() for k in TAIL_K])
    t = rec.stats.duration_s
    return f_on, f_off, float(on.mean() / t), float(off.mean() / t), int(keep.sum())


def fit(recs: list[Recording], base: SensorPreset, name: str = "fitted") -> FitResult:
    """Fit ``base``'s pixel model to the recordings (see the module docstring)."""
    from scipy.optimize import least_squares

    check_recordings(recs, base)
    warnings: list[str] = []
    hot_mask, hot_rate = find_hot_pixels(recs)
    keep = ~hot_mask
    R, measured_R = refractory(recs, base.pixel.refractory)
    free, held = free_parameters(recs, base)
    if not measured_R:
        held["refractory"] = "too few short intervals to measure it"
    p0 = dataclasses.replace(base.pixel, refractory=R, hot_fraction=0.0)
    model = TailModel(base, recs)
    meas = [measured_tails(r, keep) for r in recs]

    def params(x: np.ndarray) -> PixelParams:
        vals = {}
        for name_, v in zip(free, x, strict=True):
            vals[name_] = v if name_ in _LINEAR else math.exp(v)
        ratio = vals.pop("theta_ratio", p0.theta_off / p0.theta_on)
        return dataclasses.replace(p0, theta_off=p0.theta_on * ratio, **vals)

    bounds = hot_bounds(recs)

    def residuals(x: np.ndarray) -> np.ndarray:
        out = []
        pred = model.predict(params(x), bounds)
        for (m_on, m_off, mean_on, mean_off, n), (f_on, f_off, e_on, e_off) in zip(
            meas, pred, strict=True
        ):
            for fm, fp in ((m_on, f_on), (m_off, f_off)):
                use = fm > 0  # tail points beyond the data carry nothing
                se = np.sqrt(np.maximum(fm * (1 - fm), 1.0 / n) / n) + 0.005 * fm
                out.append(np.where(use, (fp - fm) / se, 0.0))
            for em_, mm in ((e_on, mean_on), (e_off, mean_off)):
                if mm > 0:
                    out.append(np.array([(em_ - mm) / (0.01 * mm + 1e-6)]))
        return np.concatenate(out)

    def start(k: str) -> float:
        v = p0.theta_off / p0.theta_on if k == "theta_ratio" else getattr(p0, k)
        return v if k in _LINEAR else math.log(max(v, _BOUNDS[k][0]))

    x0 = np.array([start(k) for k in free])
    lo = np.array([_BOUNDS[k][0] if k in _LINEAR else math.log(_BOUNDS[k][0]) for k in free])
    hi = np.array([_BOUNDS[k][1] if k in _LINEAR else math.log(_BOUNDS[k][1]) for k in free])
    x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
    cost = 0.0
    if free:
        sol = least_squares(residuals, x0, bounds=(lo, hi), x_scale=1.0, diff_step=1e-3,
                            max_nfev=400)  # fmt: skip
        x, cost = sol.x, float(sol.cost)
        # The leak spreads have local minima (a wide dark leak can stand in for a wide photo
        # leak): restart from the best point of a coarse grid over the leak parameters when
        # it beats the first solution.
        grid_x = _leak_grid_start(free, x, lambda v: 0.5 * float(np.sum(residuals(v) ** 2)), lo, hi)
        if grid_x is not None:
            sol2 = least_squares(residuals, grid_x, bounds=(lo, hi), x_scale=1.0, diff_step=1e-3,
                                 max_nfev=400)  # fmt: skip
            if sol2.cost < cost:
                x, cost = sol2.x, float(sol2.cost)
    else:
        x = x0
    pixel = params(x)
    goodness = {}
    pred = model.predict(pixel, bounds)
    for rec, (m_on, m_off, mean_on, mean_off, _), (f_on, f_off, e_on, e_off) in zip(
        recs, meas, pred, strict=True
    ):
        goodness[rec.name] = {
            "tail_on_max_abs": float(np.max(np.abs(f_on - m_on))),
            "tail_off_max_abs": float(np.max(np.abs(f_off - m_off))),
            "mean_on_rel_err": (e_on - mean_on) / mean_on if mean_on > 0 else 0.0,
            "mean_off_rel_err": (e_off - mean_off) / mean_off if mean_off > 0 else 0.0,
        }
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
        hot_rate=float(np.median([h[2] for h in hot])) if hot else base.pixel.hot_rate,
    )
    preset = dataclasses.replace(base, name=name, pixel=pixel, hot_pixels=hot, sensor_seed=0)
    fitted = {k: (pixel.theta_off / pixel.theta_on if k == "theta_ratio" else getattr(pixel, k))
              for k in free}  # fmt: skip
    if measured_R:
        fitted["refractory"] = R
    for k, v in goodness.items():
        if v["tail_on_max_abs"] > 0.05 or v["tail_off_max_abs"] > 0.05:
            warnings.append(
                f"{k}: the model fits this recording poorly (tail fractions off by "
                f"up to {max(v['tail_on_max_abs'], v['tail_off_max_abs']):.2f})"
            )
    return FitResult(preset, fitted, held, goodness, len(hot), R, warnings, cost)
