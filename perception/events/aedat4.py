"""iniVation AEDAT 4.0 (DV, dv-processing): read the event stream, write event files.

Layout (from iniVation's published format description; checked against files that
dv-processing 2.1 writes): the line ``#!AER-DAT4.0\\r\\n``; an ``IOHeader`` flatbuffer with a
32-bit size prefix (compression: 0 none, 1 LZ4, 2 LZ4 high, 3 Zstd, 4 Zstd high; the byte
position of the packet index, ``-1`` when the file was not closed; an XML ``infoNode``
naming each stream's id, type identifier (``EVTS`` events, ``FRME`` frames, ``IMUS``,
``TRIG``, ...) and, for events, ``sizeX`` / ``sizeY``); then packets: int32 stream id, int32
byte size, and that many bytes of a size-prefixed flatbuffer (compressed as the header says)
whose root table holds a vector of elements. An event is a 16-byte struct: int64 timestamp
[us] (Unix time as DV records it), int16 x, int16 y, bool polarity (True = ON), 3 padding
bytes. The packet index (``FileDataTable``) ends the file.

Only one event stream is decoded (the first, or the one named); other streams are counted
and skipped (:attr:`~.io.EventFileInfo.streams`, :class:`~.types.StreamInfo`). A file that
ends inside a packet yields what came before, with a warning saying how much was read; a
packet that does not decompress or parse is an error naming its byte offset.
"""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.types import EVENT_DTYPE, StreamInfo

