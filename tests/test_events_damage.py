"""Damaged event files: strict headers, implausible time jumps, validated columns, fuzzing.

Every damage either raises EventError or is reported by a warning; nothing silently shifts or
reorders time, and no other exception escapes a reader.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
import warnings
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from evgrasp.perception.events import EVENT_DTYPE, EventError
from evgrasp.perception.events.io import EventFileWarning, read_events, write_events
from evgrasp.perception.events.raw_header import MAX_HEADER_BYTES
from evgrasp.perception.events.time_jumps import MAX_STEP_US
from evgrasp.perception.events.types import make_events

EVT3_HEADER = b"% evt 3.0\n% format EVT3;height=480;width=640\n% end\n"


def events(n: int, rng: np.random.Generator, t0: int = 1_000_000, span: int = 2_000_000):
    t = np.sort(rng.integers(t0, t0 + span, n))
    return make_events(t, rng.integers(0, 640, n), rng.integers(0, 480, n), rng.integers(0, 2, n))


def read_quiet(path, **kw):
    """read_events, returning the EventFileWarnings instead of emitting them."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", EventFileWarning)
        ev, info = read_events(path, **kw)
    return ev, info, [str(w.message) for w in caught if issubclass(w.category, EventFileWarning)]


# ---------------------------------------------------------------- headers (R1-R4)
def test_evt_line_without_value_is_a_clear_error(tmp_path) -> None:
    p = tmp_path / "noversion.raw"
    p.write_bytes(b"% evt\n% format EVT3;height=480;width=640\n% end\n")
    with pytest.raises(EventError, match="'% evt' has no version"):
        read_events(p)


def test_file_cut_inside_its_header_is_an_error(tmp_path) -> None:
    p = tmp_path / "cut.raw"
    p.write_bytes(EVT3_HEADER[:30])  # "% evt 3.0\n% format EVT3;height"
    with pytest.raises(EventError, match="ends inside its header"):
        read_events(p)


def test_long_header_lines_are_header_and_binary_lines_end_it(tmp_path, rng) -> None:
    ev = events(200, rng)
    body = write_events(tmp_path / "src.raw", ev, 640, 480, format="evt3").read_bytes()
    body = body[body.index(b"% end\n") + 6 :]
    long_line = b"% comment " + b"x" * 10_000 + b"\n"
    p = tmp_path / "long.raw"
    p.write_bytes(EVT3_HEADER.replace(b"% end\n", long_line + b"% end\n") + body)
    back, info, warned = read_quiet(p)
    assert np.array_equal(back, ev) and not warned
    assert len(info.header["comment"]) == 10_000
    # A '%' line with a binary byte ends the header, and the reader says where.
    binary = tmp_path / "binary.raw"
    head = b"% evt 3.0\n% format EVT3;height=480;width=640\n"
    binary.write_bytes(head + b"%\xff\x80 not text\n" + body)
    # The bytes after the header need not be valid events: an error is fine, but loud.
    warned = pytest.warns(EventFileWarning, match=f"header ends at byte {len(head)}")
    with warned, contextlib.suppress(EventError):
        read_events(binary)


