"""Event files: one entry point for Prophesee RAW (EVT 2.0 / 3.0), DAT, HDF5 and NPZ.

* :func:`read_events` -> ``(events, info)``; :func:`iter_events` streams sorted chunks.
* :func:`write_events` writes any format, atomically (temp file, then rename).

Events always come back as :data:`~evgrasp.perception.events.types.EVENT_DTYPE`, sorted by t.
Decoding is vectorised numpy in blocks; readers are strict: unknown event types, coordinates
outside the geometry, impossible headers, files that end inside their header, HDF5 / NPZ
columns of the wrong type, range or order, and anything but a regular file raise
:class:`EventError`. Damage that leaves the file readable is reported with an
:class:`EventFileWarning` that says how much and where: a partial word at the end (bytes
skipped), a binary byte in a ``%`` line (where the header ended), and time jumps that are not
plausible counter wraps (count and byte offset of the first; :mod:`.time_jumps`), which
``strict=True`` turns into an :class:`EventError`.

The decoders are our own (numpy, and compiled with the ``fast`` extra: :mod:`.accel`), not a
peer's: measured by ``evgrasp bench io`` they are faster than faery 0.7.1 and expelliarmus 1.1.12
on EVT 2.0 and 3.0 and exact where those are not (faery keeps the larger of two decreasing EVT 3.0
TIME_LOW words; expelliarmus has the EVT 3.0 time-overflow bug described in :mod:`.evt3`).
expelliarmus is also GPL-2.0, which evgrasp's Apache-2.0 cannot take as a dependency.
"""

from __future__ import annotations

import contextlib
import os
import warnings
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from evgrasp.core.files import atomic_path
from evgrasp.perception.events import aedat4, dat, evt2, evt3, rosbag
from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.npz import read_npz, write_npz_stream
from evgrasp.perception.events.raw_header import (
    MAX_SENSOR_SIDE,
    Header,
    evt_version,
    header_geometry,
    parse_header,
)
from evgrasp.perception.events.types import EVENT_DTYPE, concat_events, events_from_columns

FORMATS = ("evt2", "evt3", "dat", "hdf5", "npz", "aedat4", "rosbag")
HOLDBACK_US = 4096
"""Events this close to a chunk's end wait for the next chunk, to undo small inversions."""


class EventFileWarning(UserWarning):
    """A damaged but readable event file (for example a truncated last word)."""


@dataclass
class EventFileInfo:
    """What a reader found: format, geometry, header fields, skipped bytes."""

    path: str
    format: str
    width: int
    height: int
    header: dict[str, str] = field(default_factory=dict)
    skipped_bytes: int = 0
    reordered: int = 0
    time_jumps: int = 0
    first_time_jump_byte: int = -1
    header_note: str = ""
    geometry_inferred: bool = False
    """The file does not say its geometry: width / height are the bounding box of the events
    read so far (final once the whole file is read)."""
    units: int = 0
    """Words (RAW) or records (DAT) in the file; for HDF5 / NPZ, events."""
    count: int = 0
    """Events (HDF5 / NPZ: known up front; AEDAT 4: once read; RAW / DAT: 0)."""
    streams: list = field(default_factory=list)
    """AEDAT 4: every stream of the file (:class:`.aedat4.Stream`, with packet counts)."""


KNOWN_TYPES = ".raw, .dat, .h5/.hdf5, .npz, .aedat4, a ROS 1 .bag or a ROS 2 bag folder"
"""What the readers take, for messages."""


def _format_from_path(path: Path) -> str | None:
    if rosbag.is_bag(path):
        return "rosbag"
    ext = path.suffix.lower()
    return {".dat": "dat", ".h5": "hdf5", ".hdf5": "hdf5", ".npz": "npz",
            ".aedat4": "aedat4"}.get(ext)  # fmt: skip


def _regular_file(path: Path) -> None:
    """Refuse what is not a regular file (a FIFO or device would block or never end); a ROS 2
    bag folder is accepted."""
    if not path.exists():
        raise EventError(f"{path}: no such file")
    if path.is_dir() and rosbag.is_bag(path):
        return
    if path.is_dir():
        raise EventError(f"{path}: is a folder, not an event file")
    if not path.is_file():
        raise EventError(f"{path}: not a regular file (a pipe or device?)")


def _open_raw_header(path: Path) -> tuple[Header, int]:
    _regular_file(path)
    size = path.stat().st_size
    if size == 0:
        raise EventError(f"{path}: empty file")
    with open(path, "rb") as f:
        try:
            return parse_header(f), size
        except EventError as exc:
            raise EventError(f"{path}: {exc}") from None