MAGIC = b"#!AER-DAT4.0\r\n"
COMPRESSIONS = {0: "none", 1: "lz4", 2: "lz4", 3: "zstd", 4: "zstd"}
_COMPRESSION_CODES = {"none": 0, "lz4": 1, "zstd": 3}
DV_EVENT = np.dtype([("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("on", "?"), ("_", "V3")])
"""One AEDAT 4 event struct (16 bytes)."""
PACKET_EVENTS = 16_384
"""Events per packet the writer makes (DV's own packets hold a few thousand)."""


@dataclass
class Aedat4Header:
    """What the IOHeader says, and where the packets start and end [bytes]."""

    compression: str
    data_table_position: int
    streams: list[StreamInfo] = field(default_factory=list)
    packets_start: int = 0


# -- flatbuffers: the few reads and fixed layouts these tables need ----------------------
class _Table:
    """A flatbuffer table at ``pos`` of ``buf`` (bounds-checked reads raise EventError)."""

    def __init__(self, buf: memoryview, pos: int) -> None:
        self.buf, self.pos = buf, pos
        self.vt = pos - self._i32(pos)
        self.vt_size = self._u16(self.vt)

    def _u16(self, at: int) -> int:
        return struct.unpack_from("<H", self.buf, at)[0]

    def _i32(self, at: int) -> int:
        return struct.unpack_from("<i", self.buf, at)[0]

    def _u32(self, at: int) -> int:
        return struct.unpack_from("<I", self.buf, at)[0]

    def field(self, i: int) -> int | None:
        """Byte position of field ``i``, or None when absent."""
        slot = 4 + 2 * i
        if slot + 2 > self.vt_size:
            return None
        off = self._u16(self.vt + slot)
        return self.pos + off if off else None

    def scalar(self, i: int, fmt: str, default):
        at = self.field(i)
        return default if at is None else struct.unpack_from(fmt, self.buf, at)[0]

    def vector(self, i: int) -> tuple[int, int]:
        """(position of the first element, length) of vector field ``i`` ((0, 0) absent)."""
        at = self.field(i)
        if at is None:
            return 0, 0
        vec = at + self._u32(at)
        return vec + 4, self._u32(vec)

    def string(self, i: int) -> str:
        start, n = self.vector(i)
        return bytes(self.buf[start : start + n]).decode("utf-8", errors="replace")


def _root(buf: memoryview) -> _Table:
    """Root table of a size-prefixed flatbuffer."""
    return _Table(buf, 4 + struct.unpack_from("<I", buf, 4)[0])


def _size_prefixed(content: bytes) -> bytes:
    return struct.pack("<I", len(content)) + content


def _event_packet(ev: np.ndarray) -> bytes:
    """Size-prefixed EventPacket flatbuffer ("EVTS"), the layout dv-processing writes."""
    dv = np.zeros(len(ev), dtype=DV_EVENT)
    dv["t"], dv["x"], dv["y"], dv["on"] = ev["t"], ev["x"], ev["y"], ev["p"] == 1
    head = struct.pack("<I4s2x3H", 16, b"EVTS", 6, 8, 4)  # root, id, vtable (6, 8, field 4)
    head += struct.pack("<iII", 6, 4, len(ev))  # table: soffset, uoffset -> vector, length
    return _size_prefixed(head + dv.tobytes())


def _io_header(compression: int, data_table_position: int, info_node: str) -> bytes:
    """Size-prefixed IOHeader flatbuffer ("IOHE"); int64 fields 8-byte aligned in the file."""
    text = info_node.encode("utf-8")
    body = struct.pack("<I4s5H2x", 20, b"IOHE", 10, 20, 4, 8, 16)  # vtable at 8, table at 20
    body += struct.pack("<iiqI", 12, compression, data_table_position, 4)
    body += struct.pack("<I", len(text)) + text + b"\0"
    return _size_prefixed(body + b"\0" * (-len(body) % 4))


def _data_table(entries: list[tuple[int, int, int, int, int]]) -> bytes:
    """Size-prefixed FileDataTable ("FTAB"): per packet (byte offset of its data, size,
    elements, first and last timestamp); stream id 0."""
    n = len(entries)
    out = bytearray(struct.pack("<I4s3H2x", 16, b"FTAB", 6, 8, 4))  # root table at 16
    out += struct.pack("<iI", 8, 4)  # soffset (vtable at 8), uoffset -> vector at 24
    vec = len(out)
    out += struct.pack("<I", n) + b"\0" * (4 * n)
    vt = len(out)
    out += struct.pack("<7H", 14, 44, 12, 4, 20, 28, 36)
    first = len(out) + (-len(out) % 8)  # int64 fields (at +12) 8-aligned with the prefix
    out += b"\0" * (first - len(out))
    for k, (offset, size, count, t0, t1) in enumerate(entries):
        pos = len(out)
        struct.pack_into("<I", out, vec + 4 + 4 * k, pos - (vec + 4 + 4 * k))
        out += struct.pack("<iiiqqqq4x", pos - vt, 0, size, offset, count, t0, t1)
    return _size_prefixed(bytes(out))


def info_node(width: int, height: int, compression: str) -> str:
    """The XML info node of a file with one event stream (id 0, named ``events``)."""
    attrs = [("compression", "string", compression.upper()),
             ("originalModuleName", "string", "evgrasp"),
             ("originalOutputName", "string", "events"),
             ("typeDescription", "string", "Array of events (polarity ON/OFF)."),
             ("typeIdentifier", "string", "EVTS")]  # fmt: skip
    lines = ['<dv version="2.0">', '    <node name="outInfo" path="/outInfo/">',
             '        <node name="0" path="/outInfo/0/">']  # fmt: skip
    lines += [f'            <attr key="{k}" type="{t}">{v}</attr>' for k, t, v in attrs]
    lines += ['            <node name="info" path="/outInfo/0/info/">',
              f'                <attr key="sizeX" type="int">{width}</attr>',
              f'                <attr key="sizeY" type="int">{height}</attr>',
              '                <attr key="source" type="string">evgrasp</attr>',
              "            </node>", "        </node>", "    </node>", "</dv>"]  # fmt: skip
    return "\n".join(lines) + "\n"


# -- compression -----------------------------------------------------------------------
def _codec(name: str):
    """(compress, decompress) for a compression name; missing packages named."""
    if name == "none":
        return (lambda b: b), (lambda b: b)
    try:
        if name == "lz4":
            import lz4.frame as lz4f

            return lz4f.compress, lz4f.decompress
        import zstandard

        return zstandard.ZstdCompressor().compress, _zstd_decompress(zstandard)
    except ImportError:
        package = "lz4" if name == "lz4" else "zstandard"
        raise EventError(
            f"AEDAT 4 with {name.upper()} compression needs {package}: "
            "pip install 'evgrasp[aedat4]'"
        ) from None


def _zstd_decompress(zstandard):
    def decompress(data: bytes) -> bytes:
        # DV's frames do not always record their content size: stream-decode them.
        return zstandard.ZstdDecompressor().decompressobj().decompress(data)

    return decompress


# -- reading ---------------------------------------------------------------------------
def read_header(path: Path) -> Aedat4Header:
    """Parse the IOHeader and the streams of its info node."""
    with open(path, "rb") as f:
        magic = f.read(len(MAGIC))
        if magic != MAGIC:
            raise EventError(f"{path}: not an AEDAT 4.0 file (starts {magic[:14]!r})")
        prefix = f.read(4)
        if len(prefix) < 4:
            raise EventError(f"{path}: AEDAT 4 file ends inside its header")
        (size,) = struct.unpack("<I", prefix)
        if size > 16 << 20:
            raise EventError(f"{path}: AEDAT 4 header claims {size} bytes (damaged file)")
        body = f.read(size)
        if len(body) < size:
            raise EventError(f"{path}: AEDAT 4 file ends inside its header")
    try:
        t = _root(memoryview(prefix + body))
        code = t.scalar(0, "<i", 0)
        position = t.scalar(1, "<q", -1)
        xml = t.string(2)
    except struct.error:
        raise EventError(f"{path}: damaged AEDAT 4 header (offsets out of range)") from None
    if code not in COMPRESSIONS:
        raise EventError(f"{path}: unknown AEDAT 4 compression {code}")
    header = Aedat4Header(COMPRESSIONS[code], position, _streams(path, xml))
    header.packets_start = len(MAGIC) + 4 + size
    return header


def _streams(path: Path, xml: str) -> list[StreamInfo]:
    try:
        root = ET.fromstring(xml.rstrip("\0"))
    except ET.ParseError as exc:
        raise EventError(f"{path}: AEDAT 4 info node is not valid XML ({exc})") from None
    out = []
    for node in root.iter("node"):
        if not node.get("name", "").isdigit():
            continue
        attrs = {a.get("key"): (a.text or "") for a in node.findall("attr")}
        info = {a.get("key"): (a.text or "") for a in node.findall("node/attr")}
        if "typeIdentifier" not in attrs:
            continue
        s = StreamInfo(int(node.get("name")), attrs.get("originalOutputName", node.get("name")),
                   attrs["typeIdentifier"])  # fmt: skip
        try:
            s.width, s.height = int(info.get("sizeX", 0)), int(info.get("sizeY", 0))
        except ValueError:
            raise EventError(f"{path}: stream {s.id} has a non-integer sizeX / sizeY") from None
        out.append(s)
    return out


def event_stream(path: Path, header: Aedat4Header, name: str | None) -> StreamInfo:
    """The event stream to decode: the named one (by name or id), else the first."""
    events = [s for s in header.streams if s.type == "EVTS"]
    if name is not None:
        events = [s for s in events if name in (s.name, str(s.id))]
        if not events:
            known = ", ".join(f"{s.name} (id {s.id}, {s.type})" for s in header.streams)
            raise EventError(f"{path}: no event stream {name!r}; streams: {known or 'none'}")
    if not events:
        raise EventError(f"{path}: no event stream (EVTS) in this AEDAT 4 file")
    return events[0]


@dataclass
class PacketScan:
    """Where reading stopped and why (for the reader's warnings)."""

    events: int = 0
    packets: int = 0
    truncated_at: int = -1
    truncated_bytes: int = 0


def iter_packets(path: Path, header: Aedat4Header, stream: StreamInfo,
                 scan: PacketScan) -> Iterator[np.ndarray]:  # fmt: skip
    """Event arrays of ``stream``, one per packet, in file order (other streams counted)."""
    _, decompress = _codec(header.compression)
    by_id = {s.id: s for s in header.streams}
    size = path.stat().st_size
    end = header.data_table_position if 0 < header.data_table_position <= size else size
    with open(path, "rb") as f:
        pos = header.packets_start
        f.seek(pos)
        while pos < end:
            head = f.read(8)
            if len(head) < 8 or pos + 8 > end:
                scan.truncated_at, scan.truncated_bytes = pos, end - pos
                return
            sid, n = struct.unpack("<ii", head)
            if n < 0 or sid not in by_id:
                raise EventError(f"{path}: damaged AEDAT 4 packet header at byte {pos} "
                                 f"(stream {sid}, size {n})")  # fmt: skip
            if pos + 8 + n > end:
                scan.truncated_at, scan.truncated_bytes = pos, end - pos
                return
            s = by_id[sid]
            s.packets += 1
            if sid != stream.id:
                f.seek(n, 1)
                pos += 8 + n
                continue
            data = f.read(n)
            ev = _decode_packet(path, pos, data, decompress)
            s.elements += len(ev)
            scan.packets += 1
            scan.events += len(ev)
            pos += 8 + n
            yield ev


def _decode_packet(path: Path, pos: int, data: bytes, decompress) -> np.ndarray:
    try:
        raw = memoryview(decompress(data))
        start, n = _root(raw).vector(0)
        if start + 16 * n > len(raw):
            raise struct.error("vector past the end")
    except EventError:
        raise
    except Exception as exc:  # any codec or layout failure: a damaged packet
        raise EventError(f"{path}: AEDAT 4 packet at byte {pos} does not decode ({exc})") from None
    dv = np.frombuffer(raw, dtype=DV_EVENT, count=n, offset=start)
    if n and (dv["x"].min() < 0 or dv["y"].min() < 0):
        raise EventError(f"{path}: AEDAT 4 packet at byte {pos} has negative coordinates")
    if n and dv["t"].min() < 0:
        raise EventError(f"{path}: AEDAT 4 packet at byte {pos} has negative timestamps")
    ev = np.empty(n, dtype=EVENT_DTYPE)
    ev["t"], ev["x"], ev["y"], ev["p"] = dv["t"], dv["x"], dv["y"], dv["on"]
    return ev


# -- writing ---------------------------------------------------------------------------
def write(f, chunks: Iterator[np.ndarray], width: int, height: int, compression: str) -> int:
    """Write an AEDAT 4 file with one event stream to the open binary file ``f``; returns the
    number of events. The header is rewritten at the end with the packet index position."""
    if compression not in _COMPRESSION_CODES:
        raise EventError(f"AEDAT 4 compression must be one of {', '.join(_COMPRESSION_CODES)}")
    compress, _ = _codec(compression)
    code = _COMPRESSION_CODES[compression]
    node = info_node(width, height, compression)
    f.write(MAGIC + _io_header(code, -1, node))
    entries, total = [], 0
    for ev in chunks:
        for i in range(0, len(ev), PACKET_EVENTS):
            part = ev[i : i + PACKET_EVENTS]
            data = compress(_event_packet(part))
            offset = f.tell() + 8
            f.write(struct.pack("<ii", 0, len(data)) + data)
            entries.append((offset, len(data), len(part), int(part["t"][0]), int(part["t"][-1])))
            total += len(part)
    table_position = f.tell()
    f.write(compress(_data_table(entries)))
    f.seek(len(MAGIC))
    f.write(_io_header(code, table_position, node))  # same size: only the position changed
    return total
