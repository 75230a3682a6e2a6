"""Events in ROS bags (ROS 1 ``.bag``, ROS 2 sqlite3 and MCAP), through ``rosbags``: no ROS
install (``pip install 'evgrasp[ros]'``). The message definitions are registered from the
text below.

Message types and how their times map to evgrasp's t [us]:

* ``dvs_msgs/EventArray`` (rpg_dvs_ros, also the ROS 2 port) and
  ``prophesee_event_msgs/EventArray`` (Prophesee's ROS driver): a header, ``height``,
  ``width`` and events of ``x``, ``y``, ``ts`` (ROS time), ``polarity``. t = the event's
  ``ts`` in [us] (sec * 10^6 + nanosec // 1000: sub-microsecond parts are dropped; our own
  files have none).
* ``event_camera_msgs/EventPacket`` (ros-event-camera): ``encoding`` ``evt3`` (or ``evt2``)
  carries raw Prophesee words, decoded as one continuous stream across the messages, so t is
  the sensor's own time in [us], as in a RAW file of the same recording; ``mono`` carries
  one little-endian uint64 per event (bits 0-31 time offset [ns] from ``time_base``, 32-47
  x, 48-62 y, 63 polarity): t = (time_base + offset) // 1000. The first message's header
  stamp is reported (``first_header_stamp_ns``) for mapping t to ROS time.

The event arrays are decoded and encoded with numpy from their serialized layouts (ROS 1:
packed; ROS 2 CDR: aligned); a test checks both against rosbags' own (de)serializer. A
packet message goes through rosbags (its payload is one byte array).
"""

from __future__ import annotations

import functools
import os
import shutil
import struct
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.types import EVENT_DTYPE, StreamInfo

DVS = "dvs_msgs/msg/EventArray"
PROPHESEE = "prophesee_event_msgs/msg/EventArray"
PACKET = "event_camera_msgs/msg/EventPacket"
ARRAY_TYPES = (DVS, PROPHESEE)
EVENT_TYPES = (DVS, PROPHESEE, PACKET)
MESSAGES = {"dvs": DVS, "prophesee": PROPHESEE, "evt3": PACKET, "mono": PACKET}
"""``write(message=...)`` choices: the message type (and the packet encoding)."""
STORAGES = ("mcap", "sqlite3")
PACKET_EVENTS = 16_384
"""Events per message the writer makes."""
_MONO_SPAN_NS = (1 << 32) - 1


def _definitions(ros2: bool) -> dict[str, str]:
    time, header = ("builtin_interfaces/Time", "std_msgs/Header") if ros2 else ("time", "Header")
    event = f"uint16 x\nuint16 y\n{time} ts\nbool polarity\n"
    out = {}
    for pkg in ("dvs_msgs", "prophesee_event_msgs"):
        out[f"{pkg}/msg/Event"] = event
        out[f"{pkg}/msg/EventArray"] = (
            f"{header} header\nuint32 height\nuint32 width\n{pkg}/Event[] events\n"
        )
    out[PACKET] = (
        f"{header} header\nuint32 height\nuint32 width\nuint64 seq\nuint64 time_base\n"
        "string encoding\nbool is_bigendian\nuint8[] events\n"
    )
    return out


def _rosbags():
    try:
        import rosbags  # noqa: F401
    except ImportError:
        raise EventError("ROS bags need rosbags: pip install 'evgrasp[ros]'") from None


@functools.cache
def typestore(ros2: bool):
    """A rosbags typestore (ROS 2 Humble / ROS 1 Noetic) with the event messages registered."""
    _rosbags()
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE if ros2 else Stores.ROS1_NOETIC)
    types: dict = {}
    for name, text in _definitions(ros2).items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def is_bag(path: Path) -> bool:
    """A ROS 1 bag, a ROS 2 bag folder, or one ROS 2 storage file (``.mcap``, ``.db3``)."""
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix.lower() in (".bag", ".mcap", ".db3")


# -- event arrays: serialized layouts ---------------------------------------------------
ROS1_EVENT = np.dtype([("x", "<u2"), ("y", "<u2"), ("sec", "<u4"), ("nsec", "<u4"), ("p", "u1")])
"""A ROS 1 event (packed, 13 bytes)."""
CDR_EVENT = np.dtype([("x", "<u2"), ("y", "<u2"), ("_a", "V2"), ("sec", "<i4"), ("nsec", "<u4"),
                      ("p", "u1"), ("_b", "V1")])  # fmt: skip
