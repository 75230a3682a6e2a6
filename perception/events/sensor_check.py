"""Predicted against measured: a preset's statistics of a uniform static recording.

``evgrasp sensor check`` reports both as objects with the same keys (:func:`summary`):
grouped medians of the per-pixel ON and OFF rates (:func:`~.recording_stats.grouped_median`:
smooth where the plain median of a few counts jumps by whole counts), the ON share of all
events, percentiles 5/50/95/99 of the per-pixel rate (ON + OFF) and the share of pixels with at
least one event. The prediction is the emulator itself: the preset records a white card at the
same illuminance for the same duration (capped at :data:`MAX_PREDICT_S`), on its own geometry.
"""

from __future__ import annotations

import numpy as np

from evgrasp.perception.events.presets import SensorPreset
from evgrasp.perception.events.recording_stats import grouped_median

MAX_PREDICT_S = 60.0
"""Longest prediction emulated [s] (longer recordings are compared per second)."""


def summary(counts: np.ndarray, duration_s: float) -> dict:
    """Statistics of ON / OFF counts per pixel, shape (2, H, W), over ``duration_s`` [s]."""
    on, off = counts[0].ravel(), counts[1].ravel()
    total = on + off
    rate = total / duration_s
    n = int(total.sum())
    return {
        "median_on_hz": grouped_median(on) / duration_s,
        "median_off_hz": grouped_median(off) / duration_s,
        "on_fraction": float(on.sum() / n) if n else 0.0,
        "rate_percentiles_hz": {
            f"p{q}": float(v)
            for q, v in zip((5, 50, 95, 99), np.percentile(rate, [5, 50, 95, 99]), strict=True)
        },
        "active_fraction": float((total > 0).mean()),
        "mean_rate_hz": float(rate.mean()),
    }


def predict(preset: SensorPreset, sensor_lux: float, duration_s: float, seed: int = 0) -> dict:
    """:func:`summary` of the preset recording a white card at ``sensor_lux`` [lux at the
    sensor] for ``duration_s`` [s] (at most :data:`MAX_PREDICT_S`)."""
    from evgrasp.perception.events.emulator import EventEmulator

    t = min(float(duration_s), MAX_PREDICT_S)
    em = EventEmulator(preset, scene_lux=sensor_lux / preset.optics.sensor_fraction, seed=seed,
                       distortion=False)  # fmt: skip
    white = np.ones(em.shape, np.float32)
    em.reset(white)
    return summary(em.accumulate_static(white, t), t)


def compare(predicted: dict, measured: dict) -> dict:
    """Relative errors of the medians and the mean rate, absolute ones of the fractions."""

    def rel(k: str) -> float:
        m = measured[k]
        return float((predicted[k] - m) / m) if m > 0 else float(predicted[k] - m)

    return {
        "median_on_rel_err": rel("median_on_hz"),
        "median_off_rel_err": rel("median_off_hz"),
        "mean_rate_rel_err": rel("mean_rate_hz"),
        "on_fraction_abs_err": float(predicted["on_fraction"] - measured["on_fraction"]),
        "active_fraction_abs_err": float(
            predicted["active_fraction"] - measured["active_fraction"]
        ),
    }


INTERVAL_DRAWS = 200
"""Parameter draws behind a prediction interval."""
INTERVAL_STATS = ("mean_rate_hz", "active_fraction", "on_fraction")
"""Statistics that get a prediction interval."""


def parameter_draws(preset: SensorPreset, fit: dict, n: int, rng: np.random.Generator):
    """``n`` pixel-parameter draws: the fitted parameters from their covariance (``fit``, the
    preset file's ``[fit]`` table: ``free``, ``x``, ``cov``), the held ones uniform (log-uniform
    for scales) over their prior ranges (``held``, ``held_lo``, ``held_hi``). Without a fit
    table every parameter of :data:`~.sensor_fit.PARAMS` is held over its prior range."""
    from evgrasp.perception.events.sensor_fit import (
        _BOUNDS,
        _LINEAR,
        DEAD_PRIOR,
        PARAMS,
        param_value,
        prior_range,
        with_values,
    )

    p = preset.pixel
    free = list(fit.get("free", []))
    if fit:
        held = list(fit.get("held", []))
        ranges = dict(zip(held, zip(fit.get("held_lo", []), fit.get("held_hi", []),
                                    strict=True), strict=True))  # fmt: skip
    else:
        held = [k for k in PARAMS if param_value(p, k) > 0 or k in _LINEAR]
        ranges = {k: tuple(prior_range(k, param_value(p, k))) for k in held}
        held.append("dead_fraction")
        ranges["dead_fraction"] = (0.0, max(DEAD_PRIOR, p.dead_fraction))
    x = np.asarray(fit.get("x", []), np.float64)
    cov = np.asarray(fit.get("cov", []), np.float64).reshape(len(free), len(free))
    if free:
        val, vec = np.linalg.eigh(0.5 * (cov + cov.T))
        root = vec * np.sqrt(np.maximum(val, 0.0))
    draws = []
    for _ in range(n):
        vals = {}
        if free:
            xs = x + root @ rng.standard_normal(len(free))
            for k, v in zip(free, xs, strict=True):
                if k not in _BOUNDS:
                    continue
                lo, hi = _BOUNDS[k]
                vals[k] = float(np.clip(v if k in _LINEAR else np.exp(v), lo, hi))
        for k in held:
            lo, hi = ranges[k]
            if k in _LINEAR or lo <= 0:
                vals[k] = float(rng.uniform(lo, hi))
            else:
                vals[k] = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
        if "tail_fraction" in vals:
            vals["tail_fraction"] = min(vals["tail_fraction"], 1.0)
        draws.append(with_values(p, vals))
    return draws


