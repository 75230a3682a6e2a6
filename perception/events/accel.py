"""Optional compiled decoders (``pip install 'evgrasp[fast]'`` brings numba).

The numpy decoders in :mod:`.evt2` define the behaviour; these produce identical output (a
test compares them) about 5-10x faster. numba is imported on first use only; without it
:func:`available` is False and the numpy path is used. ``EVGRASP_NO_NUMBA=1`` forces numpy.
"""

from __future__ import annotations

import functools
import importlib.util
import os

import numpy as np

from evgrasp.perception.events.types import EVENT_DTYPE

_HIGH_RANGE = 1 << 28


def available() -> bool:
    """True when numba is installed and not disabled by ``EVGRASP_NO_NUMBA``."""
    return not os.environ.get("EVGRASP_NO_NUMBA") and importlib.util.find_spec("numba") is not None


@functools.cache
def _kernels() -> dict:
    import numba

    return {"evt2": numba.njit(cache=True, nogil=True)(_evt2_kernel)}


def _evt2_kernel(w, out, time_high, seen_high, max_step, stats):  # pragma: no cover - compiled
    """Decode EVT2 words into ``out``; stats = [n_off, n_on, n_high, n_trig, n_other,
    n_cont, max_x, max_y, unsorted, bad_index, n_jumps, first_jump_index, first_jump_step].
    Returns (n_events, time_high, seen). Wraps and jumps as in :func:`.time_jumps.unwrap`."""
    n = 0
    last_t = -1
    half = _HIGH_RANGE // 2
    for i in range(w.size):
        v = w[i]
        k = v >> 28
        if k <= 1:
            t = (time_high << 6) | ((v >> 22) & 0x3F)
            x = (v >> 11) & 0x7FF
            y = v & 0x7FF
            out[n].t = t
            out[n].x = x
            out[n].y = y
            out[n].p = k
            n += 1
            stats[k] += 1
            if x > stats[6]:
                stats[6] = x
            if y > stats[7]:
                stats[7] = y
            if t < last_t:
                stats[8] += 1
            last_t = t
        elif k == 8:
            raw = v & 0x0FFFFFFF
            base = (time_high // _HIGH_RANGE) * _HIGH_RANGE
            step = raw - time_high % _HIGH_RANGE
            if seen_high and step < -half and step + _HIGH_RANGE <= max_step:
                base += _HIGH_RANGE
            new_high = base + raw
            if seen_high and abs(new_high - time_high) > max_step:
                if stats[10] == 0:
                    stats[11] = i
                    stats[12] = new_high - time_high
                stats[10] += 1
            time_high = new_high
            seen_high = True
            stats[2] += 1
        elif k == 0xA:
            stats[3] += 1
        elif k == 0xE:
            stats[4] += 1
        elif k == 0xF:
            stats[5] += 1
        else:
            stats[9] = i
            return n, time_high, seen_high
    return n, time_high, seen_high


def decode_evt2(w: np.ndarray, time_high: int, seen_high: bool, max_step: int):
    """Compiled EVT2 decode: (events, time_high, seen_high, stats) for uint32 words ``w``;
    ``max_step`` is the largest plausible TIME_HIGH step (64 us units)."""
    out = np.empty(w.size, dtype=EVENT_DTYPE)
    stats = np.zeros(13, dtype=np.int64)
    stats[6] = stats[7] = -1
    stats[9] = -1
    n, th, seen = _kernels()["evt2"](
        w, out, np.int64(time_high), seen_high, np.int64(max_step), stats
    )
    return out[:n], int(th), bool(seen), stats