_WIDE_EVENT = np.dtype([("x", "<u2"), ("y", "<u2"), ("sec", "<i8"), ("nsec", "<i8"), ("p", "u1")])
"""A CDR event after the first of an array: the array starts 4-aligned, so the first event
(x, y, sec, nsec, p) is 13 bytes plus 1 of padding and every later one starts 2 bytes past a
multiple of 4 and needs 2 bytes of padding before its int32 ``sec``."""


def _events_from(rec: np.ndarray, where: str) -> np.ndarray:
    if rec.size and (int(rec["nsec"].max()) >= 1_000_000_000 or int(rec["sec"].min()) < 0):
        raise EventError(f"{where}: event times out of range (sec < 0 or nanosec >= 1e9)")
    ev = np.empty(rec.size, dtype=EVENT_DTYPE)
    ev["t"] = rec["sec"].astype(np.int64) * 1_000_000 + rec["nsec"] // 1000
    ev["x"], ev["y"], ev["p"] = rec["x"], rec["y"], rec["p"] != 0
    return ev


def decode_array(raw: bytes, ros2: bool, where: str) -> tuple[np.ndarray, int, int]:
    """(events, width, height) of a serialized dvs / prophesee EventArray."""
    buf = memoryview(raw)
    try:
        if ros2:
            if bytes(buf[:2]) != b"\x00\x01":
                raise EventError(f"{where}: CDR data is not little-endian (unsupported)")
            n_id = struct.unpack_from("<I", buf, 12)[0]
            o = 4 + _align(12 + n_id, 4)
            height, width, count = struct.unpack_from("<III", buf, o)
            o += 12
            need = o + (14 + 16 * (count - 1) - 1 if count else 0)
            if need > len(buf):
                raise EventError(f"{where}: message ends inside its {count} events")
            rec = np.zeros(count, dtype=_WIDE_EVENT)
            if count:
                x, y, sec, nsec, p = struct.unpack_from("<HHiIB", buf, o)
                rec[0] = (x, y, sec, nsec, p)
                rest = bytes(buf[o + 14 :]) + b"\0"  # the last event has no trailing pad
                tail = np.frombuffer(rest, dtype=CDR_EVENT, count=count - 1)
                for c in ("x", "y", "sec", "nsec", "p"):
                    rec[c][1:] = tail[c]
        else:
            n_id = struct.unpack_from("<I", buf, 12)[0]
            o = 16 + n_id
            height, width, count = struct.unpack_from("<III", buf, o)
            o += 12
            if o + 13 * count > len(buf):
                raise EventError(f"{where}: message ends inside its {count} events")
            rec = np.frombuffer(buf, dtype=ROS1_EVENT, count=count, offset=o)
    except struct.error:
        raise EventError(f"{where}: message too short for an EventArray") from None
    return _events_from(rec, where), int(width), int(height)


def encode_array(ev: np.ndarray, width: int, height: int, seq: int, ros2: bool) -> bytes:
    """A serialized dvs / prophesee EventArray of ``ev`` (header stamp: the first event)."""
    sec = ev["t"] // 1_000_000
    nsec = (ev["t"] % 1_000_000) * 1000
    frame = b"event_camera"
    if not ros2:
        head = struct.pack("<III", seq, int(sec[0]), int(nsec[0]))
        head += struct.pack("<I", len(frame)) + frame + struct.pack("<III", height, width, len(ev))
        rec = np.empty(len(ev), dtype=ROS1_EVENT)
        rec["x"], rec["y"], rec["sec"], rec["nsec"], rec["p"] = ev["x"], ev["y"], sec, nsec, ev["p"]
        return head + rec.tobytes()
    head = b"\x00\x01\x00\x00" + struct.pack("<iII", int(sec[0]), int(nsec[0]), len(frame) + 1)
    head += frame + b"\0"
    head += b"\0" * (-(len(head) - 4) % 4)
    head += struct.pack("<III", height, width, len(ev))
    first = struct.pack("<HHiIBx", int(ev["x"][0]), int(ev["y"][0]), int(sec[0]), int(nsec[0]),
                        int(ev["p"][0]))  # fmt: skip
    rec = np.zeros(len(ev) - 1, dtype=CDR_EVENT)
    rec["x"], rec["y"], rec["sec"], rec["nsec"] = ev["x"][1:], ev["y"][1:], sec[1:], nsec[1:]
    rec["p"] = ev["p"][1:]
    return (head + first + rec.tobytes())[:-1]  # no padding after the last event


def _align(n: int, k: int) -> int:
    return n + (-n % k)