def model_stats(preset: SensorPreset, p, sensor_lux: float, duration_s: float,
                model=None) -> dict:  # fmt: skip
    """Mean rate [Hz], active fraction and ON share of a uniform recording at ``sensor_lux``
    for ``duration_s`` [s], from the fit's renewal model (:class:`~.sensor_fit.TailModel`)
    with pixel parameters ``p``; hot pixels (the preset's list, else its random share) add
    their rate on top."""
    from evgrasp.perception.events.sensor_fit import TailModel

    model = model or TailModel(preset)
    lam = sensor_lux * preset.optics.electrons_per_lux + preset.pixel.dark_current
    pop = model.population(p, lam, duration_s, truncate=True)
    if not pop.w.sum() > 0:  # every virtual pixel above leak_max: the untruncated law
        pop = model.population(p, lam, duration_s)
    on, off = pop.means()
    n_pix = preset.width * preset.height
    if preset.hot_pixels:
        share = len(preset.hot_pixels) / n_pix
        hot = float(np.mean([h[2] for h in preset.hot_pixels]))
    else:
        share = p.hot_fraction
        hot = p.hot_rate * float(np.exp(0.5 * p.hot_sigma**2))
    active = float(pop.w @ (1.0 - pop.p_silent()))
    live = 1.0 - p.dead_fraction
    mean = live * (on + off) + share * hot
    return {
        "mean_rate_hz": mean,
        "active_fraction": (live - share) * active + share,
        "on_fraction": (on + share * hot) / mean if mean > 0 else 0.0,
    }


def predict_interval(preset: SensorPreset, fit: dict, sensor_lux: float, duration_s: float,
                     seed: int = 0, draws: int = INTERVAL_DRAWS,
                     emulated: dict | None = None) -> tuple[dict, dict]:  # fmt: skip
    """The model's best estimate and 90 % interval ``[lo, hi]`` of each of
    :data:`INTERVAL_STATS`, propagating the fit's uncertainty and the held parameters' prior
    ranges (:func:`parameter_draws`), widened by the model's own error at the fitted levels
    (``fit``'s ``model_error_rate`` / ``model_error_active``; 3 % and 0.01 without a fit). The
    interval always contains the best estimate and the ``emulated`` prediction. (The
    prediction is the population's expectation; a check recording's own sampling spread is
    small beside it for a sensor of thousands of pixels.)"""
    from evgrasp.perception.events.sensor_fit import TailModel

    model = TailModel(preset)
    best = model_stats(preset, preset.pixel, sensor_lux, duration_s, model)
    rng = np.random.default_rng([seed, 90])
    rows = [model_stats(preset, p, sensor_lux, duration_s, model)
            for p in parameter_draws(preset, fit, draws, rng)]  # fmt: skip
    e_rate = float(fit.get("model_error_rate", 0.03))
    e_frac = float(fit.get("model_error_active", 0.01))
    interval = {}
    for k in INTERVAL_STATS:
        v = np.array([r[k] for r in rows])
        v = v[np.isfinite(v)]
        lo, hi = np.percentile(v, [5, 95]) if v.size else (best[k], best[k])
        lo, hi = min(lo, best[k]), max(hi, best[k])
        if emulated is not None and k in emulated:
            lo, hi = min(lo, emulated[k]), max(hi, emulated[k])
        if k == "mean_rate_hz":  # a relative error: widened in ratio (never to zero)
            lo, hi = lo / (1 + e_rate), hi * (1 + e_rate)
        else:
            lo, hi = max(lo - e_frac, 0.0), min(hi + e_frac, 1.0)
        interval[k] = [float(lo), float(hi)]
    return best, interval


def sampling_margin(measured: dict, counts: np.ndarray) -> dict:
    """The measured statistics' own 90 % sampling error (what ``within_interval`` allows
    beyond the prediction interval): binomial for the fractions (over the pixels, over the
    events), Poisson over the events for the mean rate. ``counts``: (2, H, W)."""
    n_pix = max(counts[0].size, 1)
    n_ev = max(int(counts.sum()), 1)

    def binom(p: float, n: int) -> float:
        return 1.645 * float(np.sqrt(max(p * (1 - p), 1.0 / n) / n))

    return {
        "mean_rate_hz": 1.645 * measured["mean_rate_hz"] / np.sqrt(n_ev),
        "active_fraction": binom(measured["active_fraction"], n_pix),
        "on_fraction": binom(measured["on_fraction"], n_ev),
    }