def detect_format(path: str | os.PathLike) -> str:
    """Format of an event file from its extension and, for RAW, its header."""
    p = Path(path)
    fmt = _format_from_path(p)
    if fmt:
        return fmt
    _regular_file(p)
    with open(p, "rb") as f:
        if f.read(len(aedat4.MAGIC)) == aedat4.MAGIC:
            return "aedat4"
    header, _ = _open_raw_header(p)
    try:
        version = evt_version(header)
    except EventError as exc:
        raise EventError(f"{path}: {exc}") from None
    if version is not None and version.startswith("2"):
        return "evt2"
    if version is not None and version.startswith("3"):
        return "evt3"
    if p.suffix.lower() == ".raw":
        raise EventError(f"{path}: RAW header does not say which EVT version (no '% evt' line)")
    raise EventError(f"{path}: unknown event file type (expected {KNOWN_TYPES})")


def _geometry(header: Header, width: int | None, height: int | None) -> tuple[int, int] | None:
    """Geometry from the caller, else the header; None when neither says (then inferred)."""
    if width is not None or height is not None:
        if width is None or height is None:
            raise EventError("give both width and height, or neither")
        if not (0 < width <= MAX_SENSOR_SIDE and 0 < height <= MAX_SENSOR_SIDE):
            raise EventError(f"impossible geometry {width}x{height}")
        return int(width), int(height)
    return header_geometry(header)


def require_geometry(info: EventFileInfo) -> tuple[int, int]:
    """(width, height) of a file whose geometry is known, for commands that need it up front
    (frames, calibration); an inferred geometry is refused with what to do about it."""
    if info.geometry_inferred:
        raise EventError(
            f"{info.path}: geometry unknown (no format/geometry line, sensor generation not "
            "recognised); pass --width and --height"
        )
    return info.width, info.height


def iter_events(
    path: str | os.PathLike,
    chunk: int = 1_000_000,
    *,
    format: str | None = None,
    width: int | None = None,
    height: int | None = None,
    info_out: list | None = None,
    strict: bool = False,
    stream: str | None = None,
) -> Iterator[np.ndarray]:
    """Sorted chunks of about ``chunk`` events from an event file.

    Args:
        path: The file.
        chunk: Words (RAW) or records per block; chunks hold roughly that many events.
        format: One of :data:`FORMATS`; detected when None.
        width: Sensor width, overriding or completing the header.
        height: Sensor height.
        info_out: If a list is given, the file's :class:`EventFileInfo` is appended to it
            before the first chunk.
        strict: Raise :class:`EventError` on time jumps instead of warning.
        stream: AEDAT 4: the event stream (name or id; default the first).
    """
    p = Path(path)
    _regular_file(p)
    if chunk <= 0:
        raise EventError(f"chunk must be positive, got {chunk}")
    fmt = format or detect_format(p)
    if fmt not in FORMATS:
        raise EventError(f"unknown format {fmt!r}; known: {', '.join(FORMATS)}")
    if fmt in ("hdf5", "npz"):
        events, info = _read_columnar(p, fmt, width, height)
        if info_out is not None:
            info_out.append(info)
        for i in range(0, len(events), chunk):
            yield events[i : i + chunk]
        return
    if fmt == "aedat4":
        yield from _iter_aedat4(p, chunk, width, height, stream, info_out)
        return
    if fmt == "rosbag":
        yield from _iter_bag(p, chunk, width, height, stream, info_out)
        return
    header, size = _open_raw_header(p)
    geometry = _geometry(header, width, height)
    w, h = geometry or (0, 0)  # unknown: grows to the events' bounding box while reading
    unit = {"evt2": 4, "evt3": 2, "dat": 8}[fmt]
    offset = header.size
    if fmt == "dat":
        if size < offset + 2:
            raise EventError(f"{path}: DAT file ends inside its header")
        with open(p, "rb") as f:
            f.seek(offset)
            ev_type, ev_size = f.read(2)
        if ev_type not in dat.ACCEPTED_TYPES or ev_size != 8:
            raise EventError(
                f"{path}: DAT event type {ev_type} / size {ev_size} is not CD events of 8 bytes"
            )
        offset += 2
    payload = size - offset
    tail = payload % unit
    info = EventFileInfo(str(p), fmt, w, h, dict(header.fields), skipped_bytes=tail)
    info.header_note = header.note
    info.units = payload // unit
    info.geometry_inferred = geometry is None
    if info_out is not None:
        info_out.append(info)
    if header.note:
        warnings.warn(f"{path}: {header.note}", EventFileWarning, stacklevel=2)
    if tail:
        warnings.warn(
            f"{path}: skipped {tail} trailing bytes (a truncated last word)",
            EventFileWarning,
            stacklevel=2,
        )
    n_units = payload // unit
    decoder = {"evt2": evt2.Evt2Decoder, "evt3": evt3.Evt3Decoder, "dat": dat.DatDecoder}[fmt]()
    dtype = {"evt2": "<u4", "evt3": "<u2", "dat": dat.RECORD}[fmt]
    pool = ThreadPoolExecutor(2) if fmt == "evt2" and n_units > 400_000 else None

    def blocks() -> Iterator[tuple[np.ndarray, bool]]:
        done = 0
        with open(p, "rb") as f, pool or contextlib.nullcontext():
            f.seek(offset)
            while done < n_units:
                count = min(chunk, n_units - done)
                block = np.fromfile(f, dtype=dtype, count=count)
                if block.size != count:
                    raise EventError(f"{path}: file shrank while reading")
                ev = evt2.decode_parallel(decoder, block, pool) if pool else decoder.decode(block)
                _check_bounds(ev, info, done, decoder)
                if decoder.jumps.count > info.time_jumps:
                    _report_jumps(info, decoder.jumps, offset, unit, strict)
                done += count
                yield ev, bool(getattr(decoder, "sorted", False))

    yield from _in_order(blocks(), info)


