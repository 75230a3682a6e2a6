"""Accumulation ("frame generator" in the thesis) and static sensitivity.

Static sensitivity (thesis): ``S_s = N_e / (A * t)``, events per pixel area per second, over a
region. Reported per pixel ([events/px/s]) and per physical area ([events/um^2/s]).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.types import EVENT_DTYPE


def _check_events(events: np.ndarray) -> np.ndarray:
    ev = np.asarray(events)
    if ev.dtype != EVENT_DTYPE:
        if ev.dtype.names and set(("t", "x", "y", "p")) <= set(ev.dtype.names):
            return ev
        raise EventError(f"events must have dtype {EVENT_DTYPE}, got {ev.dtype}")
    return ev


def count_frames(
    events: np.ndarray,
    shape: tuple[int, int],
    t0_us: int | None = None,
    t1_us: int | None = None,
) -> np.ndarray:
    """ON and OFF event counts per pixel over ``[t0, t1)`` in [us]. Shape (2, H, W), int32.

    ``counts[0]`` is ON, ``counts[1]`` OFF; their sum is the "both" image.
    """
    ev = _check_events(events)
    h, w = shape
    if len(ev) and (int(ev["x"].max()) >= w or int(ev["y"].max()) >= h):
        raise EventError(f"events fall outside the {w}x{h} frame")
    if t0_us is not None or t1_us is not None:
        t = ev["t"]
        lo = np.searchsorted(t, t0_us, "left") if t0_us is not None else 0
        hi = np.searchsorted(t, t1_us, "left") if t1_us is not None else len(ev)
        ev = ev[lo:hi]
    idx = ev["y"].astype(np.int64) * w + ev["x"]
    on = ev["p"] == 1
    out = np.empty((2, h * w), dtype=np.int32)
    out[0] = np.bincount(idx[on], minlength=h * w)
    out[1] = np.bincount(idx[~on], minlength=h * w)
    return out.reshape(2, h, w)


def binary_frame(counts: np.ndarray) -> np.ndarray:
    """Any-event image (the thesis's binary frames): 255 where a pixel fired. (H, W) uint8."""
    c = np.asarray(counts)
    total = c.sum(axis=0) if c.ndim == 3 else c
    return np.where(total > 0, 255, 0).astype(np.uint8)


def count_image(counts: np.ndarray) -> np.ndarray:
    """Counts as a picture, black where a pixel fired most (static frames look like the scene).

    Scaled so the 99th percentile of ON + OFF counts is black. (H, W) uint8.
    """
    c = np.asarray(counts, dtype=np.float64)
    total = c.sum(axis=0) if c.ndim == 3 else c
    hi = max(float(np.percentile(total, 99)), 1.0)
    return 255 - (255 * np.clip(total / hi, 0, 1)).astype(np.uint8)


@dataclass(frozen=True)
class StaticSensitivity:
    """Static sensitivity of a region.

    Attributes:
        per_pixel: Events per pixel per second [ev/px/s].
        per_um2: Events per square micrometre of sensor per second [ev/um^2/s].
        events: Events counted in the region.
        pixels: Pixels in the region.
        duration_s: Accumulation time in [s].
    """

    per_pixel: float
    per_um2: float
    events: int
    pixels: int
    duration_s: float


def static_sensitivity(
    counts: np.ndarray,
    mask: np.ndarray,
    duration_s: float,
    pixel_pitch_m: float = 15e-6,
    exclude_top: float = 0.0,
) -> StaticSensitivity:
    """``S_s = N_e / (A t)`` over the pixels where ``mask`` is true.

    Args:
        counts: Event counts, (H, W) or (2, H, W) (ON and OFF are summed).
        mask: Region, boolean (H, W).
        duration_s: Accumulation time in [s].
        pixel_pitch_m: Pixel pitch in [m] (15 um for Gen3 VGA).
        exclude_top: Fraction of the region's busiest pixels left out (hot pixels and the
            few with a large dark leak, whose rates spread over decades: 1 % of a Gen3 sensor's
            pixels carry about half of its leak events).
    """
    c = np.asarray(counts)
    total = c.sum(axis=0) if c.ndim == 3 else c
    m = np.asarray(mask, dtype=bool)
    if m.shape != total.shape:
        raise EventError(f"mask shape {m.shape} does not match counts {total.shape}")
    if duration_s <= 0:
        raise EventError(f"duration_s must be positive, got {duration_s}")
    if not 0 <= exclude_top < 1:
        raise EventError(f"exclude_top must be in [0, 1), got {exclude_top}")
    vals = total[m]
    if vals.size == 0:
        raise EventError("mask selects no pixels")
    if exclude_top > 0:
        vals = np.sort(vals)[: max(1, round(vals.size * (1 - exclude_top)))]
    n_pix = int(vals.size)
    n_ev = int(vals.sum())
    per_px = n_ev / (n_pix * duration_s)
    area_um2 = (pixel_pitch_m * 1e6) ** 2
    return StaticSensitivity(per_px, per_px / area_um2, n_ev, n_pix, float(duration_s))
