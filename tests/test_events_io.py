"""Event file I/O: the real Prophesee sample, round trips, EVT3 details, bad input."""

from __future__ import annotations

import hashlib
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from evgrasp.perception.events import EVENT_DTYPE, EventError
from evgrasp.perception.events import evt3 as evt3_mod
from evgrasp.perception.events.io import (
    EventFileWarning,
    iter_events,
    read_events,
    require_geometry,
    write_events,
)
from evgrasp.perception.events.types import make_events

SAMPLE_SHA256 = "27ca511eb34f92d8a041152dd0bbe3ba9972e6fec820353937fe55a31eabbd60"


def synthetic(n: int, rng: np.random.Generator, t_max: int = 50_000_000, w=640, h=480):
    t = np.sort(rng.integers(0, t_max, n))
    return make_events(t, rng.integers(0, w, n), rng.integers(0, h, n), rng.integers(0, 2, n))


def test_real_gen3_sample_decodes_exactly(evt2_sample) -> None:
    assert hashlib.sha256(evt2_sample.read_bytes()).hexdigest() == SAMPLE_SHA256
    events, info = read_events(evt2_sample)
    assert info.format == "evt2" and (info.width, info.height) == (640, 480)
    assert len(events) == 539_481
    assert events["t"][0] == 1_317_888 and events["t"][-1] == 1_367_888
    assert events["p"].mean() == pytest.approx(0.6819, abs=5e-5)
    assert info.header["plugin_name"] == "hal_plugin_gen3_fx3"
    # Chunked reading gives the same events.
    chunks = list(iter_events(evt2_sample, chunk=50_000))
    assert len(chunks) > 5
    assert np.array_equal(np.concatenate(chunks), events)


@pytest.mark.parametrize(("fmt", "ext"), [("evt2", ".raw"), ("evt3", ".raw"), ("dat", ".dat"),
                                          ("hdf5", ".h5"), ("npz", ".npz")])  # fmt: skip
def test_round_trip_is_bit_exact(tmp_path, rng, fmt: str, ext: str) -> None:
    ev = synthetic(20_000, rng)
    # Times past the EVT3 (2^24 us) wrap; a long gap; same-timestamp runs.
    ev["t"][-5000:] += 40_000_000
    ev["t"][100:200] = ev["t"][100]
    path = write_events(tmp_path / f"e{ext}", ev, 640, 480, format=fmt)
    back, info = read_events(path, format=fmt)
    assert (info.width, info.height, info.format) == (640, 480, fmt)
    assert back.dtype == EVENT_DTYPE
    assert np.array_equal(back, ev)
    assert np.array_equal(np.concatenate(list(iter_events(path, chunk=1234, format=fmt))), ev)


def test_dat_time_wrap_and_evt2_time_high(tmp_path, rng) -> None:
    # A continuous recording across the 71.6 min DAT wrap (2^32 us).
    ev = synthetic(1000, rng, t_max=20_000)
    ev["t"] += (1 << 32) - 10_000
    for fmt, ext in (("dat", ".dat"), ("evt2", ".raw"), ("evt3", ".raw")):
        back, _ = read_events(write_events(tmp_path / f"w{ext}", ev, 640, 480, format=fmt))
        assert np.array_equal(back, ev), fmt


def _evt3_words(*words: int) -> bytes:
    header = b"% evt 3.0\n% format EVT3;height=480;width=640\n% end\n"
    return header + np.array(words, dtype="<u2").tobytes()


def test_evt3_vectors_and_local_time_low_decrease(tmp_path) -> None:
    TH, TL, Y, X, BASE, V12, V8 = 0x8000, 0x6000, 0x0000, 0x2000, 0x3000, 0x4000, 0x5000
    words = [
        TH | 0x001, TL | 0x100, Y | 17,
        X | (1 << 11) | 5,                       # ON at x=5
        BASE | (0 << 11) | 100,                  # OFF vector from x=100
        V12 | 0b000000000101,                    # x=100, 102
        V8 | 0b10000001,                         # x=112, 119
        TL | 0x0F4,                              # TIME_LOW falls by 12 us: NOT an overflow
        X | 7,
        TH | 0x002, TL | 0x000, X | (1 << 11) | 9,
    ]  # fmt: skip
    path = tmp_path / "v.raw"
    path.write_bytes(_evt3_words(*words))
    ev, info = read_events(path)
    t1, t_dec, t2 = (1 << 12) | 0x100, (1 << 12) | 0x0F4, (2 << 12) | 0x000
    expected = sorted(
        [(t1, 5, 17, 1), (t1, 100, 17, 0), (t1, 102, 17, 0), (t1, 112, 17, 0), (t1, 119, 17, 0),
         (t_dec, 7, 17, 0), (t2, 9, 17, 1)],
        key=lambda e: e[0],
    )  # fmt: skip
    assert [tuple(int(v) for v in e) for e in ev] == expected
    assert ev["t"][-1] - ev["t"][0] < 5000  # no spurious 2^24 us jumps
    assert info.reordered >= 1