def test_headers_over_the_limit_are_refused(tmp_path) -> None:
    p = tmp_path / "huge.raw"
    line = b"% pad " + b"y" * 1000 + b"\n"
    p.write_bytes(b"% evt 2.0\n" + line * (MAX_HEADER_BYTES // len(line) + 2))
    with pytest.raises(EventError, match="header is longer than 1 MiB"):
        read_events(p, width=640, height=480)


# ---------------------------------------------------------------- time jumps (R5)
def _flip_addr_y_into_time_high(words: np.ndarray) -> int:
    """Turn the first ADDR_Y word past the middle into a TIME_HIGH 0: a bit flip."""
    i = int(np.flatnonzero((words >> 12) == 0x0)[len(words) // 4])
    words[i] = 0x8000
    return i


@pytest.mark.parametrize("strict", [False, True])
def test_evt3_damaged_word_is_not_taken_for_a_wrap(tmp_path, rng, strict: bool) -> None:
    ev = events(5000, rng, t0=9_000_000, span=3_000_000)  # TIME_HIGH ~2200..2900
    src = write_events(tmp_path / "ok.raw", ev, 640, 480, format="evt3").read_bytes()
    start = src.index(b"% end\n") + 6
    words = np.frombuffer(src[start:], "<u2").copy()
    i = _flip_addr_y_into_time_high(words)
    p = tmp_path / "flip.raw"
    p.write_bytes(src[:start] + words.tobytes())
    if strict:
        with pytest.raises(EventError, match=f"time jumps by .* at byte {start + 2 * i}"):
            read_events(p, strict=True)
        return
    back, info, warned = read_quiet(p)
    assert info.time_jumps >= 1 and info.first_time_jump_byte == start + 2 * i
    assert any(f"at byte {start + 2 * i}" in w for w in warned)
    # No 16.8 s shift: every event keeps (about) its time; the span did not grow.
    assert back["t"][-1] <= ev["t"][-1] + 4096


def test_dat_bad_record_does_not_shift_later_events(tmp_path, rng) -> None:
    ev = events(3000, rng, t0=60_000_000, span=5_000_000)
    src = write_events(tmp_path / "ok.dat", ev, 640, 480).read_bytes()
    start = len(src) - 8 * len(ev)
    rec = np.frombuffer(src[start:], dtype=[("t", "<u4"), ("xyp", "<u4")]).copy()
    rec["t"][1500] |= np.uint32(1 << 31)  # one damaged record
    p = tmp_path / "bad.dat"
    p.write_bytes(src[:start] + rec.tobytes())
    back, info, warned = read_quiet(p)
    assert info.time_jumps == 2 and info.first_time_jump_byte == start + 8 * 1500
    assert warned and "at byte" in warned[0]
    good = np.delete(np.arange(len(ev)), 1500)
    # Every other event is where it was (the old reader moved them all by 71.6 min).
    assert np.array_equal(np.sort(back["t"])[:-1], ev["t"][good])


def test_evt2_damaged_time_high_is_reported(tmp_path, rng) -> None:
    ev = events(5000, rng, t0=100_000_000)
    src = write_events(tmp_path / "ok.raw", ev, 640, 480, format="evt2").read_bytes()
    start = src.index(b"% end\n") + 6
    words = np.frombuffer(src[start:], "<u4").copy()
    i = int(np.flatnonzero((words >> 28) == 0x8)[100])
    words[i] = np.uint32(0x80000005)  # TIME_HIGH far back, not near the top: no wrap
    p = tmp_path / "flip.raw"
    p.write_bytes(src[:start] + words.tobytes())
    back, info, warned = read_quiet(p)
    assert info.time_jumps == 2 and info.first_time_jump_byte == start + 4 * i and warned
    assert back["t"][-1] == ev["t"][-1]


def test_real_wraps_still_unwrap_silently(tmp_path, rng) -> None:
    for fmt, ext, t0 in (("evt3", ".raw", (1 << 24) - 500_000), ("dat", ".dat", (1 << 32) - 10**6)):
        ev = events(2000, rng, t0=t0, span=1_000_000)
        p = write_events(tmp_path / f"wrap{ext}", ev, 640, 480, format=fmt)
        back, info, warned = read_quiet(p)
        assert np.array_equal(back, ev) and info.time_jumps == 0 and not warned, fmt


def test_real_recording_has_no_time_jumps(evt2_sample) -> None:
    _, info, warned = read_quiet(evt2_sample)
    assert info.time_jumps == 0 and not warned


# ---------------------------------------------------------------- HDF5 / NPZ (R6, R8)
def _npz(path, **cols) -> None:
    np.savez(path, width=np.int64(640), height=np.int64(480), **cols)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"t": np.array([5, 3, 9])}, "not sorted"),
        ({"t": np.array([-1, 3, 9])}, "negative"),
        ({"p": np.array([0, 7, 1], np.uint8)}, r"p\[1\] = 7"),
        ({"t": np.array([1.0, 2.5, 3.0])}, "expected integers"),
        ({"x": np.array([1, 2])}, "has 2 values"),
    ],
)
def test_npz_and_hdf5_columns_are_validated(tmp_path, change, message) -> None:
    import h5py

    cols = {
        "t": np.array([1, 2, 3]),
        "x": np.array([1, 2, 3], np.uint16),
        "y": np.array([4, 5, 6], np.uint16),
        "p": np.array([0, 1, 1], np.uint8),
    }
    cols.update(change)
    _npz(tmp_path / "e.npz", **cols)
    with pytest.raises(EventError, match=message):
        read_events(tmp_path / "e.npz")
    with h5py.File(tmp_path / "e.h5", "w") as f:
        for k, v in cols.items():
            f[k] = v
        f.attrs["width"], f.attrs["height"] = 640, 480
    with pytest.raises(EventError, match=message):
        read_events(tmp_path / "e.h5")


def test_non_npz_gives_no_pickle_hint(tmp_path) -> None:
    p = tmp_path / "notes.npz"
    p.write_bytes(b"just some text, not a zip archive\n")
    with pytest.raises(EventError, match="not an NPZ") as exc:
        read_events(p)
    assert "pickle" not in str(exc.value).replace(str(p), "")
    obj = tmp_path / "obj.npz"
    np.savez(obj, t=np.array([{"a": 1}], dtype=object), x=[1], y=[1], p=[1], width=1, height=1)
    with pytest.raises(EventError, match="object arrays") as exc:
        read_events(obj)
    assert "pickle" not in str(exc.value).replace(str(obj), "")


