"""The result of a simulated detection run (``detect --sim``, the cube and the object set)."""

from __future__ import annotations

import numpy as np


def error_stats(values: list[float]) -> dict:
    """Median, p95 and max of ``values`` (None each when empty)."""
    if not values:
        return {"median": None, "p95": None, "max": None}
    v = np.asarray(values)
    return {
        "median": float(np.median(v)),
        "p95": float(np.percentile(v, 95)),
        "max": float(v.max()),
    }


def detection_summary(trials: int, detected: int, pos_err: list[float], yaw_err: list[float],
                      false_pos: int, empty_trials: int, window: float, failures: dict,
                      times: list[float], intrinsics: str, per_trial: list) -> dict:  # fmt: skip
    """The result of a simulated detection run (``detect --sim``, any object): rates, error
    statistics (position [mm], yaw [deg], seconds per detection) and the trials."""
    return {
        "trials": trials,
        "detected": detected,
        "detection_rate": detected / trials if trials else 0.0,
        "position_error_mm": error_stats(pos_err),
        "yaw_error_deg": error_stats(yaw_err),
        "false_positives": false_pos,
        "empty_trials": empty_trials,
        "window_s": window,
        "failures": failures,
        "seconds_per_detection": error_stats(times),
        "intrinsics": intrinsics,
        "per_trial": per_trial,
    }
