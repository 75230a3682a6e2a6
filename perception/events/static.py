"""Fast static path: sample a static scene's events directly, pixel by pixel.

While the scene does not change, each pixel of the model in :mod:`.pixel` is a renewal process:
after an event its memorised level equals its present level; the next event is the earlier of a
shot-noise event ``R + Exp(r_on + r_off)`` (ON with probability ``r_on / (r_on + r_off)``) and a
leak event (ON) when the leak has drifted the memorised level by ``theta_on``, ``1/leak`` after
the reset. Intervals are drawn in bulk for all pixels (vectorised, O(pixels + events)); no
per-millisecond frames are ever formed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class StaticChunk:
    """Events of one chunk, unsorted: times in [s] (float64), flat pixel indices, polarity.

    With ``counts_only`` sampling, ``t``/``index``/``on`` are empty and ``counts`` holds ON and
    OFF counts per pixel, shape (2, N).
    """

    t: np.ndarray
    index: np.ndarray
    on: np.ndarray
    counts: np.ndarray | None = None


def sample_static(
    r_on: np.ndarray,
    r_off: np.ndarray,
    leak: np.ndarray,
    theta_on: np.ndarray,
    refractory: float,
    diff: np.ndarray,
    t_last: np.ndarray,
    t0: float,
    t1: float,
    rng: np.random.Generator,
    counts_only: bool = False,
) -> StaticChunk:
    """Sample events in ``[t0, t1)`` and advance the pixel state in place.

    Args:
        r_on: ON noise hazard per pixel in [Hz], shape (N,).
        r_off: OFF noise hazard per pixel in [Hz], shape (N,).
        leak: Leak rate per pixel in [Hz], shape (N,).
        theta_on: ON threshold per pixel (log units), shape (N,).
        refractory: Refractory period in [s].
        diff: Present level minus memorised level, shape (N,); updated to its value at ``t1``.
        t_last: Time of each pixel's last event in [s], shape (N,); updated.
        t0: Chunk start in [s].
        t1: Chunk end in [s].
        rng: Random source.
        counts_only: Return per-pixel ON/OFF counts instead of events (faster; polarity of
            noise events drawn per pixel from the binomial law, which has the same statistics).
    """
    n = r_on.shape[0]
    R = refractory
    # Times accumulate over many intervals: float64 throughout.
    r_on, r_off = r_on.astype(np.float64), r_off.astype(np.float64)
    leak, theta_on = leak.astype(np.float64), theta_on.astype(np.float64)
    r = r_on + r_off
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_r = np.where(r > 0, 1.0 / r, np.inf)
        leak_cap = np.where(leak > 0, np.maximum(1.0 / leak, R), np.inf)
        p_on = np.where(r > 0, r_on * inv_r, 0.0)
        # Time for the leak to carry diff up to theta_on from its present value.
        to_leak = np.where(leak > 0, np.maximum(theta_on - diff, 0.0) / (leak * theta_on), np.inf)
        mean_interval = R + np.where(
            np.isfinite(leak_cap) & (r > 0),
            (1 - np.exp(-r * (leak_cap - R))) * inv_r,
            np.where(r > 0, inv_r, leak_cap - R),
        )
    ready = np.maximum(t0, t_last + R)
    t_noise = ready + rng.standard_exponential(n) * inv_r
    t_leak = np.maximum(t0 + to_leak, t_last + R)
    first = np.minimum(t_noise, t_leak)
    first_noise = t_noise < t_leak

    act = np.flatnonzero(first < t1)
    quiet = np.ones(n, dtype=bool)
    quiet[act] = False
    diff[quiet] += leak[quiet] * theta_on[quiet] * (t1 - t0)

    n_noise = np.zeros(n, dtype=np.int64)  # counts_only tallies
    n_leak = np.zeros(n, dtype=np.int64)
    times, index, pols = [], [], []
    fn = first_noise[act]
    if counts_only:
        n_noise[act[fn]] += 1
        n_leak[act[~fn]] += 1
    else:
        first_pol = np.ones(len(act), dtype=bool)
        first_pol[fn] = rng.random(int(fn.sum())) < p_on[act][fn]
        times.append(first[act])
        index.append(act)
        pols.append(first_pol)
    last = first[act].copy()

    inv_r32 = inv_r.astype(np.float32)
    leak_cap32 = leak_cap.astype(np.float32)
    live = np.arange(len(act))
    while live.size:
        pix = act[live]
        start_t = last[live]
        k = np.ceil((t1 - start_t) / mean_interval[pix] * 1.25 + 2).astype(np.int64)
        starts = np.cumsum(k) - k
        # Intervals in float32 (1e-7 relative is far below 1 us); times accumulate in float64.
        e = rng.standard_exponential(int(k.sum()), dtype=np.float32)
        wait_noise = np.repeat(inv_r32[pix], k)
        wait_noise *= e
        wait_noise += np.float32(R)
        cap = np.repeat(leak_cap32[pix], k)
        is_noise = wait_noise < cap
        step = np.where(is_noise, wait_noise, cap).astype(np.float64)
        # One cumsum for all segments: each segment's first step also jumps from the previous
        # segment's end to this segment's start time.
        seg_total = np.add.reduceat(step, starts)
        prev_end = np.concatenate(([0.0], (start_t + seg_total)[:-1]))
        step[starts] += start_t - prev_end
        t = np.cumsum(step)
        keep = t < t1
        ends = starts + k - 1
        kept_per_seg = np.add.reduceat(keep, starts)
        if counts_only:
            noise_per_seg = np.add.reduceat(keep & is_noise, starts)
            n_noise[pix] += noise_per_seg
            n_leak[pix] += kept_per_seg - noise_per_seg
        else:
            seg = np.repeat(np.arange(live.size), k)
            pol = np.ones(seg.size, dtype=bool)
            noise_kept = keep & is_noise
            pol[noise_kept] = (
                rng.random(int(noise_kept.sum())) < np.repeat(p_on[pix], k)[noise_kept]
            )
            times.append(t[keep])
            index.append(pix[seg[keep]])
            pols.append(pol[keep])
        # Within a segment times increase, so the last kept one is at starts + kept - 1.
        has = kept_per_seg > 0
        last[live[has]] = t[(starts + kept_per_seg - 1)[has]]
        live = live[t[ends] < t1]
    t_last[act] = last
    diff[act] = leak[act] * theta_on[act] * (t1 - last)
    if counts_only:
        on_noise = rng.binomial(n_noise, p_on)
        counts = np.stack([on_noise + n_leak, n_noise - on_noise])
        empty = np.zeros(0)
        return StaticChunk(empty, empty.astype(np.int64), empty.astype(bool), counts)
    return StaticChunk(np.concatenate(times), np.concatenate(index), np.concatenate(pols))