def _in_order(
    blocks: Iterable[tuple[np.ndarray, bool]], info: EventFileInfo
) -> Iterator[np.ndarray]:
    """Sorted chunks from decoded blocks in file order (each with "known sorted"): small
    inversions inside a block and across block boundaries (up to :data:`HOLDBACK_US`) are
    re-sorted and counted in ``info.reordered``; a larger step back is an error."""
    prev: np.ndarray | None = None
    last_out = None  # time of the last event yielded
    for ev, known_sorted in blocks:
        if not known_sorted:
            t = ev["t"]
            inverted = int(np.count_nonzero(t[1:] < t[:-1])) if t.size > 1 else 0
            if inverted:
                info.reordered += inverted
                ev = ev[np.argsort(t, kind="stable")]
        if ev.size and last_out is not None and ev["t"][0] < last_out:
            raise EventError(
                f"{info.path}: events go back in time by {last_out - int(ev['t'][0])} us, more "
                f"than the reader's {HOLDBACK_US} us re-ordering window: not a time-ordered "
                "recording"
            )
        if prev is None or not prev.size:
            prev = ev
        elif not ev.size or ev["t"][0] >= prev["t"][-1]:
            last_out = int(prev["t"][-1])
            yield prev
            prev = ev
        else:
            # Small inversion across the block boundary: merge, keep the tail back.
            info.reordered += int(np.count_nonzero(ev["t"] < prev["t"][-1]))
            merged = concat_events([prev, ev])
            merged = merged[np.argsort(merged["t"], kind="stable")]
            cut = int(np.searchsorted(merged["t"], merged["t"][-1] - HOLDBACK_US))
            if cut:
                last_out = int(merged["t"][cut - 1])
                yield merged[:cut]
            prev = merged[cut:]
    if prev is not None and prev.size:
        yield prev


def _iter_aedat4(p: Path, chunk: int, width, height, name, info_out) -> Iterator[np.ndarray]:
    header = aedat4.read_header(p)
    s = aedat4.event_stream(p, header, name)
    given = _geometry(Header(), width, height)
    w, h = given or (s.width, s.height)
    info = EventFileInfo(str(p), "aedat4", w, h, {"compression": header.compression,
                                                   "stream": s.name})  # fmt: skip
    info.geometry_inferred = not (w and h)
    info.streams = header.streams
    if info_out is not None:
        info_out.append(info)
    scan = aedat4.PacketScan()

    def blocks() -> Iterator[tuple[np.ndarray, bool]]:
        parts, n = [], 0
        for ev in aedat4.iter_packets(p, header, s, scan):
            _check_bounds(ev, info, scan.packets)
            parts.append(ev)
            n += len(ev)
            if n >= chunk:
                yield concat_events(parts), False
                parts, n = [], 0
        if parts:
            yield concat_events(parts), False

    yield from _in_order(blocks(), info)
    info.units = info.count = scan.events
    if scan.truncated_at >= 0:
        info.skipped_bytes = scan.truncated_bytes
        warnings.warn(
            f"{p}: file ends inside the packet at byte {scan.truncated_at}: read "
            f"{scan.events} events from {scan.packets} packets, skipped the last "
            f"{scan.truncated_bytes} bytes",
            EventFileWarning,
            stacklevel=3,
        )