# -- packets -----------------------------------------------------------------------------
class _PacketDecoder:
    """EventPacket payloads of one topic, decoded in order (EVT state spans messages)."""

    def __init__(self, where: str) -> None:
        self.where, self.evt = where, None

    def decode(self, encoding: str, payload: np.ndarray, time_base: int) -> np.ndarray:
        from evgrasp.perception.events import evt2, evt3

        if encoding in ("evt3", "evt2"):
            size = 2 if encoding == "evt3" else 4
            if payload.size % size:
                raise EventError(f"{self.where}: {encoding} payload of {payload.size} bytes")
            if self.evt is None:
                self.evt = (evt3.Evt3Decoder if encoding == "evt3" else evt2.Evt2Decoder)()
            return self.evt.decode(payload.view("<u2" if size == 2 else "<u4"))
        if encoding == "mono":
            if payload.size % 8:
                raise EventError(f"{self.where}: mono payload of {payload.size} bytes")
            w = payload.view("<u8")
            ev = np.empty(w.size, dtype=EVENT_DTYPE)
            ev["t"] = (int(time_base) + (w & 0xFFFFFFFF).astype(np.int64)) // 1000
            ev["x"] = (w >> 32) & 0xFFFF
            ev["y"] = (w >> 48) & 0x7FFF
            ev["p"] = w >> 63
            return ev
        raise EventError(f"{self.where}: packet encoding {encoding!r} (evgrasp reads evt3, "
                         "evt2 and mono)")  # fmt: skip


def _packet_message(store, ev: np.ndarray, width: int, height: int, seq: int, encoding: str,
                    ros2: bool, prev_high: int | None):  # fmt: skip
    from evgrasp.perception.events import evt3

    t0 = int(ev["t"][0])
    time_base = t0 * 1000  # [ns]
    if encoding == "evt3":
        payload = evt3.encode(ev, 0 if prev_high is None else prev_high).view(np.uint8)
    else:
        w = ((ev["t"] - t0) * 1000).astype(np.uint64)
        w |= ev["x"].astype(np.uint64) << np.uint64(32)
        w |= (ev["y"].astype(np.uint64) & np.uint64(0x7FFF)) << np.uint64(48)
        w |= ev["p"].astype(np.uint64) << np.uint64(63)
        payload = w.view(np.uint8)
    Time = store.types["builtin_interfaces/msg/Time"]
    Header = store.types["std_msgs/msg/Header"]
    stamp = Time(sec=t0 // 1_000_000, nanosec=(t0 % 1_000_000) * 1000)
    header = (Header(stamp=stamp, frame_id="event_camera") if ros2
              else Header(seq=seq, stamp=stamp, frame_id="event_camera"))  # fmt: skip
    msg = store.types[PACKET](header=header, height=height, width=width, seq=seq,
                              time_base=time_base, encoding=encoding, is_bigendian=False,
                              events=np.ascontiguousarray(payload))  # fmt: skip
    return store.serialize_cdr(msg, PACKET) if ros2 else store.serialize_ros1(msg, PACKET)


# -- reading ---------------------------------------------------------------------------
class BagReader:
    """The event topics of a bag, and the messages of one of them decoded into events."""

    def __init__(self, path: Path, topic: str | None) -> None:
        _rosbags()
        from rosbags.highlevel import AnyReader

        self.path = path
        try:
            self._reader = AnyReader([path])
            self._reader.open()
        except Exception as exc:  # rosbags raises its own types for every kind of damage
            raise EventError(f"{path}: not a readable ROS bag ({exc})") from None
        self.ros2 = bool(self._reader.is2)
        self.streams = [StreamInfo(i, c.topic, c.msgtype, packets=int(c.msgcount or 0))
                        for i, c in enumerate(self._reader.connections)]  # fmt: skip
        events = [s for s in self.streams if s.type in EVENT_TYPES]
        if topic is not None:
            events = [s for s in events if s.name == topic]
        if not events:
            self.close()
            have = ", ".join(f"{s.name} ({s.type})" for s in self.streams) or "none"
            want = f"event topic {topic!r}" if topic else "event topic"
            raise EventError(f"{path}: no {want} ({', '.join(EVENT_TYPES)}); topics: {have}")
        self.stream = events[0]
        self.first_stamp_ns: int | None = None
        self.width = self.height = 0

    def close(self) -> None:
        self._reader.close()

    def blocks(self, chunk: int) -> Iterator[np.ndarray]:
        """Event arrays of about ``chunk`` events, in message order."""
        from evgrasp.perception.events.types import concat_events

        store = typestore(self.ros2) if self.stream.type == PACKET else None
        connection = self._reader.connections[self.stream.id]
        packets = _PacketDecoder(f"{self.path}: {self.stream.name}")
        parts, n = [], 0
        try:
            messages = self._reader.messages(connections=[connection])
            for k, (_, _, raw) in enumerate(_guarded(messages, self.path)):
                where = f"{self.path}: {self.stream.name} message {k}"
                if store is None:
                    ev, w, h = decode_array(raw, self.ros2, where)
                else:
                    ev, w, h = self._packet(store, packets, raw, where)
                self.width, self.height = max(self.width, w), max(self.height, h)
                self.stream.elements += len(ev)
                parts.append(ev)
                n += len(ev)
                if n >= chunk:
                    yield concat_events(parts)
                    parts, n = [], 0
        finally:
            self.close()
        if parts:
            yield concat_events(parts)

    def _packet(self, store, packets: _PacketDecoder, raw, where: str):
        try:
            m = (store.deserialize_cdr if self.ros2 else store.deserialize_ros1)(raw, PACKET)
        except Exception as exc:  # rosbags' deserializer: damaged bytes
            raise EventError(f"{where}: not a valid EventPacket ({exc})") from None
        if self.first_stamp_ns is None:
            self.first_stamp_ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        ev = packets.decode(m.encoding, np.asarray(m.events, dtype=np.uint8), m.time_base)
        return ev, int(m.width), int(m.height)


def _guarded(messages, path: Path):
    """rosbags' message iterator, its failures (a damaged bag) as EventError."""
    it = iter(messages)
    while True:
        try:
            item = next(it)
        except StopIteration:
            return
        except Exception as exc:
            raise EventError(f"{path}: damaged ROS bag ({type(exc).__name__}: {exc})") from None
        yield item


# -- writing ---------------------------------------------------------------------------
def write(path: Path, chunks: Iterator[np.ndarray], width: int, height: int, *,
          topic: str = "/events", message: str = "dvs", storage: str = "mcap") -> int:  # fmt: skip
    """Write a bag of event messages; returns the number of events.

    ``path`` ending in ``.bag``: a ROS 1 bag (written to a temporary file, then renamed).
    Otherwise a ROS 2 bag folder with ``storage`` ``mcap`` or ``sqlite3`` (written beside,
    then renamed; an existing ``path`` is refused rather than replaced).
    """
    if message not in MESSAGES:
        raise EventError(f"ROS message must be one of {', '.join(MESSAGES)}, got {message!r}")
    if storage not in STORAGES:
        raise EventError(f"ROS 2 storage must be one of {', '.join(STORAGES)}, got {storage!r}")
    ros2 = path.suffix.lower() != ".bag"
    if path.suffix.lower() in (".mcap", ".db3"):
        raise EventError(f"{path}: a ROS 2 bag is a folder: give a folder name, and the storage "
                         "(mcap or sqlite3) separately")  # fmt: skip
    if ros2 and path.exists():
        raise EventError(f"{path} exists: a ROS 2 bag is a folder, remove it first")
    store = typestore(ros2)
    msgtype = MESSAGES[message]
    parent = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    tmp = parent / path.name
    try:
        total = _write_messages(tmp, chunks, store, ros2, msgtype, message, width, height,
                                topic, storage)  # fmt: skip
        os.replace(tmp, path)
    finally:
        shutil.rmtree(parent, ignore_errors=True)
    return total


def _write_messages(tmp: Path, chunks, store, ros2: bool, msgtype: str, message: str,
                    width: int, height: int, topic: str, storage: str) -> int:  # fmt: skip
    if ros2:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(tmp, version=8, storage_plugin=plugin)
    else:
        from rosbags.rosbag1 import Writer

        writer = Writer(tmp)
    total, seq, prev_high = 0, 0, None
    with writer:
        conn = writer.add_connection(topic, msgtype, typestore=store)
        for ev in chunks:
            for part in _messages(ev, message):
                if msgtype == PACKET:
                    raw = _packet_message(store, part, width, height, seq, message, ros2,
                                          prev_high)  # fmt: skip
                    prev_high = int(part["t"][-1]) >> 12
                else:
                    raw = encode_array(part, width, height, seq, ros2)
                writer.write(conn, int(part["t"][0]) * 1000, raw)
                total, seq = total + len(part), seq + 1
    return total


def _messages(ev: np.ndarray, message: str) -> Iterator[np.ndarray]:
    """Split a chunk into messages (mono: also so that no offset exceeds 32 bits of ns)."""
    i = 0
    while i < len(ev):
        j = min(i + PACKET_EVENTS, len(ev))
        if message == "mono":
            limit = int(ev["t"][i]) + _MONO_SPAN_NS // 1000
            j = min(j, int(np.searchsorted(ev["t"], limit, side="right")))
        yield ev[i:j]
        i = j
