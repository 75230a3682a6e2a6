"""AEDAT 4: files that dv-processing writes decode exactly; dv-processing reads ours exactly;
damaged files give an error or a warning that says how much was read."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from evgrasp.perception.events import EventError, aedat4
from evgrasp.perception.events.io import EventFileWarning, detect_format, read_events, write_events
from evgrasp.perception.events.types import make_events

from helpers import damage_outcomes

dv = pytest.importorskip("dv_processing")


def _events(rng, n=20_000, w=346, h=260, t0=1_700_000_000_000_000):
    """Events with DV-like absolute Unix timestamps [us]."""
    return make_events(t0 + np.sort(rng.integers(0, 3_000_000, n)), rng.integers(0, w, n),
                       rng.integers(0, h, n), rng.integers(0, 2, n))  # fmt: skip


def _dv_write(path, ev, compression, extra_streams=True, w=346, h=260) -> None:
    """A recording as DV writes it: events, IMU and trigger streams, several packets."""
    cfg = dv.io.MonoCameraWriter.Config("DAVIS346_00000499")
    cfg.addEventStream((w, h))
    if extra_streams:
        cfg.addImuStream()
        cfg.addTriggerStream()
    cfg.compression = compression
    writer = dv.io.MonoCameraWriter(str(path), cfg)
    for part in np.array_split(ev, 5):
        store = dv.EventStore()
        for t, x, y, p in part:
            store.push_back(int(t), int(x), int(y), bool(p))
        writer.writeEvents(store)
        if extra_streams:
            t = int(part["t"][0])
            writer.writeImu(dv.IMU(t, 25.0, 0.0, 0.0, 9.81, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
            writer.writeTrigger(dv.Trigger(t, dv.TriggerType.EXTERNAL_SIGNAL_RISING_EDGE))
    del writer  # closes the file (writes the packet index)


def _dv_read(path) -> np.ndarray:
    rec = dv.io.MonoCameraRecording(str(path))
    parts = []
    while (batch := rec.getNextEventBatch()) is not None:
        parts.append(batch.numpy())
    return np.concatenate(parts)


@pytest.mark.parametrize("compression", ["NONE", "LZ4", "LZ4_HIGH", "ZSTD", "ZSTD_HIGH"])
def test_files_written_by_dv_processing_decode_exactly(tmp_path, rng, compression) -> None:
    ev = _events(rng)
    path = tmp_path / "davis.aedat4"
    _dv_write(path, ev, getattr(dv.CompressionType, compression))
    assert detect_format(path) == "aedat4"
    back, info = read_events(path)
    assert np.array_equal(back, ev)
    assert (info.width, info.height, info.format) == (346, 260, "aedat4")
    kinds = {s.type: s for s in info.streams}
    assert set(kinds) == {"EVTS", "IMUS", "TRIG"}  # other streams reported (and skipped)
    assert kinds["EVTS"].elements == len(ev) and kinds["IMUS"].packets >= 1


@pytest.mark.parametrize("compression", ["lz4", "zstd", "none"])
def test_dv_processing_reads_our_files_exactly(tmp_path, rng, compression) -> None:
    ev = _events(rng, n=40_000, w=640, h=480)  # more than two packets
    path = write_events(tmp_path / "ours.aedat4", ev, 640, 480, compression=compression)
    rec = dv.io.MonoCameraRecording(str(path))
    assert rec.getEventResolution() == (640, 480)
    assert rec.getTimeRange() == (int(ev["t"][0]), int(ev["t"][-1]))  # from our packet index
    theirs = _dv_read(path)
    for ours_col, their_col in (("t", "timestamp"), ("x", "x"), ("y", "y"), ("p", "polarity")):
        assert np.array_equal(theirs[their_col].astype(np.int64), ev[ours_col].astype(np.int64))
    assert np.array_equal(read_events(path)[0], ev)


def test_a_named_stream_and_a_missing_one(tmp_path, rng) -> None:
    path = tmp_path / "d.aedat4"
    _dv_write(path, _events(rng, n=500), dv.CompressionType.LZ4)
    assert len(read_events(path, stream="events")[0]) == 500
    with pytest.raises(EventError, match=r"no event stream 'left'.*imu"):
        read_events(path, stream="left")


def test_truncated_file_warns_with_what_was_read(tmp_path, rng) -> None:
    ev = _events(rng, n=50_000, w=640, h=480)
    path = write_events(tmp_path / "t.aedat4", ev, 640, 480)
    header = aedat4.read_header(path)
    data = path.read_bytes()[: header.data_table_position - 100]  # inside the last packet
    cut = tmp_path / "cut.aedat4"
    cut.write_bytes(data)
    with pytest.warns(EventFileWarning, match=r"file ends inside the packet at byte \d+: read "
                      r"\d+ events from 3 packets"):  # fmt: skip
        back, info = read_events(cut)
    assert len(back) == 3 * aedat4.PACKET_EVENTS and np.array_equal(back, ev[: len(back)])
    assert info.skipped_bytes > 0


def test_file_not_closed_has_no_index_and_reads_to_the_end(tmp_path, rng) -> None:
    ev = _events(rng, n=30_000, w=640, h=480)
    path = write_events(tmp_path / "o.aedat4", ev, 640, 480, compression="zstd")
    header = aedat4.read_header(path)
    data = bytearray(path.read_bytes()[: header.data_table_position])
    node = aedat4.info_node(640, 480, "zstd")
    data[len(aedat4.MAGIC) : header.packets_start] = aedat4._io_header(3, -1, node)
    path.write_bytes(bytes(data))
    assert aedat4.read_header(path).data_table_position == -1
    assert np.array_equal(read_events(path)[0], ev)


def test_damage_gives_errors_naming_the_place_never_a_crash(tmp_path, rng) -> None:
    ev = _events(rng, n=5_000, w=640, h=480)
    path = write_events(tmp_path / "g.aedat4", ev, 640, 480)
    good = path.read_bytes()
    start = aedat4.read_header(path).packets_start
    bad = bytearray(good)
    bad[start + 20 : start + 40] = b"\xff" * 20  # inside the first packet's LZ4 data
    path.write_bytes(bytes(bad))
    with pytest.raises(EventError, match=f"packet at byte {start} does not decode"):
        read_events(path)
    assert "error" in damage_outcomes(path, good, rng, 300)  # never any other exception


def test_not_aedat4_and_bad_header(tmp_path) -> None:
    path = tmp_path / "x.aedat4"
    path.write_bytes(b"#!AER-DAT3.1\r\n" + b"\0" * 64)
    with pytest.raises(EventError, match=r"not an AEDAT 4\.0 file"):
        read_events(path)
    path.write_bytes(aedat4.MAGIC + struct.pack("<I", 1 << 30))
    with pytest.raises(EventError, match="header claims"):
        read_events(path)
