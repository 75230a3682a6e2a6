"""Is a recording static? Motion and flicker from the time structure of the events.

In a static scene each pixel's events are a stationary process: the events of a block of
pixels, counted in equal time bins, vary about as Poisson counts do (static noise with its
refractory period varies a little less). Motion sends bursts through the blocks it crosses; a
flickering light modulates every block together. Per 16 x 16 block, the index of dispersion
of its counts over 16 bins (variance / mean) above :data:`DISPERSION_LIMIT` flags motion; the
same statistic on the whole frame's counts flags flicker.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BLOCK = 16
BINS = 16
DISPERSION_LIMIT = 4.0
"""Index of dispersion that counts as non-static (Poisson: 1; the 99.9 % point of the
chi-square statistic of 16 bins at its mean is about 2.5)."""
MIN_EVENTS_PER_BIN = 2.0


@dataclass
class MotionReport:
    """What moved. ``mask`` (H, W) is True on blocks with motion."""

    mask: np.ndarray
    moving_fraction: float
    flicker: bool
    checked_blocks: int

    def warning(self) -> str:
        """A one-line warning, or "" for a static recording."""
        parts = []
        if self.moving_fraction > 0:
            parts.append(
                f"not static: {100 * self.moving_fraction:.1f} % of the image shows "
                "motion (those pixels are unreliable)"
            )
        if self.flicker:
            parts.append("the light flickers (the whole frame's event rate is modulated)")
        return "; ".join(parts)


def detect_motion(events: np.ndarray, shape: tuple[int, int]) -> MotionReport:
    """Motion and flicker in ``events`` (sorted, :data:`~evgrasp.perception.events.
    EVENT_DTYPE`) of a sensor of ``shape`` (H, W)."""
    h, w = shape
    bh, bw = -(-h // BLOCK), -(-w // BLOCK)
    mask = np.zeros(shape, bool)
    if len(events) < BINS:
        return MotionReport(mask, 0.0, False, 0)
    t = events["t"].astype(np.int64)
    edges = np.linspace(t[0], t[-1] + 1, BINS + 1)
    b = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, BINS - 1)
    block = (events["y"].astype(np.int64) // BLOCK) * bw + events["x"].astype(np.int64) // BLOCK
    counts = np.bincount(block * BINS + b, minlength=bh * bw * BINS).reshape(bh * bw, BINS)
    mean = counts.mean(axis=1)
    checked = mean >= MIN_EVENTS_PER_BIN
    disp = np.zeros_like(mean)
    disp[checked] = counts[checked].var(axis=1, ddof=1) / mean[checked]
    moving = checked & (disp > DISPERSION_LIMIT)
    total = counts.sum(axis=0).astype(float)
    flicker = False
    if checked.sum() >= 4 and total.var(ddof=1) > DISPERSION_LIMIT * total.mean():
        # Flicker: the blocks rise and fall together (motion moves from block to block).
        c = counts[checked] - mean[checked, None]
        tc = total - total.mean()
        corr = (c @ tc) / np.maximum(np.linalg.norm(c, axis=1) * np.linalg.norm(tc), 1e-12)
        flicker = bool(np.median(corr) > 0.6)
    if flicker:
        moving[:] = False  # the dispersion is the light's, not motion
    grid = moving.reshape(bh, bw).repeat(BLOCK, 0).repeat(BLOCK, 1)[:h, :w]
    mask[:] = grid
    n = int(checked.sum())
    return MotionReport(mask, float(moving.sum() / n) if n else 0.0, flicker, n)
