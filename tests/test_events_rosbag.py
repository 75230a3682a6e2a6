"""ROS bags: bags that rosbags writes from message objects (as a ROS node's recorder would)
decode exactly in all three storages; our numpy (de)serializers agree with rosbags' own;
topics are listed and chosen; damage gives an EventError, never a crash."""

from __future__ import annotations

import struct
import warnings
from pathlib import Path

import numpy as np
import pytest

from evgrasp.perception.events import EventError, evt3, rosbag
from evgrasp.perception.events.io import EventFileWarning, detect_format, read_events, write_events
from evgrasp.perception.events.types import make_events

from helpers import damage_outcomes

pytest.importorskip("rosbags")
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer

T0 = 1_650_000_000_000_000  # ROS time of the recording [us]


def _events(rng, n=5_000, t0=T0, span=3_000_000):
    return make_events(t0 + np.sort(rng.integers(0, span, n)), rng.integers(0, 640, n),
                       rng.integers(0, 480, n), rng.integers(0, 2, n))  # fmt: skip


def _array_message(store, msgtype: str, ev: np.ndarray, ros2: bool, frame_id: str):
    """A dvs / prophesee EventArray built from rosbags' message classes, one object per
    event, as a driver fills it."""
    pkg = msgtype.split("/")[0]
    Time = store.types["builtin_interfaces/msg/Time"]
    Event = store.types[f"{pkg}/msg/Event"]
    events = [Event(x=int(x), y=int(y), ts=Time(sec=int(t) // 10**6, nanosec=int(t) % 10**6 * 1000),
                    polarity=bool(p)) for t, x, y, p in ev]  # fmt: skip
    stamp = events[0].ts if events else Time(sec=0, nanosec=0)
    Header = store.types["std_msgs/msg/Header"]
    header = (
        Header(stamp=stamp, frame_id=frame_id)
        if ros2
        else Header(seq=3, stamp=stamp, frame_id=frame_id)
    )
    return store.types[msgtype](header=header, height=480, width=640, events=events)


def _packet_message(store, payload: bytes, encoding: str, time_base: int, seq: int, ros2: bool):
    Time = store.types["builtin_interfaces/msg/Time"]
    Header = store.types["std_msgs/msg/Header"]
    stamp = Time(sec=1_650_000_000, nanosec=seq)
    header = (
        Header(stamp=stamp, frame_id="cam")
        if ros2
        else Header(seq=seq, stamp=stamp, frame_id="cam")
    )
    return store.types[rosbag.PACKET](header=header, height=480, width=640, seq=seq,
                                      time_base=time_base, encoding=encoding, is_bigendian=False,
                                      events=np.frombuffer(payload, np.uint8).copy())  # fmt: skip


def _mono_payload(ev: np.ndarray, time_base_ns: int) -> bytes:
    """The ``mono`` packing, event by event with struct (independent of evgrasp's numpy)."""
    out = b""
    for t, x, y, p in ev:
        word = (int(t) * 1000 - time_base_ns) | (int(x) << 32) | (int(y) << 48) | (int(p) << 63)
        out += struct.pack("<Q", word)
    return out


def _write_bag(path: Path, storage: str, messages: list[tuple[str, str, bytes, int]], store):
    """Messages (topic, msgtype, serialized, timestamp [ns]) into a bag with rosbags."""
    if storage == "ros1":
        writer = Ros1Writer(path)
    else:
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Ros2Writer(path, version=8, storage_plugin=plugin)
    with writer:
        conns = {}
        for topic, msgtype, raw, stamp in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], stamp, raw)


STORAGES = ["ros1", "mcap", "sqlite3"]


def _bag_path(tmp_path: Path, storage: str) -> Path:
    return tmp_path / ("rec.bag" if storage == "ros1" else f"rec_{storage}")


