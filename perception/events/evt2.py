"""Prophesee RAW EVT 2.0: 32-bit little-endian words, type in the top 4 bits.

CD_OFF (0) / CD_ON (1): timestamp LSBs ``(w >> 22) & 0x3F``, x ``(w >> 11) & 0x7FF``,
y ``w & 0x7FF``. EV_TIME_HIGH (8): timestamp MSBs ``w & 0x0FFFFFFF``; t = MSB << 6 | LSB [us].
EXT_TRIGGER (0xA), OTHERS (0xE) and CONTINUED (0xF) carry no CD events and are skipped.
The 34-bit time (about 4.8 h) is unwrapped when TIME_HIGH falls back from near the top of its
range to near zero; other steps over :data:`~.time_jumps.MAX_STEP_US` are time jumps
(:mod:`.time_jumps`): kept, counted, reported.
"""

from __future__ import annotations

import numpy as np

from evgrasp.perception.events import accel
from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.time_jumps import MAX_STEP_US, JumpLog, time_words, unwrap
from evgrasp.perception.events.types import EVENT_DTYPE, concat_events

CD_OFF, CD_ON, TIME_HIGH, EXT_TRIGGER, OTHERS, CONTINUED = 0x0, 0x1, 0x8, 0xA, 0xE, 0xF
KNOWN_TYPES = (CD_OFF, CD_ON, TIME_HIGH, EXT_TRIGGER, OTHERS, CONTINUED)
_HIGH_RANGE = 1 << 28


class Evt2Decoder:
    """Stateful EVT 2.0 decoder: feed word blocks in file order; state spans blocks."""

    def __init__(self) -> None:
        self.time_high = 0  # unwrapped MSBs, already including wraps
        self.seen_high = False
        self.words = 0
        self.counts = {t: 0 for t in KNOWN_TYPES}
        self.jumps = JumpLog()

    use_compiled = True

    def decode(self, words: np.ndarray) -> np.ndarray:
        """Decode uint32 words; raises :class:`EventError` on an unknown event type."""
        w = words.astype(np.uint32, copy=False)
        if self.use_compiled and accel.available():
            return self._decode_compiled(w)
        return self._decode_numpy(w)

    def _decode_compiled(self, w: np.ndarray) -> np.ndarray:
        ev, th, seen, stats = accel.decode_evt2(w, self.time_high, self.seen_high, MAX_STEP_US >> 6)
        if stats[9] >= 0:
            i = int(stats[9])
            raise EventError(
                f"EVT2: unknown event type 0x{int(w[i] >> 28):X} at word {self.words + i} "
                f"(0x{int(w[i]):08X}): damaged file or not EVT 2.0"
            )
        for key, j in zip(KNOWN_TYPES, (0, 1, 2, 3, 4, 5), strict=True):
            self.counts[key] += int(stats[j])
        self.jumps.merge(int(stats[10]), self.words + int(stats[11]), int(stats[12]) << 6)
        self.time_high, self.seen_high = th, seen
        self.max_x, self.max_y = int(stats[6]), int(stats[7])
        self.sorted = stats[8] == 0
        self.words += w.size
        return ev

    def _decode_numpy(self, w: np.ndarray) -> np.ndarray:
        kind = w >> 28
        is_cd = kind <= CD_ON
        high_pos = np.flatnonzero(kind == TIME_HIGH)
        n_cd = int(np.count_nonzero(is_cd))
        n_other = w.size - n_cd - high_pos.size
        self.counts[TIME_HIGH] += high_pos.size
        if n_other:
            other = kind[~is_cd & (kind != TIME_HIGH)]
            found = np.bincount(other, minlength=16)
            bad = np.flatnonzero(found * ~_KNOWN_LUT)
            if bad.size:
                i = int(np.argmax(kind == bad[0]))
                raise EventError(
                    f"EVT2: unknown event type 0x{int(kind[i]):X} at word {self.words + i} "
                    f"(0x{int(w[i]):08X}): damaged file or not EVT 2.0"
                )
            for t in (EXT_TRIGGER, OTHERS, CONTINUED):
                self.counts[t] += int(found[t])
        highs = (w[high_pos] & 0x0FFFFFFF).astype(np.int64)
        highs, idx, steps = unwrap(
            highs, self.time_high, self.seen_high, _HIGH_RANGE, MAX_STEP_US >> 6
        )
        self.jumps.add(high_pos[idx], steps << 6, self.words)
        # Each CD word takes the latest TIME_HIGH before it (the one carried over from the
        # previous block before the first): count CD words per TIME_HIGH segment, repeat.
        table = np.concatenate(([self.time_high], highs)) << 6
        bounds = np.concatenate(([0], high_pos))
        cd_per_seg = np.add.reduceat(is_cd, bounds) if w.size else np.zeros(1, dtype=np.int64)
        if high_pos.size and high_pos[0] == 0:
            cd_per_seg[0] = 0  # reduceat of an empty leading segment returns one element
        wc = w[is_cd]
        t = np.repeat(table, cd_per_seg)
        t += (wc >> 22) & 0x3F
        ev = np.empty(n_cd, dtype=EVENT_DTYPE)
        ev["t"] = t
        x = (wc >> 11) & 0x7FF
        y = wc & 0x7FF
        ev["x"] = x
        ev["y"] = y
        ev["p"] = wc >> 28
        # Cheap on contiguous columns; the reader uses these instead of re-scanning ev.
        self.max_x = int(x.max()) if n_cd else -1
        self.max_y = int(y.max()) if n_cd else -1
        self.sorted = bool(n_cd < 2 or np.all(t[1:] >= t[:-1]))
        self.counts[CD_ON] += int(np.count_nonzero(ev["p"]))
        self.counts[CD_OFF] += n_cd - int(np.count_nonzero(ev["p"]))
        if highs.size:
            self.time_high = int(highs[-1])
            self.seen_high = True
        self.words += w.size
        return ev


