"""Optional compiled decoders (``pip install 'evgrasp[fast]'`` brings numba); the emulator's
compiled signal path (:mod:`.signal_kernel`) uses the same switch.

The numpy decoders in :mod:`.evt2` and :mod:`.evt3` define the behaviour; these produce
identical output (tests compare them) about 5-30x faster. numba is imported on first use
only; without it :func:`available` is False and the numpy path is used;
``EVGRASP_NO_NUMBA=1`` forces numpy.
"""

from __future__ import annotations

import functools
import gc
import importlib.util
import os
import sys
import threading

import numpy as np

from evgrasp.perception.events.types import EVENT_DTYPE, concat_events

_HIGH_RANGE = 1 << 28


def installed() -> bool:
    """True when numba is importable."""
    return importlib.util.find_spec("numba") is not None


def available() -> bool:
    """True when numba is installed and not disabled by ``EVGRASP_NO_NUMBA``."""
    return not os.environ.get("EVGRASP_NO_NUMBA") and installed()


_LEAN = False
_IMPORT_LOCK = threading.Lock()


def lean_numba() -> None:
    """Let this process load numba without SciPy (the CLI's: none of evgrasp's kernels needs
    numba's BLAS-backed maths). numba's array-maths module imports ``scipy.linalg`` when it is
    imported, only to learn whether compiled ``np.dot``-style code may call BLAS (a command's
    start-up to its first kernel: 0.62 against 0.76 s here); told there is none, numba uses its
    own loops there. SciPy stays
    importable as usual; no effect once numba or ``scipy.linalg`` is loaded.

    The import also runs with the garbage collector paused and then freezes what is alive
    (``gc.freeze``): numba's ~60,000 long-lived objects are not scanned again by later
    collections or at exit (a 3 s VGA video's command: 2.91-3.00 against 3.26-3.63 s, most of
    it at the interpreter's exit). A process-wide change, so the CLI's only."""
    global _LEAN
    _LEAN = True


def import_numba():
    """``import numba``, after :func:`lean_numba` without SciPy's linear algebra."""
    # One thread at a time: a video's frame reader and its emulator load kernels at once.
    with _IMPORT_LOCK:
        if _LEAN and "numba" not in sys.modules and "scipy.linalg" not in sys.modules:
            sys.modules["scipy.linalg"] = None  # numba's probe then finds no SciPy BLAS
            gc.disable()
            try:
                import numba.np.arraymath
            finally:
                if sys.modules.get("scipy.linalg", 0) is None:  # still the block: remove it
                    del sys.modules["scipy.linalg"]
                gc.enable()
            gc.freeze()
    import numba

    return numba


@functools.cache
def _kernels() -> dict:
    numba = import_numba()

    jit = numba.njit(cache=True, nogil=True)
    return {"evt2": jit(_evt2_kernel), "evt3": jit(_evt3_kernel),
            "evt2_encode": jit(_evt2_encode_kernel)}  # fmt: skip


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