def _iter_bag(p: Path, chunk: int, width, height, topic, info_out) -> Iterator[np.ndarray]:
    bag = rosbag.BagReader(p, topic)
    given = _geometry(Header(), width, height)
    info = EventFileInfo(str(p), "rosbag", *(given or (0, 0)), {"topic": bag.stream.name,
                         "message": bag.stream.type, "ros": "2" if bag.ros2 else "1"})  # fmt: skip
    info.streams = bag.streams
    info.geometry_inferred = given is None  # until the first message says it
    if info_out is not None:
        info_out.append(info)

    def blocks() -> Iterator[tuple[np.ndarray, bool]]:
        for ev in bag.blocks(chunk):
            if info.geometry_inferred and bag.width and bag.height:
                info.width, info.height, info.geometry_inferred = bag.width, bag.height, False
            _check_bounds(ev, info, bag.stream.elements)
            yield ev, False

    yield from _in_order(blocks(), info)
    info.units = info.count = bag.stream.elements
    if bag.first_stamp_ns is not None:
        info.header["first_header_stamp_ns"] = str(bag.first_stamp_ns)


def _report_jumps(info: EventFileInfo, jumps, offset: int, unit: int, strict: bool) -> None:
    """Count new time jumps; warn at the first one (error when ``strict``)."""
    first = info.time_jumps == 0
    info.time_jumps = jumps.count
    info.first_time_jump_byte = offset + jumps.first_index * unit
    if not first:
        return
    message = (
        f"{info.path}: time jumps by {jumps.first_step_us / 1e6:+.3f} s at byte "
        f"{info.first_time_jump_byte}: not a plausible counter wrap (a damaged word?); "
        "times kept as stored"
    )
    if strict:
        raise EventError(message)
    warnings.warn(message, EventFileWarning, stacklevel=3)


def _check_bounds(ev: np.ndarray, info: EventFileInfo, first_unit: int, decoder=None) -> None:
    if not ev.size:
        return
    max_x = getattr(decoder, "max_x", None)
    if info.geometry_inferred:
        mx, my = (max_x, decoder.max_y) if max_x is not None else (ev["x"].max(), ev["y"].max())
        info.width, info.height = max(info.width, int(mx) + 1), max(info.height, int(my) + 1)
        return
    if max_x is not None and max_x < info.width and decoder.max_y < info.height:
        return
    bad = (ev["x"] >= info.width) | (ev["y"] >= info.height)
    if bad.any():
        i = int(np.argmax(bad))
        raise EventError(
            f"{info.path}: event at x={ev['x'][i]}, y={ev['y'][i]} is outside the "
            f"{info.width}x{info.height} geometry (block starting at unit {first_unit})"
        )


def read_events(
    path: str | os.PathLike,
    *,
    format: str | None = None,
    width: int | None = None,
    height: int | None = None,
    strict: bool = False,
    stream: str | None = None,
) -> tuple[np.ndarray, EventFileInfo]:
    """All events of a file, sorted by t, and what the reader found about it.

    RAW and DAT files are decoded in cache-sized blocks straight into one output array sized
    from the file (one slot per word or record; it grows for EVT 3.0 vector-heavy data). The
    returned array may be a view of a larger allocation whose unused tail was never touched
    (costs address space, not memory).
    """
    p = Path(path)
    _regular_file(p)
    if (format or detect_format(p)) in ("hdf5", "npz"):
        return _read_columnar(p, format or detect_format(p), width, height)
    info_list: list[EventFileInfo] = []
    chunks = iter_events(path, 262_144, format=format, width=width, height=height,
                         info_out=info_list, strict=strict, stream=stream)  # fmt: skip
    first = next(chunks, None)
    info = info_list[0]
    if first is None:
        return np.zeros(0, dtype=EVENT_DTYPE), info
    out = _Collector(max(info.units, len(first)))
    out.add(first)
    for ev in chunks:
        out.add(ev)
    return out.events(), info