@pytest.mark.parametrize("name", ["fifo.npz", "fifo.h5", "fifo.raw"])
def test_fifo_is_refused_without_hanging(tmp_path, name: str) -> None:
    p = tmp_path / name
    os.mkfifo(p)
    t0 = time.monotonic()
    result: list = []
    th = threading.Thread(target=lambda: result.append(_error_of(p)), daemon=True)
    th.start()
    th.join(5.0)
    if th.is_alive():  # unblock the reader before failing
        with open(p, "wb"):
            pass
        pytest.fail("reading a FIFO hung")
    assert "not a regular file" in result[0] and time.monotonic() - t0 < 5.0


def _error_of(path) -> str:
    try:
        read_events(path)
    except EventError as exc:
        return str(exc)
    return "no error"


# ---------------------------------------------------------------- fuzzing
FORMATS = [("evt2", ".raw"), ("evt3", ".raw"), ("dat", ".dat"), ("npz", ".npz"), ("hdf5", ".h5")]


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    which=st.integers(0, len(FORMATS) - 1),
    seed=st.integers(0, 2**32 - 1),
    damage=st.lists(
        st.tuples(st.sampled_from(["flip", "byte", "cut", "insert", "delete"]), st.floats(0, 1),
                  st.integers(0, 255)),
        min_size=1, max_size=4,
    ),
)  # fmt: skip
def test_damaged_files_raise_or_warn_never_shift_silently(tmp_path, which, seed, damage) -> None:
    fmt, ext = FORMATS[which]
    rng = np.random.default_rng(seed)
    ev = events(400, rng)
    raw = bytearray(write_events(tmp_path / f"ok{ext}", ev, 640, 480, format=fmt).read_bytes())
    for kind, where, value in damage:
        i = min(int(where * len(raw)), len(raw) - 1)
        if kind == "flip":
            raw[i] ^= 1 << (value % 8)
        elif kind == "byte":
            raw[i] = value
        elif kind == "cut":
            del raw[i:]
        elif kind == "insert":
            raw[i:i] = bytes([value])
        elif kind == "delete":
            del raw[i]
        if not raw:
            raw = bytearray(b"%")
    p = tmp_path / f"bad{ext}"
    p.write_bytes(bytes(raw))
    t0 = time.monotonic()
    try:
        back, info, warned = read_quiet(p, format=fmt)
    except EventError:
        return
    finally:
        assert time.monotonic() - t0 < 10.0
    assert back.dtype == EVENT_DTYPE and np.all(np.diff(back["t"]) >= 0)
    if len(back):
        assert back["x"].max() < info.width and back["y"].max() < info.height
    if warned or not len(back) or fmt in ("npz", "hdf5"):
        return
    # No warning: the time span did not grow by more than the damage can explain (one
    # plausible step per damaged spot; a false wrap would add 16.8 s or 71.6 min). The span,
    # not the origin: a damaged first time word moves the origin, undetectably.
    step = MAX_STEP_US if fmt != "dat" else 1 << 28
    allowed = len(damage) * step + 4096
    assert back["t"][-1] - back["t"][0] <= ev["t"][-1] - ev["t"][0] + allowed


def test_zip_damage_inside_npz_is_a_clear_error(tmp_path, rng) -> None:
    p = write_events(tmp_path / "e.npz", events(50, rng), 640, 480)
    with zipfile.ZipFile(p) as z:
        info = z.getinfo("t.npy")
    raw = bytearray(p.read_bytes())
    extra = int.from_bytes(raw[info.header_offset + 28 : info.header_offset + 30], "little")
    data = info.header_offset + 30 + len(info.filename) + extra
    raw[data + 128 + 16] ^= 0xFF  # one byte of the t column (after the .npy header)
    p.write_bytes(bytes(raw))
    with pytest.raises(EventError):
        read_events(p)


@pytest.mark.parametrize(("fmt", "ext"), [("evt2", ".raw"), ("evt3", ".raw"), ("dat", ".dat")])
def test_long_gap_at_a_chunk_boundary_reads_back_without_warning(tmp_path, rng, fmt, ext):
    a = events(500, rng, t0=1_000_000, span=1_000_000)
    b = events(500, rng, t0=20_000_000, span=1_000_000)  # 18 s later: longer than any step
    p = write_events(tmp_path / f"gap{ext}", iter([a, b]), 640, 480, format=fmt)
    back, info, warned = read_quiet(p)
    assert np.array_equal(back, np.concatenate([a, b])), fmt
    assert info.time_jumps == 0 and not warned