def _evt2_encode_kernel(ev, start, forced, max_step, out):  # pragma: no cover - compiled
    """EVT 2.0 words of sorted events ``ev`` as :func:`.evt2.encode` writes them (the same
    TIME_HIGH words from :func:`.time_jumps.time_words`' rule): counts the words when
    ``out`` is empty, else writes them. Returns the word count, or -1 for events out of
    order or before 0."""
    n = ev.size
    before = start
    k = 0
    for i in range(n):
        t = ev[i].t
        if t < 0 or (i and t < ev[i - 1].t):
            return -1
        high = t >> 6
        dh = high - before
        nw = -(-dh // max_step) if dh > 0 else 0
        if i == 0 and forced and nw < 1:
            nw = 1
        if out.size:
            for j in range(nw):
                v = high if j == nw - 1 else before + (j + 1) * (high - before) // nw
                out[k + j] = (np.uint32(8) << np.uint32(28)) | np.uint32(v & 0x0FFFFFFF)
            out[k + nw] = (
                (np.uint32(ev[i].p & 1) << np.uint32(28))
                | (np.uint32(t & 0x3F) << np.uint32(22))
                | (np.uint32(ev[i].x & 0x7FF) << np.uint32(11))
                | np.uint32(ev[i].y & 0x7FF)
            )
        k += nw + 1
        before = high
    return k


def encode_evt2(events: np.ndarray, prev_high: int | None, max_step: int) -> np.ndarray | None:
    """Compiled :func:`.evt2.encode`: the same uint32 words, or None for events out of
    order or before 0 (the caller's error)."""
    k = _kernels()["evt2_encode"]
    ev = np.ascontiguousarray(events)
    start = (int(ev["t"][0]) >> 6 if ev.size else 0) if prev_high is None else int(prev_high)
    args = (ev, np.int64(start), prev_high is None, np.int64(max_step))
    n = k(*args, np.zeros(0, np.uint32))
    if n < 0:
        return None
    out = np.empty(n, np.uint32)
    k(*args, out)
    return out


_EVT3_KNOWN = 0b1101_0101_1111_1101  # bit k set: type k is known (0,2,3,4,5,6,7,8,A,C,E,F)


def _evt3_kernel(w, start, out, state, max_step, stats):  # pragma: no cover - compiled
    """Decode EVT 3.0 words ``w[start:]`` into ``out`` in stream order, as
    :class:`.evt3.Evt3Decoder`; returns the index of the first word not decoded (``w.size``
    unless ``out`` filled up: fewer than 12 free slots).

    state = [high (unwrapped), low, y, x of the next vector bit, polarity, seen_high], updated
    in place. stats = [n_events, max_x, max_y, unsorted, bad_index, n_jumps,
    first_jump_index, first_jump_step, past_x_index]. Stops at an unknown type (bad_index) or
    at a vector running past x = 2047 (past_x_index).
    """
    high, low, y, vx, pol, seen = state[0], state[1], state[2], state[3], state[4], state[5]
    half = 2048
    n = 0
    last_t = -1
    cap = out.size - 12
    i = start
    while i < w.size:
        if n > cap:
            break
        v = w[i]
        k = v >> 12
        i += 1
        if k == 0x2 or k == 0x4 or k == 0x5:
            t = (high << 12) | low
            if k == 0x2:
                x = v & 0x7FF
                out[n].t = t
                out[n].x = x
                out[n].y = y
                out[n].p = (v >> 11) & 1
                n += 1
                if x > stats[1]:
                    stats[1] = x
            else:
                width = 12 if k == 0x4 else 8
                m = v & (0xFFF if k == 0x4 else 0xFF)
                for b in range(width):
                    if (m >> b) & 1:
                        x = vx + b
                        if x > 2047:
                            stats[8] = i - 1
                            break
                        out[n].t = t
                        out[n].x = x
                        out[n].y = y
                        out[n].p = pol
                        n += 1
                        if x > stats[1]:
                            stats[1] = x
                if stats[8] >= 0:
                    break
                vx += width
            if y > stats[2]:
                stats[2] = y
            if t < last_t:
                stats[3] += 1
            last_t = t
        elif k == 0x6:
            low = v & 0xFFF
        elif k == 0x0:
            y = v & 0x7FF
        elif k == 0x3:
            vx = v & 0x7FF
            pol = (v >> 11) & 1
        elif k == 0x8:
            raw = v & 0xFFF
            base = (high // 4096) * 4096
            step = raw - high % 4096
            if seen and step < -half and step + 4096 <= max_step:
                base += 4096
            new_high = base + raw
            if seen and abs(new_high - high) > max_step:
                if stats[5] == 0:
                    stats[6] = i - 1
                    stats[7] = new_high - high
                stats[5] += 1
            high = new_high
            seen = 1
        elif not (_EVT3_KNOWN >> k) & 1:
            stats[4] = i - 1
            break
    state[0], state[1], state[2], state[3], state[4], state[5] = high, low, y, vx, pol, seen
    stats[0] = n
    return i


def decode_evt3(w: np.ndarray, state: np.ndarray, max_step: int):
    """Compiled EVT 3.0 decode of uint16 words ``w``: (events, stats); ``state`` (int64, 6)
    is carried in place; ``max_step`` is the largest plausible TIME_HIGH step (4096 us units).

    Output starts at one slot per word (vector words can hold up to 12 events: then the
    kernel stops early and the rest goes to a further buffer)."""
    kernel = _kernels()["evt3"]
    total = np.zeros(9, dtype=np.int64)
    total[1] = total[2] = total[4] = total[8] = -1
    parts, i = [], 0
    while True:
        out = np.empty(max(w.size - i, 0) + 12, dtype=EVENT_DTYPE)
        stats = np.zeros(9, dtype=np.int64)
        stats[1] = stats[2] = stats[4] = stats[8] = -1
        stop = kernel(w, i, out, state, np.int64(max_step), stats)
        parts.append(out[: stats[0]])
        total[0] += stats[0]
        total[1], total[2] = max(total[1], stats[1]), max(total[2], stats[2])
        total[3] += stats[3] + (len(parts) > 1 and _starts_before(parts))
        for j in (4, 8):  # first error wins
            if total[j] < 0:
                total[j] = stats[j]
        if total[5] == 0 and stats[5]:
            total[6], total[7] = stats[6], stats[7]
        total[5] += stats[5]
        if stop >= w.size or stats[4] >= 0 or stats[8] >= 0:
            break
        i = stop
    return (parts[0] if len(parts) == 1 else concat_events(parts)), total


def _starts_before(parts: list[np.ndarray]) -> bool:
    a, b = parts[-2], parts[-1]
    return bool(a.size and b.size and b["t"][0] < a["t"][-1])
