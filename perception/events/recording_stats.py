"""Per-pixel statistics of a static recording, gathered in one streaming pass.

What ``evgrasp sensor fit`` and ``sensor check`` need from a recording of a uniform, static
scene, without ever holding its events: ON and OFF counts per pixel, a histogram of the
intervals between consecutive events of the same pixel (log-spaced bins), the shortest such
intervals (the refractory period), and the event count per 1 ms of recording time (motion and
flickering light show there, see :func:`static_check`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from evgrasp.perception.events.errors import EventError

INTERVAL_EDGES_S = np.geomspace(1e-5, 1e3, 81)
"""Bin edges of the per-pixel interval histogram, in [s]."""
SHORT_MAX_US = 20_000
"""Intervals up to this [us] are also counted at 1 us resolution (refractory estimate)."""
TIME_BIN_US = 1000
"""Width of the global event-rate bins [us]."""


@dataclass
class RecordingStats:
    """Statistics of one recording.

    Attributes:
        shape: Sensor (H, W).
        counts: ON and OFF events per pixel, shape (2, H, W), int64.
        t_first_us: Time of the first event [us].
        t_last_us: Time of the last event [us].
        intervals: Same-pixel interval counts per bin of :data:`INTERVAL_EDGES_S`, (80,).
        short: Same-pixel interval counts at 1 us resolution below :data:`SHORT_MAX_US`.
        rate_bins: Events per :data:`TIME_BIN_US` from the first event on, (N,).
    """

    shape: tuple[int, int]
    counts: np.ndarray
    t_first_us: int = 0
    t_last_us: int = 0
    intervals: np.ndarray = field(default_factory=lambda: np.zeros(80, np.int64))
    short: np.ndarray = field(default_factory=lambda: np.zeros(SHORT_MAX_US, np.int64))
    rate_bins: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    @property
    def duration_s(self) -> float:
        """Span of the recording in [s] (first to last event, plus one bin)."""
        return (self.t_last_us - self.t_first_us + TIME_BIN_US) * 1e-6

    @property
    def events(self) -> int:
        return int(self.counts.sum())


def gather(chunks: Iterable[np.ndarray], shape: tuple[int, int], on_chunk=None) -> RecordingStats:
    """One pass over time-sorted event chunks (dtype ``EVENT_DTYPE``) of an (H, W) sensor.

    ``on_chunk(events)`` is called after each chunk (progress)."""
    h, w = shape
    n = h * w
    counts = np.zeros(2 * n, np.int64)
    last_t = np.full(n, -1, np.int64)
    stats = RecordingStats((h, w), counts)
    hist = np.zeros(len(INTERVAL_EDGES_S) - 1, np.int64)
    short = np.zeros(SHORT_MAX_US, np.int64)
    rate = np.zeros(0, np.int64)
    first = None
    t_last = 0
    log_edges = np.log(INTERVAL_EDGES_S * 1e6)
    for ev in chunks:
        if len(ev) == 0:
            continue
        x, y = ev["x"].astype(np.int64), ev["y"].astype(np.int64)
        if x.max() >= w or y.max() >= h:
            raise EventError(
                f"event at ({int(x.max())}, {int(y.max())}) is outside the {w}x{h} sensor"
            )
        t = ev["t"].astype(np.int64)
        if first is None:
            first = int(t[0])
        t_last = int(t[-1])
        idx = y * w + x
        counts += np.bincount((1 - ev["p"].astype(np.int64)) * n + idx, minlength=2 * n)
        # Same-pixel intervals: sort by pixel (stable keeps time order), diff within a pixel,
        # and link each pixel's first event here to its last one in earlier chunks.
        order = np.argsort(idx, kind="stable")
        si, st = idx[order], t[order]
        same = si[1:] == si[:-1]
        dt = (st[1:] - st[:-1])[same]
        heads = np.concatenate(([True], ~same))
        prev = last_t[si[heads]]
        dt = np.concatenate([dt, (st[heads] - prev)[prev >= 0]])
        tails = np.concatenate((~same, [True]))
        last_t[si[tails]] = st[tails]
        dt = dt[dt > 0]
        if dt.size:
            k = np.searchsorted(log_edges, np.log(dt), side="right") - 1
            ok = (k >= 0) & (k < hist.size)
            hist += np.bincount(k[ok], minlength=hist.size)
            s = dt[dt < SHORT_MAX_US]
            short += np.bincount(s, minlength=SHORT_MAX_US)
        b = (t - first) // TIME_BIN_US
        if b[-1] >= rate.size:
            rate = np.concatenate([rate, np.zeros(int(b[-1]) + 1 - rate.size, np.int64)])
        rate += np.bincount(b, minlength=rate.size)
        if on_chunk is not None:
            on_chunk(ev)
    if first is None:
        raise EventError("the recording holds no events")
    stats.counts = counts.reshape(2, h, w)
    stats.t_first_us, stats.t_last_us = first, t_last
    stats.intervals, stats.short, stats.rate_bins = hist, short, rate
    return stats


@dataclass(frozen=True)
class StaticCheck:
    """Is a recording a static, steadily lit scene?

    Attributes:
        static: True when neither motion nor flicker was found.
        dispersion: Variance / mean of the event count per 10 ms (1 for independent pixels).
        flicker_hz: Frequency of a strong periodic rate modulation [Hz], or None.
        flicker_strength: Its power over the median of the spectrum.
        burst_fraction: Share of events in 10 ms bins above the Poisson 1e-6 tail.
        reason: What was found, for the message.
    """

    static: bool
    dispersion: float
    flicker_hz: float | None
    flicker_strength: float
    burst_fraction: float
    reason: str


def static_check(stats: RecordingStats) -> StaticCheck:
    """Detect motion (bursts of events: variance of the count per 10 ms far above its mean,
    as independent pixels would give) and flickering light (a sharp peak in the spectrum of
    the 1 ms event rate between 5 and 490 Hz)."""
    from scipy.stats import poisson

    r = stats.rate_bins.astype(np.float64)
    group = 10 if r.size >= 200 else 1  # 10 ms bins; 1 ms in recordings under 0.2 s
    m = r.size // group
    if m < 20:
        return StaticCheck(True, 1.0, None, 0.0, 0.0, "too short to judge (< 20 ms)")
    c10 = r[: m * group].reshape(m, group).sum(axis=1)
    mean = float(c10.mean())
    disp = float(c10.var() / mean) if mean > 0 else 1.0
    tail = poisson.isf(1e-6, max(mean, 1e-9))
    burst = float(c10[c10 > tail].sum() / max(c10.sum(), 1.0))
    spec = np.abs(np.fft.rfft(r - r.mean())) ** 2
    freqs = np.fft.rfftfreq(r.size, d=TIME_BIN_US * 1e-6)
    band = (freqs >= 5.0) & (freqs <= 490.0)
    flicker_hz, strength = None, 0.0
    if band.sum() > 10:
        # A flicker is a narrow line: its power over the median of the spectrum around it
        # (+-10 % of the frequency, the line's own bins left out); bursts of motion are
        # broadband and do not stand out locally.
        where = np.flatnonzero(band)
        k = int(where[np.argmax(spec[band])])
        half = max(int(0.1 * k), 6)
        around = np.concatenate([spec[max(k - half, 1) : k - 2], spec[k + 3 : k + half + 1]])
        strength = float(spec[k] / max(np.median(around), 1e-30)) if around.size else 0.0
        if strength > 200.0:
            flicker_hz = float(freqs[k])
    moving = disp > 3.0 and burst > 0.02
    found = []
    if moving:
        found.append(f"motion: event bursts ({burst:.0%} of events in {group} ms bursts; "
                     f"variance {disp:.1f}x the mean per {group} ms)")  # fmt: skip
    if flicker_hz is not None:
        found.append(f"the light flickers at {flicker_hz:.1f} Hz (spectral line {strength:.0f}x)")
    reason = "; ".join(found)
    return StaticCheck(flicker_hz is None and not moving, disp, flicker_hz, strength, burst, reason)


def grouped_median(counts: np.ndarray) -> float:
    """Median of integer counts read as a continuous variable (each integer the centre of a
    unit bin, interpolated inside the median's bin): smooth in the underlying rate, where the
    plain median of small counts jumps by whole counts."""
    c = np.asarray(counts).ravel().astype(np.int64)
    if c.size == 0:
        return float("nan")
    f = np.bincount(np.maximum(c, 0)).astype(np.float64) / c.size
    cdf = np.cumsum(f)
    k = int(np.searchsorted(cdf, 0.5))
    below = cdf[k - 1] if k > 0 else 0.0
    return float(k - 0.5 + (0.5 - below) / max(f[k], 1e-12))
