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