class _Collector:
    """Event chunks copied into one growing array (raw record copies: fast)."""

    def __init__(self, capacity: int) -> None:
        self._raw = np.empty(capacity, dtype=np.dtype((np.void, EVENT_DTYPE.itemsize)))
        self._n = 0

    def add(self, ev: np.ndarray) -> None:
        end = self._n + len(ev)
        if end > len(self._raw):
            grown = np.empty(max(end, len(self._raw) * 3 // 2), dtype=self._raw.dtype)
            grown[: self._n] = self._raw[: self._n]
            self._raw = grown
        self._raw[self._n : end] = ev.view(self._raw.dtype)
        self._n = end

    def events(self) -> np.ndarray:
        return self._raw[: self._n].view(EVENT_DTYPE)


def write_events(
    path: str | os.PathLike,
    events: np.ndarray | Iterable[np.ndarray],
    width: int,
    height: int,
    *,
    format: str | None = None,
    header: dict[str, str] | None = None,
    compression: str = "lz4",
    topic: str = "/events",
    message: str = "dvs",
    storage: str = "mcap",
) -> Path:
    """Write events (an array, or an iterable of sorted chunks) to ``path``, atomically.

    Format from ``format`` or the extension (``.raw`` = EVT 2.0 unless ``format="evt3"``).
    ``compression``: AEDAT 4 packets, ``lz4`` (DV's default), ``zstd`` or ``none``.
    ROS bags (``format="rosbag"``; a ``.bag`` path is ROS 1, anything else a ROS 2 bag folder
    in ``storage`` ``mcap`` or ``sqlite3``): ``topic``, and ``message`` one of
    :data:`.rosbag.MESSAGES` (``dvs``, ``prophesee``, ``evt3`` / ``mono`` packets).
    """
    p = Path(path)
    fmt = format or _format_from_path(p) or ("evt2" if p.suffix.lower() == ".raw" else None)
    if fmt not in FORMATS:
        raise EventError(
            f"cannot tell the output format of {path!r}; pass format= one of {FORMATS}"
        )
    if not (0 < width <= MAX_SENSOR_SIDE and 0 < height <= MAX_SENSOR_SIDE):
        raise EventError(f"impossible geometry {width}x{height}")
    chunks = [events] if isinstance(events, np.ndarray) else events

    def checked() -> Iterator[np.ndarray]:
        last = None
        for ev in chunks:
            if ev.dtype != EVENT_DTYPE:
                raise EventError(f"events must have dtype {EVENT_DTYPE}, got {ev.dtype}")
            if not ev.size:
                continue
            if np.any(ev["x"] >= width) or np.any(ev["y"] >= height):
                raise EventError(f"events fall outside the {width}x{height} geometry")
            if np.any(np.diff(ev["t"]) < 0) or (last is not None and ev["t"][0] < last):
                raise EventError("events must be sorted by t")
            if ev["t"][0] < 0:
                raise EventError("event times must be >= 0")
            last = int(ev["t"][-1])
            yield ev

    if fmt == "npz":
        write_npz_stream(p, checked(), width, height)
        return p
    if fmt == "hdf5":
        _write_hdf5(p, checked(), width, height)
        return p
    if fmt == "aedat4":
        with atomic_path(p, ".aedat4") as tmp, open(tmp, "wb") as f:
            aedat4.write(f, checked(), width, height, compression)
        return p
    if fmt == "rosbag":
        rosbag.write(p, checked(), width, height, topic=topic, message=message, storage=storage)
        return p
    with atomic_path(p) as tmp, open(tmp, "wb") as f:
        f.write(_raw_header(fmt, width, height, header).encode("ascii"))
        if fmt == "dat":
            f.write(bytes([dat.EVENT_TYPE_CD, 8]))
        last_t: int | None = None  # time of the last event written (chunks continue it)
        for ev in checked():
            if fmt == "evt2":
                if int(ev["t"][-1]) >= 1 << 34:
                    raise EventError("EVT2 times are limited to 2^34 us (4.8 h)")
                f.write(evt2.encode(ev, None if last_t is None else last_t >> 6).tobytes())
            elif fmt == "evt3":
                f.write(evt3.encode(ev, 0 if last_t is None else last_t >> 12).tobytes())
            else:
                _check_dat_times(ev, last_t)
                f.write(dat.encode(ev).tobytes())
            last_t = int(ev["t"][-1])
    return p


def _check_dat_times(ev: np.ndarray, last_t: int | None) -> None:
    """DAT stores t modulo 2^32 and a reader unwraps only plausible steps: the first time must
    be below 2^32 us and no step may exceed :data:`.dat.MAX_STEP_US`, or times would change."""
    t = ev["t"]
    if last_t is None and int(t[0]) >= 1 << 32:
        raise EventError(f"DAT cannot store a first event time of {int(t[0])} us (>= 2^32 us, "
                         "71.6 min): shift the times or use another format")  # fmt: skip
    steps = np.diff(t, prepend=t[0] if last_t is None else last_t)
    if steps.size and int(steps.max()) > dat.MAX_STEP_US:
        raise EventError(f"DAT cannot store a gap of {int(steps.max())} us between events "
                         f"(at most {dat.MAX_STEP_US} us)")  # fmt: skip


def _raw_header(fmt: str, width: int, height: int, extra: dict[str, str] | None) -> str:
    lines = []
    if fmt == "dat":
        lines += ["% Version 2", f"% Width {width}", f"% Height {height}"]
    else:
        version = "2.0" if fmt == "evt2" else "3.0"
        lines += [
            f"% evt {version}",
            f"% format EVT{version[0]};height={height};width={width}",
            f"% geometry {width}x{height}",
        ]
    lines.append("% generator evgrasp")
    for k, v in (extra or {}).items():
        if "\n" in f"{k}{v}" or not f"{k}{v}".isascii():
            raise EventError(f"header field {k!r} must be one line of ASCII")
        lines.append(f"% {k} {v}")
    if fmt != "dat":
        lines.append("% end")
    return "\n".join(lines) + "\n"


def _read_columnar(p: Path, fmt: str, width, height) -> tuple[np.ndarray, EventFileInfo]:
    """HDF5 / NPZ: all events at once (validated columns), bounds checked."""
    events, info = (_read_hdf5 if fmt == "hdf5" else _read_npz_info)(p, width, height)
    info.units = info.count = len(events)
    _check_bounds(events, info, 0)
    return events, info


def _read_npz_info(path: Path, width, height) -> tuple[np.ndarray, EventFileInfo]:
    ev, w, h = read_npz(path)
    w, h = (width, height) if width is not None and height is not None else (w, h)
    return ev, EventFileInfo(str(path), "npz", w, h)


def _h5py():
    try:
        import h5py
    except ImportError:
        raise EventError("HDF5 needs h5py: pip install 'evgrasp[hdf5]'") from None
    return h5py


def _read_hdf5(path: Path, width, height) -> tuple[np.ndarray, EventFileInfo]:
    h5py = _h5py()
    try:
        with h5py.File(path, "r") as f:
            missing = [c for c in ("t", "x", "y", "p") if c not in f]
            if missing:
                raise EventError(f"{path}: not an evgrasp HDF5 file (missing {', '.join(missing)})")
            if not all(isinstance(f[c], h5py.Dataset) for c in ("t", "x", "y", "p")):
                raise EventError(f"{path}: t, x, y, p must be datasets")
            ev = events_from_columns(str(path), {c: f[c][...] for c in ("t", "x", "y", "p")})
            w, h = (_int_attr(path, f, k, v) for k, v in (("width", width), ("height", height)))
    except EventError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise EventError(f"{path}: not a readable HDF5 file ({exc})") from None
    if not (0 < w <= MAX_SENSOR_SIDE and 0 < h <= MAX_SENSOR_SIDE):
        raise EventError(f"{path}: impossible or missing geometry {w}x{h}")
    return ev, EventFileInfo(str(path), "hdf5", w, h)


def _int_attr(path: Path, f, key: str, override) -> int:
    if override is not None:
        return int(override)
    value = np.asarray(f.attrs.get(key, 0))
    if value.shape != () or value.dtype.kind not in "iu":
        raise EventError(f"{path}: attribute {key} must be an integer, got {value!r}")
    return int(value)


def _write_hdf5(path: Path, chunks: Iterator[np.ndarray], width: int, height: int) -> None:
    h5py = _h5py()
    with atomic_path(path, ".h5") as tmp, h5py.File(tmp, "w") as f:
        ds = {
            c: f.create_dataset(c, shape=(0,), maxshape=(None,), dtype=EVENT_DTYPE[c], chunks=True)
            for c in ("t", "x", "y", "p")
        }
        f.attrs["width"], f.attrs["height"] = width, height
        f.attrs["format"] = "evgrasp-events-1"
        n = 0
        for ev in chunks:
            for c, d in ds.items():
                d.resize((n + len(ev),))
                d[n:] = ev[c]
            n += len(ev)
