"""Event video reconstruction started from the static frame.

The static part of a recording gives the initial frame (the static estimator of
:mod:`~evgrasp.perception.reconstruct.reconstruction`); the events after it are integrated on
top of it, per pixel, in log reflectance ``z``:

    z(t) = z0 + theta_on N_on(t) - theta_off N_off(t) - integral of d(z) dt

with the preset's mean thresholds. ``d`` is the drift a *still* pixel would show: its noise and
leak events' mean ``theta_on r_on - theta_off r_off`` [1/s]. Its level is measured per pixel
in the static window (each pixel's own leak, noise gain and hot-pixel rate: ``(theta_on n_on -
theta_off n_off) / T``), shrunk toward the static model's prediction at ``z0`` (the rate table
of :mod:`~.forward`) by its Poisson error; as a pixel's light changes, the model's change of
drift with ``z`` is added. So a still pixel does not drift (its noise still makes it wander,
as ``sqrt(theta^2 (n_on + n_off))``), and a moving pixel follows its events. ``z`` is held in
the estimator's reflectance range.

The static window is the given one, or the leading stretch in which every 16 x 16 block's
event count per :data:`BIN_S` bin stays within Poisson bounds of its own running mean
(:class:`ActivityProfile`, the dispersion reasoning of :mod:`~.motion`). A recording with no
static part starts flat at :data:`FLAT_LEVEL` (nothing is known of the scene before its
events).

Baselines for the evaluation (all on the same events, ``theta`` the preset's means):
:func:`complementary_step` — the complementary filter of Scheerlinck, Barnes & Mahony (ACCV
2018) without frames (a high-pass: ``dz/dt = events - alpha z``), started flat at the motion's
start; direct integration from flat (``alpha = 0``); and the static frame held still.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from evgrasp.perception.events.presets import SensorPreset
from evgrasp.perception.reconstruct.estimator import TV_STRENGTH, total_variation
from evgrasp.perception.reconstruct.forward import RHO_RANGE, rate_table
from evgrasp.perception.reconstruct.motion import BLOCK, DISPERSION_LIMIT

BIN_S = 0.1
"""Time bin of the activity profile [s]."""
MIN_STATIC_S = 0.5
"""Shortest static part used as one [s] (the estimator's window needs events)."""
ONSET_SIGMAS = 6.0
"""A block is active in a bin when its count exceeds its running mean by this many Poisson
standard deviations (plus :data:`ONSET_SLACK` counts)."""
ONSET_SLACK = 4.0
ONSET_FRACTION = 0.02
"""Share of the checked blocks active in two consecutive bins that marks the motion's onset."""
FLAT_LEVEL = 0.18
"""Reflectance a flat start begins at (photographic mid-grey): no static frame, no scale."""
FLAT_VAR = 1.0
"""Variance of log reflectance of a flat start (nothing known: one e-fold)."""
QUANTIZATION_VAR = 0.2**2 / 12
"""Variance of the unseen part of a pixel's change (below one threshold) [log units^2]."""
TV_VIDEO_ITERATIONS = 60
"""Primal-dual iterations per output frame (warm-started from the frame before)."""
CF_ALPHA = 2 * np.pi
"""Cut-off of the complementary filter baseline [rad/s] (Scheerlinck et al.'s default 2 pi)."""


class ActivityProfile:
    """Event counts per 16 x 16 block and :data:`BIN_S` bin, filled chunk by chunk.

    Memory: one int32 per block and bin (a VGA hour: 1,200 blocks x 36,000 bins = 170 MB)."""

    def __init__(self, shape: tuple[int, int], t0_us: int) -> None:
        self.shape = shape
        self.bw = -(-shape[1] // BLOCK)
        self.n_blocks = -(-shape[0] // BLOCK) * self.bw
        self.t0_us = int(t0_us)
        self._bins: list[np.ndarray] = []

    def add(self, ev: np.ndarray) -> None:
        """Count a sorted chunk of events (times >= ``t0_us``)."""
        if not len(ev):
            return
        b = (ev["t"].astype(np.int64) - self.t0_us) // int(BIN_S * 1e6)
        blk = (ev["y"].astype(np.int64) // BLOCK) * self.bw + ev["x"].astype(np.int64) // BLOCK
        last = int(b[-1])
        while len(self._bins) <= last:
            self._bins.append(np.zeros(self.n_blocks, np.int32))
        lo = int(b[0])
        c = np.bincount((b - lo) * self.n_blocks + blk, minlength=(last - lo + 1) * self.n_blocks)
        c = c.reshape(last - lo + 1, self.n_blocks)
        for k in range(lo, last + 1):
            self._bins[k] += c[k - lo].astype(np.int32)

    @property
    def counts(self) -> np.ndarray:
        """Counts, shape (bins, blocks)."""
        if not self._bins:
            return np.zeros((0, self.n_blocks), np.int32)
        return np.stack(self._bins)

    def static_end_s(self) -> float | None:
        """End of the leading static part [s after ``t0_us``], or None if there is none.

        A bin is active when more than :data:`ONSET_FRACTION` of the blocks with events
        exceed their running mean (over the bins before) by :data:`ONSET_SIGMAS`; the onset is
        the first of two consecutive active bins, and the static part ends one bin before it.
        A recording that never becomes active is static to its end."""
        c = self.counts.astype(np.float64)
        n_bins = len(c)
        warm = round(MIN_STATIC_S / BIN_S)
        if n_bins <= warm:
            return None if n_bins == 0 else n_bins * BIN_S
        csum = np.cumsum(c, axis=0)
        active = np.zeros(n_bins, bool)
        for k in range(warm, n_bins):
            mean = csum[k - 1] / k
            checked = mean > 0
            limit = mean + ONSET_SIGMAS * np.sqrt(mean) + ONSET_SLACK
            n_act = np.count_nonzero(checked & (c[k] > limit))
            active[k] = n_act > max(2, ONSET_FRACTION * max(np.count_nonzero(checked), 1))
        both = active[:-1] & active[1:]
        onset = int(np.argmax(both)) if both.any() else n_bins
        end = onset - 1
        if end < warm or not self.is_static(0, end):
            return None
        return end * BIN_S

    def is_static(self, lo: int, hi: int) -> bool:
        """Do bins [lo, hi) look static (index of dispersion of each block's counts below
        :data:`~.motion.DISPERSION_LIMIT` for all but 1 % of the blocks with events)?"""
        c = self.counts[lo:hi].astype(np.float64)
        if len(c) < 2:
            return True
        mean = c.mean(axis=0)
        checked = mean >= 2.0
        if not checked.any():
            return True
        disp = c[:, checked].var(axis=0, ddof=1) / mean[checked]
        return float(np.mean(disp > DISPERSION_LIMIT)) <= 0.01


def _table_drift(preset: SensorPreset, lux: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(log reflectance grid, drift [1/s], diffusion [1/s]) of the median still pixel there:
    ``theta_on r_on - theta_off r_off`` and ``theta_on^2 r_on + theta_off^2 r_off``."""
    table = rate_table(preset, lux)
    p = preset.pixel
    on, off = np.median(table.on, axis=1), np.median(table.off, axis=1)
    drift = p.theta_on * on - p.theta_off * off
    return np.log(table.rho), drift, p.theta_on**2 * on + p.theta_off**2 * off


@dataclass
class StaticStart:
    """The initial frame and each pixel's still drift.

    Attributes:
        reflectance: Initial frame (linear reflectance), shape (H, W).
        drift: Still drift per pixel at the initial frame [1/s in log units], shape (H, W).
        var: Variance of the initial frame's log reflectance per pixel, shape (H, W).
        noise_gain: Each pixel's noise diffusion over the model's (from its static counts;
            1 for a flat start), shape (H, W).
        lux: Illuminance the model used [lux].
        from_static: True when a static part gave the frame (False: flat start).
    """

    reflectance: np.ndarray
    drift: np.ndarray
    var: np.ndarray
    noise_gain: np.ndarray
    lux: float
    from_static: bool
    warnings: list[str] = field(default_factory=list)


def static_start(
    counts: np.ndarray | None,
    duration_s: float,
    preset: SensorPreset,
    lux: float | None,
) -> StaticStart:
    """Initial frame and drift from the static window's ON / OFF counts (2, H, W) over
    ``duration_s`` [s]; ``counts`` None: a flat start at :data:`FLAT_LEVEL`."""
    from evgrasp.perception.reconstruct.reconstruction import reconstruct_counts

    shape = (preset.height, preset.width)
    p = preset.pixel
    if counts is None:
        lux = preset.scene_lux if lux is None else float(lux)
        zg, dg, _ = _table_drift(preset, lux)
        rho = np.full(shape, FLAT_LEVEL, np.float32)
        drift = np.interp(np.log(rho), zg, dg).astype(np.float32)
        var = np.full(shape, FLAT_VAR, np.float32)
        return StaticStart(rho, drift, var, np.ones(shape, np.float32), lux, False)
    rec = reconstruct_counts(counts, duration_s, preset, lux=lux)
    zg, dg, qg = _table_drift(preset, rec.lux)
    model = np.interp(np.log(rec.reflectance), zg, dg)
    n_on, n_off = counts[0].astype(np.float64), counts[1].astype(np.float64)
    measured = (p.theta_on * n_on - p.theta_off * n_off) / duration_s
    pois = (p.theta_on**2 * (n_on + 0.5) + p.theta_off**2 * (n_off + 0.5)) / duration_s**2
    spread = max(float(np.var(measured - model) - np.mean(pois)), 1e-8)
    shrink = spread / (spread + pois)
    drift = model + shrink * (measured - model)
    # Noise diffusion: the pixel's own (its static counts) over the model's, half shrunk.
    q0 = np.interp(np.log(rec.reflectance), zg, qg)
    q = (p.theta_on**2 * n_on + p.theta_off**2 * n_off) / duration_s
    gain = np.clip(0.5 + 0.5 * q / np.maximum(q0, 1e-9), 0.25, 1e3).astype(np.float32)
    var = (rec.sigma / np.maximum(rec.reflectance, 1e-6)) ** 2
    return StaticStart(
        rec.reflectance, drift.astype(np.float32), var.astype(np.float32), gain, rec.lux, True,
        rec.warnings,
    )  # fmt: skip


class VideoFilter:
    """Per-pixel integration of events on top of an initial frame, drift-corrected.

    Feed counts per frame interval with :meth:`advance`; :attr:`frame` is the present
    reflectance estimate (linear, the initial frame's scale), shape (H, W)."""

    def __init__(self, start: StaticStart, preset: SensorPreset, smooth: bool = True) -> None:
        self._prev: np.ndarray | None = None
        self.theta_on = float(preset.pixel.theta_on)
        self.theta_off = float(preset.pixel.theta_off)
        self.z0 = np.log(start.reflectance.astype(np.float64))
        self.z = self.z0.copy()
        self._grid, self._grid_drift, self._grid_q = _table_drift(preset, start.lux)
        self._model0 = np.interp(self.z0, self._grid, self._grid_drift)
        self.drift0 = start.drift.astype(np.float64)
        self.noise_gain = start.noise_gain.astype(np.float64)
        self.var = start.var.astype(np.float64) + QUANTIZATION_VAR
        self._mismatch = (preset.pixel.theta_mismatch * self.theta_on) ** 2
        self._lo, self._hi = np.log(RHO_RANGE[0]), np.log(RHO_RANGE[1])
        self._u = self.z0.astype(np.float32)
        self.smooth = smooth

    def advance(self, n_on: np.ndarray, n_off: np.ndarray, dt: float) -> None:
        """Integrate one interval's counts (H, W) over ``dt`` [s]."""
        drift = self.drift0 + np.interp(self.z, self._grid, self._grid_drift) - self._model0
        self.z += self.theta_on * n_on - self.theta_off * n_off - drift * dt
        np.clip(self.z, self._lo, self._hi, out=self.z)
        # What the integration leaves unknown grows: noise diffusion and threshold mismatch.
        self.var += self.noise_gain * np.interp(self.z, self._grid, self._grid_q) * dt
        self.var += self._mismatch * (n_on + n_off)
        self._u = None

    @property
    def frame(self) -> np.ndarray:
        """The present frame: the integrated ``z`` regularised by total variation with each
        pixel's variance (the static estimator's prior and weight law), linear, (H, W)."""
        if not self.smooth:
            return np.exp(self.z).astype(np.float32)
        if self._u is None:
            lam = TV_STRENGTH / float(np.sqrt(np.mean(self.var)))
            start = self._prev if self._prev is not None else self.z
            self._prev = total_variation(
                self.z.astype(np.float32), self.var.astype(np.float32), start, lam,
                iterations=TV_VIDEO_ITERATIONS,
            )  # fmt: skip
            self._u = self._prev
        return np.exp(self._u).astype(np.float32)


class ComplementaryFilter:
    """Baseline: ``dz/dt = theta_on on - theta_off off - alpha z`` from ``z = 0`` (flat),
    exact per interval for the leak (events applied at the interval's end).
    ``alpha = 0`` is direct integration from flat."""

    def __init__(self, shape: tuple[int, int], preset: SensorPreset, alpha: float) -> None:
        self.theta_on = float(preset.pixel.theta_on)
        self.theta_off = float(preset.pixel.theta_off)
        self.alpha = float(alpha)
        self.z = np.zeros(shape)

    def advance(self, n_on: np.ndarray, n_off: np.ndarray, dt: float) -> None:
        self.z *= np.exp(-self.alpha * dt)
        self.z += self.theta_on * n_on - self.theta_off * n_off
        np.clip(self.z, -20.0, 20.0, out=self.z)

    @property
    def frame(self) -> np.ndarray:
        return np.exp(self.z).astype(np.float32)


class FrameBinner:
    """Cuts a stream of sorted events into per-frame ON / OFF counts at ``t0 + k / fps``.

    :meth:`add` returns the frames completed by a chunk: a list of (frame time [us],
    n_on (H, W), n_off (H, W))."""

    def __init__(self, shape: tuple[int, int], t0_us: int, fps: float) -> None:
        self.shape = shape
        self.t0_us = int(t0_us)
        self.period_us = 1e6 / fps
        self.k = 1  # next frame index (frame 0 is the start)
        n = shape[0] * shape[1]
        self._on = np.zeros(n, np.int64)
        self._off = np.zeros(n, np.int64)

    def _edge(self, k: int) -> int:
        return self.t0_us + round(k * self.period_us)

    def add(self, ev: np.ndarray) -> list[tuple[int, np.ndarray, np.ndarray]]:
        out = []
        ev = ev[ev["t"] >= self.t0_us]
        w = self.shape[1]
        while len(ev):
            edge = self._edge(self.k)
            cut = int(np.searchsorted(ev["t"], edge, side="left"))
            self._count(ev[:cut], w)
            if cut == len(ev):
                break
            out.append(self._emit(edge))
            ev = ev[cut:]
        return out

    def close(self) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """The last (partial) frame, if it has events."""
        if self._on.any() or self._off.any():
            return [self._emit(self._edge(self.k))]
        return []

    def _count(self, ev: np.ndarray, w: int) -> None:
        if not len(ev):
            return
        idx = ev["y"].astype(np.int64) * w + ev["x"]
        on = ev["p"] == 1
        n = self._on.size
        self._on += np.bincount(idx[on], minlength=n)
        self._off += np.bincount(idx[~on], minlength=n)

    def _emit(self, edge: int):
        frame = (edge, self._on.reshape(self.shape).copy(), self._off.reshape(self.shape).copy())
        self._on[:] = 0
        self._off[:] = 0
        self.k += 1
        return frame