def test_evt3_time_high_wrap(tmp_path) -> None:
    TH, TL, Y, X = 0x8000, 0x6000, 0x0000, 0x2000
    words = [TH | 0xFFE, TL | 0x010, Y | 1, X | 1, TH | 0xFFF, TH | 0x000, TL | 0x020, X | 2]
    path = tmp_path / "wrap.raw"
    path.write_bytes(_evt3_words(*words))
    ev, _ = read_events(path)
    assert list(ev["t"]) == [(0xFFE << 12) | 0x010, (0x1000 << 12) | 0x020]


def test_geometry_from_generation_or_caller(tmp_path, rng) -> None:
    from evgrasp.perception.events import evt2

    body = evt2.encode(synthetic(100, rng)).tobytes()
    gen3 = tmp_path / "gen3.raw"
    gen3.write_bytes(b"% evt 2.0\n% plugin_name hal_plugin_gen3_fx3\n" + body)
    assert read_events(gen3)[1].width == 640
    bare = tmp_path / "bare.raw"
    bare.write_bytes(b"% evt 2.0\n" + body)
    ev, info = read_events(bare)  # inferred: the events' bounding box, flagged
    assert info.geometry_inferred and len(ev) == 100
    assert (info.width, info.height) == (ev["x"].max() + 1, ev["y"].max() + 1)
    with pytest.raises(EventError, match="geometry unknown"):
        require_geometry(info)
    ev, info = read_events(bare, width=1280, height=720)
    assert not info.geometry_inferred and require_geometry(info) == (1280, 720)
    assert (info.width, info.height) == (1280, 720) and len(ev) == 100


def test_bad_files_raise_clear_errors(tmp_path, rng) -> None:
    from evgrasp.perception.events import evt2

    empty = tmp_path / "empty.raw"
    empty.write_bytes(b"")
    with pytest.raises(EventError, match="empty"):
        read_events(empty)
    header = b"% evt 2.0\n% format EVT2;height=480;width=640\n% end\n"
    garbage = tmp_path / "garbage.raw"
    garbage.write_bytes(header + np.array([0x30000000, 0x7FFFFFFF], "<u4").tobytes())
    with pytest.raises(EventError, match="unknown event type 0x3 at word 0"):
        read_events(garbage)
    impossible = tmp_path / "impossible.raw"
    impossible.write_bytes(b"% evt 2.0\n% geometry 99999x480\n% end\n")
    with pytest.raises(EventError, match="impossible geometry"):
        read_events(impossible)
    outside = tmp_path / "outside.raw"
    ev = synthetic(10, rng)
    ev["x"][3] = 700
    outside.write_bytes(header + evt2.encode(ev).tobytes())
    with pytest.raises(EventError, match="x=700"):
        read_events(outside)
    truncated = tmp_path / "truncated.raw"
    good = synthetic(50, rng)
    truncated.write_bytes(header + evt2.encode(good).tobytes() + b"\x01\x02\x03")
    with pytest.warns(EventFileWarning, match="skipped 3 trailing bytes"):
        back, info = read_events(truncated)
    assert np.array_equal(back, good) and info.skipped_bytes == 3
    with pytest.raises(EventError, match="no such file"):
        read_events(tmp_path / "missing.raw")
    with pytest.raises(EventError, match=r"not a readable|not an evgrasp|not an NPZ"):
        (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04garbage")
        read_events(tmp_path / "bad.npz")


def test_writer_refuses_bad_events_and_writes_nothing(tmp_path, rng) -> None:
    ev = synthetic(100, rng)
    unsorted = ev[::-1].copy()
    for fmt, ext in (("evt2", ".raw"), ("dat", ".dat"), ("npz", ".npz"), ("hdf5", ".h5")):
        target = tmp_path / f"out{ext}"
        with pytest.raises(EventError, match="sorted"):
            write_events(target, unsorted, 640, 480, format=fmt)
        assert not target.exists()
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]
    with pytest.raises(EventError, match="outside"):
        write_events(tmp_path / "o.raw", ev, 320, 240)


