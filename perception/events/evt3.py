"""Prophesee RAW EVT 3.0: 16-bit little-endian words, type in the top 4 bits.

0x0 ADDR_Y (y = w & 0x7FF), 0x2 ADDR_X (x = w & 0x7FF, polarity bit 11: one event),
0x3 VECT_BASE_X (base x and polarity), 0x4 VECT_12 (12-bit mask of events from base x, then
base x += 12), 0x5 VECT_8 (8 bits, base x += 8), 0x6 TIME_LOW (12 LSBs), 0x8 TIME_HIGH
(12 MSBs of a 24-bit time), 0xA/0xC EXT_TRIGGER, 0xE OTHERS, 0x7/0xF CONTINUED.
t = (time_high << 12) | time_low [us].

Time wrap: only TIME_HIGH counts. The 24-bit time wraps about every 16.8 s, seen as TIME_HIGH
falling back from near the top of its range to near zero; other steps over
:data:`~.time_jumps.MAX_STEP_US` are time jumps (:mod:`.time_jumps`): kept, counted, reported.
Real streams also carry small local decreases of
TIME_LOW (about 12 us, from the sensor's readout order); these are NOT overflows (a decoder that
treats every decrease as one stretches 8.8 ms of data to 54 ms). Events are returned in stream
order; :func:`evgrasp.perception.events.io.iter_events` re-sorts the small inversions.
"""

from __future__ import annotations

import numpy as np

from evgrasp.perception.events import accel
from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.time_jumps import MAX_STEP_US, JumpLog, time_words, unwrap
from evgrasp.perception.events.types import EVENT_DTYPE

ADDR_Y, ADDR_X, VECT_BASE_X, VECT_12, VECT_8 = 0x0, 0x2, 0x3, 0x4, 0x5
TIME_LOW, CONTINUED_4, TIME_HIGH, EXT_TRIGGER_A, EXT_TRIGGER, OTHERS, CONTINUED_12 = (
    0x6, 0x7, 0x8, 0xA, 0xC, 0xE, 0xF,
)  # fmt: skip
KNOWN_TYPES = (ADDR_Y, ADDR_X, VECT_BASE_X, VECT_12, VECT_8, TIME_LOW, CONTINUED_4, TIME_HIGH,
               EXT_TRIGGER_A, EXT_TRIGGER, OTHERS, CONTINUED_12)  # fmt: skip
_HIGH = 1 << 12


def _ffill(mask: np.ndarray, values: np.ndarray, initial: int) -> np.ndarray:
    """Value of the latest word where ``mask`` holds, at every word (``initial`` before any)."""
    table = np.concatenate(([initial], values.astype(np.int64)))
    return table[np.cumsum(mask)]