@pytest.mark.parametrize("storage", STORAGES)
@pytest.mark.parametrize("msgtype", rosbag.ARRAY_TYPES)
def test_event_arrays_written_by_rosbags_decode_exactly(tmp_path, rng, storage, msgtype) -> None:
    ros2 = storage != "ros1"
    store = rosbag.typestore(ros2)
    ev = _events(rng, n=3_000)
    serialize = store.serialize_cdr if ros2 else store.serialize_ros1
    messages = []
    for k, part in enumerate(np.array_split(ev, 4)):
        frame = "x" * k  # frame ids of every length mod 4: all CDR alignments
        raw = serialize(_array_message(store, msgtype, part, ros2, frame), msgtype)
        messages.append(("/dvs/events", msgtype, raw, int(part["t"][0]) * 1000))
    log = serialize(store.types["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String")
    messages.append(("/log", "std_msgs/msg/String", log, 1))
    path = _bag_path(tmp_path, storage)
    _write_bag(path, storage, messages, store)
    assert detect_format(path) == "rosbag"
    back, info = read_events(path)
    assert np.array_equal(back, ev)
    assert (info.width, info.height) == (640, 480) and not info.geometry_inferred
    topics = {s.name: s for s in info.streams}
    assert topics["/dvs/events"].packets == 4 and topics["/dvs/events"].elements == len(ev)
    assert topics["/log"].type == "std_msgs/msg/String"  # listed, skipped


@pytest.mark.parametrize("storage", STORAGES)
@pytest.mark.parametrize("encoding", ["evt3", "mono"])
def test_event_packets_written_by_rosbags_decode_exactly(tmp_path, rng, storage, encoding) -> None:
    ros2 = storage != "ros1"
    store = rosbag.typestore(ros2)
    if encoding == "evt3":
        ev = _events(rng, n=4_000, t0=123_456)  # the sensor's own clock [us]
        words = evt3.encode(ev)
        cuts = np.array_split(np.arange(words.size), 5)  # packets cut anywhere in the stream
        payloads = [(words[c].tobytes(), 0) for c in cuts]
    else:
        ev = _events(rng, n=600)
        payloads = []
        for part in np.array_split(ev, 3):
            base = int(part["t"][0]) * 1000 - 777  # any base below the first event
            payloads.append((_mono_payload(part, base), base))
    serialize = store.serialize_cdr if ros2 else store.serialize_ros1
    messages = []
    for k, (payload, base) in enumerate(payloads):
        msg = _packet_message(store, payload, encoding, base, k, ros2)
        raw = serialize(msg, rosbag.PACKET)
        messages.append(("/event_camera/events", rosbag.PACKET, raw, k + 1))
    path = _bag_path(tmp_path, storage)
    _write_bag(path, storage, messages, store)
    back, info = read_events(path)
    assert np.array_equal(back, ev)
    assert info.header["first_header_stamp_ns"] == str(1_650_000_000 * 10**9)


@pytest.mark.parametrize("ros2", [False, True])
@pytest.mark.parametrize("n", [1, 2, 7])
def test_numpy_serializer_matches_rosbags_byte_for_byte(rng, ros2, n) -> None:
    store = rosbag.typestore(ros2)
    ev = _events(rng, n=n)
    for msgtype in rosbag.ARRAY_TYPES:
        ours = rosbag.encode_array(ev, 640, 480, 3, ros2)
        msg = _array_message(store, msgtype, ev, ros2, "event_camera")
        theirs = bytes((store.serialize_cdr if ros2 else store.serialize_ros1)(msg, msgtype))
        assert ours == theirs
        back, w, h = rosbag.decode_array(theirs, ros2, "msg")
        assert np.array_equal(back, ev) and (w, h) == (640, 480)


@pytest.mark.parametrize("message", list(rosbag.MESSAGES))
@pytest.mark.parametrize("target", ["a.bag", "folder_mcap", "folder_sqlite3"])
def test_our_bags_read_back_through_rosbags(tmp_path, rng, message, target) -> None:
    """What we write, rosbags' own reader and deserializer read as the same events."""
    from rosbags.highlevel import AnyReader

    ev = _events(rng, n=20_000, t0=5_000 if message == "evt3" else T0)
    path = tmp_path / target
    storage = "sqlite3" if "sqlite3" in target else "mcap"
    write_events(path, ev, 640, 480, format="rosbag", message=message, storage=storage,
                 topic="/cam/events")  # fmt: skip
    assert np.array_equal(read_events(path)[0], ev)
    with AnyReader([path]) as reader:
        (conn,) = reader.connections
        assert conn.topic == "/cam/events" and conn.msgtype == rosbag.MESSAGES[message]
        msgs = [reader.deserialize(raw, conn.msgtype) for _, _, raw in reader.messages()]
    if message in ("dvs", "prophesee"):
        t = [e.ts.sec * 10**6 + e.ts.nanosec // 1000 for m in msgs for e in m.events]
        x = [e.x for m in msgs for e in m.events]
        assert t == ev["t"].tolist() and x == ev["x"].tolist()
    else:
        assert {m.encoding for m in msgs} == {message}
        assert sum(len(m.events) for m in msgs) > 0


def test_topics_are_listed_and_chosen(tmp_path, rng) -> None:
    store = rosbag.typestore(True)
    a, b = _events(rng, n=100), _events(rng, n=50)
    messages = [(topic, rosbag.DVS, rosbag.encode_array(ev, 640, 480, 0, True), 1)
                for topic, ev in (("/left/events", a), ("/right/events", b))]  # fmt: skip
    path = tmp_path / "stereo"
    _write_bag(path, "mcap", messages, store)
    assert np.array_equal(read_events(path)[0], a)  # the first event topic by default
    back, info = read_events(path, stream="/right/events")
    assert np.array_equal(back, b) and info.header["topic"] == "/right/events"
    assert {s.name for s in info.streams} == {"/left/events", "/right/events"}
    with pytest.raises(EventError, match=r"no event topic '/nope'.*/left/events"):
        read_events(path, stream="/nope")


def test_damaged_bags_give_clear_errors(tmp_path, rng) -> None:
    ev = _events(rng, n=20_000)
    path = write_events(tmp_path / "d.bag", ev, 640, 480, format="rosbag")
    good = path.read_bytes()
    outcomes = set()
    for cut in (len(good) // 2, len(good) - 10, 200):
        path.write_bytes(good[:cut])
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", EventFileWarning)
                back, _ = read_events(path)
            outcomes.add("read")
            assert np.array_equal(back, ev[: len(back)])  # a prefix, never shifted
        except EventError as exc:
            assert str(path) in str(exc)
            outcomes.add("error")
    outcomes |= damage_outcomes(path, good, rng, 60)
    assert "error" in outcomes
    folder = tmp_path / "exists"
    folder.mkdir()
    with pytest.raises(EventError, match="exists"):
        write_events(folder, ev, 640, 480, format="rosbag")
    with pytest.raises(EventError, match="a ROS 2 bag is a folder"):
        write_events(tmp_path / "x.mcap", ev, 640, 480, format="rosbag")