READERS = [("evt2", ".raw", b"% evt 2.0\n% format EVT2;height=480;width=640\n% end\n"),
           ("evt3", ".raw", b"% evt 3.0\n% format EVT3;height=480;width=640\n% end\n"),
           ("dat", ".dat", b"% Version 2\n% Width 640\n% Height 480\n\x0c\x08"),
           ("npz", ".npz", b""), ("hdf5", ".h5", b"")]  # fmt: skip


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.binary(max_size=600), cut=st.integers(0, 600), which=st.integers(0, 4))
def test_random_bytes_never_crash_any_reader(tmp_path, data: bytes, cut: int, which: int) -> None:
    fmt, ext, header = READERS[which]
    path = tmp_path / f"fuzz{ext}"
    path.write_bytes((header + data)[: len(header) + cut])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", EventFileWarning)
            ev, info = read_events(path, format=fmt)
    except EventError:
        return
    assert ev.dtype == EVENT_DTYPE
    assert np.all(np.diff(ev["t"]) >= 0)
    if len(ev):
        assert ev["x"].max() < info.width and ev["y"].max() < info.height


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(seed=st.integers(0, 2**32 - 1), cut=st.integers(0, 4000))
def test_truncated_real_files_are_prefix_or_clear_error(tmp_path, seed: int, cut: int) -> None:
    rng = np.random.default_rng(seed)
    ev = synthetic(300, rng)
    for fmt, ext in (("evt2", ".raw"), ("evt3", ".raw"), ("dat", ".dat")):
        full = write_events(tmp_path / f"full_{fmt}{ext}", ev, 640, 480, format=fmt)
        raw = full.read_bytes()
        part = tmp_path / f"part_{fmt}{ext}"
        part.write_bytes(raw[: min(cut, len(raw))])
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", EventFileWarning)
                back, _ = read_events(part, format=fmt)
        except EventError:
            continue
        # What was read is a prefix of the true events (in time order).
        assert len(back) <= len(ev)
        assert np.array_equal(back, ev[: len(back)]) or fmt == "evt3"


def test_evt3_encoder_state_across_chunks(tmp_path, rng) -> None:
    ev = synthetic(5000, rng, t_max=80_000_000)
    parts = np.array_split(ev, 7)
    path = write_events(tmp_path / "chunks.raw", iter(parts), 640, 480, format="evt3")
    assert np.array_equal(read_events(path)[0], ev)
    assert len(evt3_mod.encode(ev[:1])) >= 4


def test_compiled_and_numpy_evt2_decoders_agree(rng) -> None:
    from evgrasp.perception.events import accel, evt2

    if not accel.available():
        pytest.skip("numba not installed (optional 'fast' extra)")
    ev = synthetic(30_000, rng, t_max=(1 << 34) - 10)
    words = evt2.encode(ev)
    # Sprinkle trigger / other / continued words, and wrap the 34-bit time once.
    extra = np.array([0xA0000001, 0xE0000000, 0xF0000000], dtype=np.uint32)
    words = np.insert(words, [10, 5000, 20000], extra)
    wrapped = evt2.encode(make_events([5, 70], [1, 2], [3, 4], [1, 0]))
    words = np.concatenate([words, wrapped])
    outs = []
    for compiled in (True, False):
        d = evt2.Evt2Decoder()
        d.use_compiled = compiled
        outs.append((np.concatenate([d.decode(b) for b in np.array_split(words, 7)]), d))
    (a, da), (b, db) = outs
    assert np.array_equal(a, b)
    assert da.counts == db.counts and da.time_high == db.time_high
    assert a["t"][-1] == (1 << 34) + 70  # unwrapped past 2^34 us
    bad = words.copy()
    bad[123] = 0x30000000
    _both_paths_raise(evt2.Evt2Decoder, bad, "unknown event type 0x3 at word 123")


def test_compiled_and_numpy_evt2_encoders_agree(rng, monkeypatch) -> None:
    """The compiled EVT2 encoder writes the numpy encoder's words: dense and sparse times, a
    gap longer than the largest TIME_HIGH step, chunks continued from ``prev_high``; both
    refuse unsorted events."""
    from evgrasp.perception.events import accel, evt2

    if not accel.available():
        pytest.skip("numba not installed (optional 'fast' extra)")
    dense = synthetic(20_000, rng, t_max=30_000)
    sparse = synthetic(3_000, rng, t_max=(1 << 34) - 10)
    cases = [(dense, None), (sparse, None), (sparse[1000:], int(sparse["t"][999]) >> 6),
             (dense[:1], 0), (dense[:0], None)]  # fmt: skip
    fast = [evt2.encode(ev, prev) for ev, prev in cases]
    unsorted = dense[::-1].copy()
    with pytest.raises(EventError, match="sorted"):
        evt2.encode(unsorted)
    monkeypatch.setenv("EVGRASP_NO_NUMBA", "1")
    for (ev, prev), words in zip(cases, fast, strict=True):
        assert np.array_equal(words, evt2.encode(ev, prev))
    with pytest.raises(EventError, match="sorted"):
        evt2.encode(unsorted)


