"""Event array type shared by the emulator and event I/O."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EVENT_DTYPE = np.dtype([("t", "<i8"), ("x", "<u2"), ("y", "<u2"), ("p", "u1")])
"""Events: t in [us] (sorted), x, y in [px] (OpenCV image coordinates), p = 1 ON / 0 OFF."""


@dataclass
class StreamInfo:
    """One stream of a container file (an AEDAT 4 stream, a ROS bag topic).

    Attributes:
        id: Stream id (AEDAT 4) or connection index (bags).
        name: Stream name (AEDAT 4 ``originalOutputName``) or topic.
        type: Type identifier (``EVTS``, ``IMUS``, ...) or message type.
        width: Sensor width the stream declares [px] (0: not said).
        height: Sensor height [px].
        packets: Packets or messages in the file.
        elements: Events decoded from it (the stream that was read; 0 for the others).
    """

    id: int
    name: str
    type: str
    width: int = 0
    height: int = 0
    packets: int = 0
    elements: int = 0


def empty_events(n: int = 0) -> np.ndarray:
    """An uninitialised event array of length ``n``."""
    return np.empty(n, dtype=EVENT_DTYPE)


def concat_events(chunks: list[np.ndarray]) -> np.ndarray:
    """Concatenate event arrays (as raw records: numpy's field-by-field copy of structured
    arrays is several times slower)."""
    if not chunks:
        return empty_events(0)
    raw = np.concatenate([c.view(np.dtype((np.void, EVENT_DTYPE.itemsize))) for c in chunks])
    return raw.view(EVENT_DTYPE)


def make_events(t, x, y, p) -> np.ndarray:
    """Pack column arrays into an event array (no sorting)."""
    t = np.asarray(t)
    ev = np.empty(len(t), dtype=EVENT_DTYPE)
    ev["t"], ev["x"], ev["y"], ev["p"] = t, x, y, p
    return ev


def events_from_columns(source: str, columns: dict[str, np.ndarray]) -> np.ndarray:
    """Validated events from stored columns ``t``, ``x``, ``y``, ``p`` (HDF5, NPZ, ...).

    Checks, each a :class:`~evgrasp.perception.events.errors.EventError` naming ``source``
    and the column: one dimension and equal lengths; integer types (``p`` may be bool);
    t >= 0 and sorted; 0 <= x, y < 65536; p in {0, 1}. Nothing is cast silently.
    """
    from evgrasp.perception.events.errors import EventError

    n = None
    for c in ("t", "x", "y", "p"):
        col = columns[c]
        if col.ndim != 1:
            raise EventError(f"{source}: column {c} has shape {col.shape}, expected (N,)")
        if n is not None and col.shape[0] != n:
            raise EventError(f"{source}: column {c} has {col.shape[0]} values, t has {n}")
        n = col.shape[0] if n is None else n
        kind = col.dtype.kind
        if not (kind in "iu" or (c == "p" and kind == "b")):
            raise EventError(f"{source}: column {c} has type {col.dtype}, expected integers")
    t = columns["t"]
    if n:
        if t.dtype.kind == "u" and t.dtype.itemsize == 8 and int(t.max()) >= 1 << 63:
            raise EventError(f"{source}: column t holds values beyond int64")
        t = t.astype(np.int64)
        if int(t.min()) < 0:
            i = int(np.argmax(t < 0))
            raise EventError(f"{source}: t[{i}] = {int(t[i])} is negative")
        down = np.flatnonzero(t[1:] < t[:-1])
        if down.size:
            i = int(down[0])
            raise EventError(
                f"{source}: t is not sorted ({down.size} decreases; first t[{i + 1}] = "
                f"{int(t[i + 1])} < t[{i}] = {int(t[i])})"
            )
        for c, hi in (("x", 1 << 16), ("y", 1 << 16), ("p", 2)):
            col = columns[c].astype(np.int64)
            bad = (col < 0) | (col >= hi)
            if bad.any():
                i = int(np.argmax(bad))
                raise EventError(f"{source}: {c}[{i}] = {int(col[i])} is outside 0..{hi - 1}")
    return make_events(t, columns["x"], columns["y"], columns["p"])