class Evt3Decoder:
    """Stateful EVT 3.0 decoder: feed word blocks in file order; state spans blocks."""

    def __init__(self) -> None:
        self._carry_inc = 0  # vector x increments since the latest VECT_BASE_X
        self.high = 0  # unwrapped TIME_HIGH (12-bit counter plus wraps)
        self.low = 0
        self.y = 0
        self.base_x = 0
        self.pol = 0
        self.seen_high = False
        self.words = 0
        self.jumps = JumpLog()

    use_compiled = True

    def decode(self, words: np.ndarray) -> np.ndarray:
        """Decode uint16 words; raises :class:`EventError` on an unknown event type."""
        if self.use_compiled and accel.available():
            return self._decode_compiled(np.ascontiguousarray(words, dtype=np.uint16))
        return self._decode_numpy(words)

    def _decode_compiled(self, w: np.ndarray) -> np.ndarray:
        state = np.array([self.high, self.low, self.y, self.base_x + self._carry_inc, self.pol,
                          self.seen_high], dtype=np.int64)  # fmt: skip
        ev, stats = accel.decode_evt3(w, state, MAX_STEP_US >> 12)
        if stats[4] >= 0:
            i = int(stats[4])
            raise EventError(
                f"EVT3: unknown event type 0x{int(w[i] >> 12):X} at word {self.words + i} "
                f"(0x{int(w[i]):04X}): damaged file or not EVT 3.0"
            )
        if stats[8] >= 0:
            raise EventError("EVT3: vector events run past x = 2047: damaged file")
        self.jumps.merge(int(stats[5]), self.words + int(stats[6]), int(stats[7]) << 12)
        self.high, self.low, self.y = int(state[0]), int(state[1]), int(state[2])
        self.base_x, self._carry_inc, self.pol = int(state[3]), 0, int(state[4])
        self.seen_high = bool(state[5])
        self.max_x, self.max_y = int(stats[1]), int(stats[2])
        self.sorted = stats[3] == 0
        self.words += w.size
        return ev

    def _decode_numpy(self, words: np.ndarray) -> np.ndarray:
        self.max_x, self.sorted = None, False  # the reader checks bounds and order itself
        w = words.astype(np.uint16, copy=False).astype(np.int64)
        n = w.size
        kind = w >> 12
        bad = ~np.isin(kind, KNOWN_TYPES)
        if bad.any():
            i = int(np.argmax(bad))
            raise EventError(
                f"EVT3: unknown event type 0x{int(kind[i]):X} at word {self.words + i} "
                f"(0x{int(w[i]):04X}): damaged file or not EVT 3.0"
            )
        is_high = kind == TIME_HIGH
        highs = w[is_high] & 0xFFF
        full_high, idx, steps = unwrap(highs, self.high, self.seen_high, _HIGH, MAX_STEP_US >> 12)
        self.jumps.add(np.flatnonzero(is_high)[idx], steps << 12, self.words)
        high = _ffill(is_high, full_high, self.high)
        is_low = kind == TIME_LOW
        low = _ffill(is_low, w[is_low] & 0xFFF, self.low)
        is_y = kind == ADDR_Y
        y = _ffill(is_y, w[is_y] & 0x7FF, self.y)
        t = (high << 12) | low

        # Single events.
        sx = np.flatnonzero(kind == ADDR_X)
        # Vector events: base x from the latest VECT_BASE_X, advanced by earlier vectors.
        is_base = kind == VECT_BASE_X
        inc = np.where(kind == VECT_12, 12, np.where(kind == VECT_8, 8, 0))
        cum_before = np.cumsum(inc) - inc
        base_val = _ffill(is_base, w[is_base] & 0x7FF, self.base_x)
        base_pol = _ffill(is_base, (w[is_base] >> 11) & 1, self.pol)
        cum_at_base = _ffill(is_base, cum_before[is_base], -self._carry_inc)
        base_now = base_val + cum_before - cum_at_base
        vec = np.flatnonzero((kind == VECT_12) | (kind == VECT_8))
        width = np.where(kind[vec] == VECT_12, 12, 8)
        bits = (w[vec, None] >> np.arange(12)) & 1
        bits[:, 8:] *= width[:, None] == 12
        vi, vb = np.nonzero(bits)
        word_of = np.concatenate([sx, vec[vi]])
        order = np.argsort(word_of, kind="stable")  # stream order
        xs = np.concatenate([w[sx] & 0x7FF, base_now[vec[vi]] + vb])
        ps = np.concatenate([(w[sx] >> 11) & 1, base_pol[vec[vi]]])
        ev = np.empty(word_of.size, dtype=EVENT_DTYPE)
        wo = word_of[order]
        ev["t"] = t[wo]
        ev["x"] = xs[order]
        ev["y"] = y[wo]
        ev["p"] = ps[order]
        # Carry state to the next block.
        self.high = int(high[-1]) if n else self.high
        self.low = int(low[-1]) if n else self.low
        self.y = int(y[-1]) if n else self.y
        if n:
            self.base_x = int(base_val[-1])
            self.pol = int(base_pol[-1])
            # Increments after the latest base in this block keep advancing the next block's x.
            self._carry_inc = int(cum_before[-1] + inc[-1] - cum_at_base[-1])
        self.seen_high = self.seen_high or bool(highs.size)
        self.words += n
        if np.any(xs >= 2048):
            raise EventError("EVT3: vector events run past x = 2047: damaged file")
        return ev


def encode(events: np.ndarray, prev_high: int = 0) -> np.ndarray:
    """EVT 3.0 words for sorted events: TIME_HIGH / TIME_LOW / ADDR_Y when they change, then
    one ADDR_X per event (no vector compression).

    ``prev_high`` is ``t >> 12`` of the last event already written (0 at file start), so that
    a stream can be encoded in chunks.
    """
    t = events["t"].astype(np.int64)
    if t.size and (t[0] < 0 or np.any(np.diff(t) < 0)):
        raise EventError("EVT3 writer needs events sorted by t with t >= 0")
    n = t.size
    high = t >> 12
    low = t & 0xFFF
    y = events["y"].astype(np.int64)
    first = np.zeros(n, dtype=bool)
    if n:
        first[0] = True
    # TIME_HIGH words: the decoder takes only small steps as plausible, so a longer gap is
    # filled with intermediate words, as a sensor would emit them.
    n_high, hi_ev, k, value = time_words(high, prev_high, MAX_STEP_US >> 12, force_first=True)
    dh = high - np.concatenate(([prev_high], high[:-1]))
    new_low = first | (dh > 0) | (np.diff(low, prepend=low[:1] if n else low) != 0)
    new_y = first | (np.diff(y, prepend=y[:1] if n else y) != 0)
    per_event = n_high + new_low + new_y + 1
    ends = np.cumsum(per_event)
    out = np.empty(int(ends[-1]) if n else 0, dtype=np.uint16)
    start = ends - per_event
    out[start[hi_ev] + k] = (TIME_HIGH << 12) | (value & 0xFFF)
    pos = start + n_high
    out[pos[new_low]] = (TIME_LOW << 12) | low[new_low]
    pos = pos + new_low
    out[pos[new_y]] = (ADDR_Y << 12) | (y[new_y] & 0x7FF)
    pos = pos + new_y
    x = events["x"].astype(np.int64) & 0x7FF
    out[pos] = (ADDR_X << 12) | ((events["p"].astype(np.int64) & 1) << 11) | x
    return out