_KNOWN_LUT = np.zeros(16, dtype=bool)
_KNOWN_LUT[list(KNOWN_TYPES)] = True


def encode(events: np.ndarray, prev_high: int | None = None) -> np.ndarray:
    """EVT 2.0 words for sorted events: a TIME_HIGH word wherever t >> 6 changes (several, at
    most :data:`~.time_jumps.MAX_STEP_US` apart, across a longer gap, as a sensor emits them).

    ``prev_high`` is ``t >> 6`` of the last event already written (None at the file's
    start), so that a stream can be encoded in chunks.
    """
    if accel.available() and events.dtype == EVENT_DTYPE:
        out = accel.encode_evt2(events, prev_high, MAX_STEP_US >> 6)
        if out is None:
            raise EventError("EVT2 writer needs events sorted by t with t >= 0")
        return out
    t = events["t"].astype(np.int64)
    if t.size and (t[0] < 0 or np.any(np.diff(t) < 0)):
        raise EventError("EVT2 writer needs events sorted by t with t >= 0")
    n = t.size
    high = t >> 6
    n_high, ev_of, k, value = time_words(high, prev_high, MAX_STEP_US >> 6)
    ends = np.cumsum(n_high + 1)
    out = np.empty(int(ends[-1]) if n else 0, dtype=np.uint32)
    start = ends - n_high - 1
    out[start[ev_of] + k] = (np.uint32(TIME_HIGH) << 28) | (value & 0x0FFFFFFF).astype(np.uint32)
    kind = events["p"].astype(np.uint32) & 1
    out[start + n_high] = (
        (kind << 28)
        | ((t & 0x3F).astype(np.uint32) << 22)
        | ((events["x"].astype(np.uint32) & 0x7FF) << 11)
        | (events["y"].astype(np.uint32) & 0x7FF)
    )
    return out


def decode_parallel(decoder: Evt2Decoder, words: np.ndarray, pool) -> np.ndarray:
    """Decode a block as two halves on a thread pool (numpy releases the GIL).

    The second half starts from the state after the first half (its TIME_HIGH words unwrapped
    first), so the halves are independent; the result equals ``decoder.decode(words)``.
    """
    if words.size < 200_000 or (decoder.use_compiled and accel.available()):
        return decoder.decode(words)
    mid = words.size // 2
    first, second = words[:mid], words[mid:]
    other = Evt2Decoder()
    other.time_high, other.seen_high = decoder.time_high, decoder.seen_high
    # The second half starts from the exact state after the first: unwrap its TIME_HIGH words
    # (a cheap pass; the plausibility rules need every one of them, not just the last).
    highs = (first[(first >> 28) == TIME_HIGH] & 0x0FFFFFFF).astype(np.int64)
    if highs.size:
        full, _, _ = unwrap(
            highs, decoder.time_high, decoder.seen_high, _HIGH_RANGE, MAX_STEP_US >> 6
        )
        other.time_high, other.seen_high = int(full[-1]), True
    other.words = decoder.words + mid
    fa = pool.submit(decoder.decode, first)
    fb = pool.submit(other.decode, second)
    a, b = fa.result(), fb.result()
    decoder.max_x, decoder.max_y = max(decoder.max_x, other.max_x), max(decoder.max_y, other.max_y)
    decoder.sorted = (
        decoder.sorted and other.sorted and (not a.size or not b.size or b["t"][0] >= a["t"][-1])
    )
    decoder.time_high, decoder.seen_high = other.time_high, other.seen_high
    decoder.words = other.words
    for t in KNOWN_TYPES:
        decoder.counts[t] += other.counts[t]
    j = other.jumps
    decoder.jumps.merge(j.count, j.first_index, j.first_step_us)
    return concat_events([a, b])
