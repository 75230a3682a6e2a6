"""``reconstruct(...)``: the relative reflectance image of a static recording.

Used by ``evgrasp reconstruct`` (a recording) and its ``--sim`` evaluation (emulated counts).
Units: reflectance relative to a white Lambertian surface at the scene illuminance (1.0 =
paper white); ``lux`` is that illuminance in [lux]; images are in sensor pixel coordinates,
shape (H, W).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from evgrasp.perception.errors import PerceptionError
from evgrasp.perception.events.presets import SensorPreset
from evgrasp.perception.reconstruct.estimator import (
    pixel_posterior,
    pool,
    total_variation,
    tv_weight,
)
from evgrasp.perception.reconstruct.forward import RHO_RANGE, rate_table
from evgrasp.perception.reconstruct.light import LightEstimate, estimate_light
from evgrasp.perception.reconstruct.motion import MotionReport, detect_motion

MIN_DURATION_S = 0.05


@dataclass
class Reconstruction:
    """The estimate and what it rests on.

    Attributes:
        reflectance: Relative reflectance, shape (H, W), float32.
        sigma: Its standard deviation (of the pilot's adaptive pooling), shape (H, W).
        scale_px: Pooling scale the pilot chose per pixel [px], shape (H, W).
        lux: Scene illuminance used [lux].
        lux_estimated: ``lux`` was estimated (:mod:`.light`: the brightest uniform area taken
            as paper white); ``light`` says how sure.
        duration_s: Window length [s].
        hot_pixels: Pixels treated as outliers.
        dark_branch_pixels: Pixels put on the dark branch of a non-monotone rate curve.
        motion: Motion / flicker found in the events (None for counts).
        warnings: One-line warnings (motion, flicker, counts outside the model's range).
        events: Events in the window (ON + OFF counts).
        light: The illuminance estimate when ``lux`` was not given (else None).
    """

    reflectance: np.ndarray
    sigma: np.ndarray
    scale_px: np.ndarray
    lux: float
    lux_estimated: bool
    duration_s: float
    hot_pixels: int
    dark_branch_pixels: int
    motion: MotionReport | None = None
    warnings: list[str] = field(default_factory=list)
    events: int = 0
    light: LightEstimate | None = None


@dataclass
class FlatField:
    """Per-pixel relative noise gain from flat fields, and what it leaves unknown.

    Attributes:
        gain: Relative gain per pixel, shape (H, W) (median pixel 1).
        residual_sigma: Log-normal sigma of the gain left after it (Poisson error of the flat).
    """

    gain: np.ndarray
    residual_sigma: float


def flat_field_gain(flats: list[tuple[np.ndarray, float]], prior_sigma: float = 0.5) -> FlatField:
    """The gain from uniform recordings ((2, H, W) counts, duration [s]) of the same camera.

    The darkest flat (highest rates: noise, not leak, dominates) measures it: each pixel's
    count over the median pixel's, shrunk toward 1 by its Poisson error against the preset's
    gain spread ``prior_sigma`` (log-normal), so a few counts do not make a large gain."""
    counts, _ = max(flats, key=lambda f: np.median(f[0].sum(axis=0)) / f[1])
    n = counts.sum(axis=0).astype(np.float64) + 0.5
    log_ratio = np.log(n / np.median(n))
    shrink = prior_sigma**2 / (prior_sigma**2 + 1.0 / n)
    residual = float(np.sqrt(np.median(prior_sigma**2 * (1.0 - shrink))))
    return FlatField(np.exp(shrink * log_ratio).astype(np.float32), residual)


def reconstruct_counts(
    counts: np.ndarray,
    duration: float,
    preset: SensorPreset,
    *,
    lux: float | None = None,
    gain: FlatField | None = None,
) -> Reconstruction:
    """Reflectance from per-pixel ON / OFF counts ``(2, H, W)`` over ``duration`` [s]."""
    if counts.ndim != 3 or counts.shape[0] != 2:
        raise PerceptionError(f"counts must have shape (2, H, W), got {counts.shape}")
    if counts.shape[1:] != (preset.height, preset.width):
        raise PerceptionError(
            f"recording is {counts.shape[2]}x{counts.shape[1]}, preset "
            f"{preset.name!r} is {preset.width}x{preset.height}"
        )
    if not duration >= MIN_DURATION_S:
        raise PerceptionError(f"window of {duration:.3f} s is too short (>= {MIN_DURATION_S} s)")
    if not counts.any():
        raise PerceptionError("no events in the window: nothing to reconstruct")
    light = None
    warnings = []
    if lux is None:
        light = estimate_light(counts, duration, preset)
        if light.lux is None:
            warnings.append(f"illuminance unknown: {light.reason}; pass --lux")
        elif not light.found:
            warnings.append(f"illuminance uncertain: {light.reason}; pass --lux")
        lux = light.lux if light.lux is not None else preset.scene_lux
    lux = float(lux)
    sigma = None if gain is None else gain.residual_sigma
    table = rate_table(preset, lux, gain_sigma=sigma)
    post = pixel_posterior(counts, duration, table, None if gain is None else gain.gain)
    pilot, var, scale = pool(post)
    z = total_variation(post.z, np.where(post.hot, np.inf, post.var), pilot, lam=tv_weight(post))
    rho = np.exp(z)
    edge = np.mean((rho <= RHO_RANGE[0] * 1.05) | (rho >= RHO_RANGE[1] * 0.95))
    if edge > 0.01:
        warnings.append(
            f"{100 * edge:.1f} % of pixels at the ends of the model's range: "
            "wrong --lux or --preset?"
        )
    return Reconstruction(
        rho.astype(np.float32),
        (rho * np.sqrt(var)).astype(np.float32),
        scale,
        lux,
        light is not None,
        duration,
        int(post.hot.sum()),
        int(post.dark.sum()),
        None,
        warnings,
        int(counts.sum()),
        light,
    )


def reconstruct(
    events: np.ndarray,
    preset: SensorPreset,
    *,
    lux: float | None = None,
    window: tuple[int, int] | None = None,
    gain: FlatField | None = None,
) -> Reconstruction:
    """Reflectance from a static recording's events (sorted; t in [us]); ``window`` = (t0,
    t1) [us], default all. Motion and flicker are detected and reported."""
    from evgrasp.perception.events.accumulate import count_frames

    if window is not None:
        t0, t1 = window
        events = events[(events["t"] >= t0) & (events["t"] < t1)]
    if len(events) == 0:
        raise PerceptionError("no events in the window: nothing to reconstruct")
    shape = (preset.height, preset.width)
    if int(events["x"].max()) >= preset.width or int(events["y"].max()) >= preset.height:
        raise PerceptionError(
            f"events fall outside preset {preset.name!r}'s {preset.width}x{preset.height}"
        )
    t_first = int(events["t"][0]) if window is None else window[0]
    t_last = int(events["t"][-1]) + 1 if window is None else window[1]
    duration = (t_last - t_first) * 1e-6
    counts = count_frames(events, shape)
    out = reconstruct_counts(counts, duration, preset, lux=lux, gain=gain)
    out.motion = detect_motion(events, shape)
    if out.motion.warning():
        out.warnings.insert(0, out.motion.warning())
    return out