def _both_paths_raise(decoder_type, words: np.ndarray, match: str) -> None:
    """The compiled and the numpy path of a decoder refuse ``words`` with the same error."""
    for compiled in (True, False):
        d = decoder_type()
        d.use_compiled = compiled
        with pytest.raises(EventError, match=match):
            d.decode(words)


def _random_evt3_words(rng, n: int) -> np.ndarray:
    """A random but valid EVT 3.0 word stream: every known type, vectors near the right edge
    kept in range, TIME_HIGH walking forward (with a wrap and one implausible jump)."""
    share = {0x0: 0.1, 0x2: 0.3, 0x3: 0.08, 0x4: 0.12, 0x5: 0.1, 0x6: 0.15, 0x7: 0.02,
             0xA: 0.02, 0xE: 0.02, 0xF: 0.02, 0x8: 0.07}  # fmt: skip
    kinds = rng.choice(list(share), n, p=list(share.values()))
    payload = rng.integers(0, 1 << 12, n)
    payload[kinds == 0x3] %= 1800  # base x leaves room for a few vectors
    high = (np.cumsum(kinds == 0x8) * 37 + 4000) % 4096  # wraps the 12-bit counter
    payload[kinds == 0x8] = high[kinds == 0x8]
    payload[int(np.flatnonzero(kinds == 0x8)[n // 50])] = 1234  # an implausible step
    words = (kinds << 12) | payload
    # Keep vectors inside x < 2048: a new base before every 10th vector word.
    vec = np.flatnonzero((kinds == 0x4) | (kinds == 0x5))
    words[vec[::10]] = (0x3 << 12) | 100
    return words.astype(np.uint16)


def test_compiled_and_numpy_evt3_decoders_agree(rng) -> None:
    from evgrasp.perception.events import accel

    if not accel.available():
        pytest.skip("numba not installed (optional 'fast' extra)")
    words = _random_evt3_words(rng, 60_000)
    outs = []
    for compiled in (True, False):
        d = evt3_mod.Evt3Decoder()
        d.use_compiled = compiled
        outs.append((np.concatenate([d.decode(b) for b in np.array_split(words, 9)]), d))
    (a, da), (b, db) = outs
    assert len(a) > 50_000 and np.array_equal(a, b)
    assert (da.high, da.low, da.y, da.pol) == (db.high, db.low, db.y, db.pol)
    assert da.jumps.count == db.jumps.count >= 1
    assert da.jumps.first_index == db.jumps.first_index
    bad = words.copy()
    bad[321] = 0x9000
    _both_paths_raise(evt3_mod.Evt3Decoder, bad, "unknown event type 0x9 at word 321")
    past = np.array([0x3000 | 2040, 0x4FFF], dtype=np.uint16)
    _both_paths_raise(evt3_mod.Evt3Decoder, past, "past x = 2047")


def test_lean_numba_loads_without_scipy_linalg_and_scipy_still_imports(tmp_path) -> None:
    """The CLI's numba start-up skips SciPy's linear algebra and the garbage collector's passes
    (the collector on again after); SciPy still imports after, and the compiled signal path
    gives the numpy path's events."""
    import subprocess
    import sys

    from evgrasp.perception.events import accel

    if not accel.available():
        pytest.skip("numba not installed (optional 'fast' extra)")
    code = """
import sys
import numpy as np
from evgrasp.perception.events import accel
accel.lean_numba()
numba = accel.import_numba()
assert "numba.np.arraymath" in sys.modules and "scipy.linalg" not in sys.modules
import numba.np.arraymath as am
assert am._HAVE_BLAS is False  # numba's own loops for its np.dot-style helpers
import gc
assert gc.isenabled() and gc.get_freeze_count() > 1000  # numba's objects left out of collections
import scipy.linalg
assert scipy.linalg.norm(np.ones(4)) == 2.0
from evgrasp.perception.events import get_preset
from evgrasp.perception.events.emulator import EventEmulator
p = get_preset("evk1-vga").with_(width=64, height=48, cx=32, cy=24, k1=0.0, k2=0.0)
img = np.full((48, 64, 3), 0.5, np.float32)
runs = []
for fast in (True, False):
    em = EventEmulator(p, scene_lux=30, seed=1, fast=fast)
    em.reset(img)
    runs.append(em.step(img * 1.5, 0.02))
assert len(runs[0]) > 100 and np.array_equal(runs[0], runs[1])
print("ok")
"""
    # Not from the checkout's root: its evgrasp/ folder would shadow the installed package.
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr
