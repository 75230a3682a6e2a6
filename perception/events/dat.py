"""Prophesee DAT (decoded CD events): ``%`` header (``% Version 2``, ``% Width``, ``% Height``,
...), then two bytes (event type, event size = 8), then records of uint32 t [us] and uint32
packed x (bits 0-13), y (bits 14-27), p (bit 28). The 32-bit time wraps after about 71.6 min;
records are in time order, so a fall-back from near the top of the range to near zero is
unwrapped; any other step over :data:`MAX_STEP_US` (4.5 min: DAT has no time words, only
records, so quiet stretches are allowed) is a time jump (:mod:`.time_jumps`), kept and reported.
"""

from __future__ import annotations

import numpy as np

from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.time_jumps import JumpLog, unwrap
from evgrasp.perception.events.types import EVENT_DTYPE

MAX_STEP_US = 1 << 28
"""Largest plausible step between consecutive DAT records [us]."""
RECORD = np.dtype([("t", "<u4"), ("xyp", "<u4")])
EVENT_TYPE_CD = 0x0C
ACCEPTED_TYPES = (0x00, 0x0C)


class DatDecoder:
    """Stateful DAT decoder over record blocks."""

    def __init__(self) -> None:
        self.last = 0  # unwrapped time of the latest record
        self.seen = False
        self.records = 0
        self.jumps = JumpLog()

    def decode(self, records: np.ndarray) -> np.ndarray:
        t = records["t"].astype(np.int64)
        full, idx, steps = unwrap(t, self.last, self.seen, 1 << 32, MAX_STEP_US)
        self.jumps.add(idx, steps, self.records)
        if t.size:
            self.last, self.seen = int(full[-1]), True
        self.records += t.size
        xyp = records["xyp"]
        ev = np.empty(t.size, dtype=EVENT_DTYPE)
        ev["t"] = full
        ev["x"] = xyp & 0x3FFF
        ev["y"] = (xyp >> 14) & 0x3FFF
        ev["p"] = (xyp >> 28) & 1
        return ev


def encode(events: np.ndarray) -> np.ndarray:
    """DAT records for sorted events (t stored modulo 2^32)."""
    rec = np.empty(len(events), dtype=RECORD)
    rec["t"] = (events["t"].astype(np.int64) & 0xFFFFFFFF).astype(np.uint32)
    rec["xyp"] = (
        (events["x"].astype(np.uint32) & 0x3FFF)
        | ((events["y"].astype(np.uint32) & 0x3FFF) << 14)
        | ((events["p"].astype(np.uint32) & 1) << 28)
    )
    if len(events) and np.any(np.diff(events["t"]) < 0):
        raise EventError("DAT writer needs events sorted by t")
    return rec
