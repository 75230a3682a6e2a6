"""Every format to every other, exactly: (t, x, y, p) survive any chain of conversions
(hypothesis draws the events: bursts on one timestamp, long gaps, times past every counter)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from evgrasp.perception.events import EventError
from evgrasp.perception.events.io import iter_events, read_events, write_events
from evgrasp.perception.events.types import make_events

pytest.importorskip("rosbags")
pytest.importorskip("lz4")

TARGETS = {  # name -> (file name, write_events keywords)
    "evt2": ("e.raw", {"format": "evt2"}),
    "evt3": ("e.raw", {"format": "evt3"}),
    "dat": ("e.dat", {}),
    "hdf5": ("e.h5", {}),
    "npz": ("e.npz", {}),
    "aedat4": ("e.aedat4", {"compression": "zstd"}),
    "ros1_dvs": ("e.bag", {"message": "dvs"}),
    "ros2_mcap_evt3": ("bag_mcap", {"format": "rosbag", "message": "evt3", "storage": "mcap"}),
    "ros2_sqlite3_mono": (
        "bag_sqlite3",
        {"format": "rosbag", "message": "mono", "storage": "sqlite3"},
    ),
    "ros2_mcap_prophesee": ("bag_p", {"format": "rosbag", "message": "prophesee"}),
}


@st.composite
def recordings(draw) -> np.ndarray:
    n = draw(st.integers(1, 300))
    t0 = draw(st.integers(0, 1 << 33))
    steps = np.array(draw(st.lists(st.sampled_from([0, 0, 1, 7, 64, 4095, 4096, 70_000, 1 << 21]),
                                   min_size=n, max_size=n)), dtype=np.int64)  # fmt: skip
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    return make_events(t0 + np.cumsum(steps), rng.integers(0, 640, n), rng.integers(0, 480, n),
                       rng.integers(0, 2, n))  # fmt: skip


@pytest.mark.parametrize("source", list(TARGETS))
@settings(
    max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(ev=recordings())
def test_every_pair_of_formats_round_trips_exactly(tmp_path_factory, source, ev) -> None:
    folder = tmp_path_factory.mktemp(source)
    name, kw = TARGETS[source]
    if source == "dat" and ev["t"][0] >= 1 << 32:  # refused as a source too, never wrapped
        with pytest.raises(EventError, match="DAT cannot store a first event time"):
            write_events(folder / name, ev, 640, 480, **kw)
        assert not list(folder.iterdir())  # nothing half-written
        return
    src = write_events(folder / name, ev, 640, 480, **kw)
    assert np.array_equal(read_events(src)[0], ev)
    for target, (tname, tkw) in TARGETS.items():
        if target == "dat" and ev["t"][0] >= 1 << 32:  # DAT keeps 32 bits of the first time
            with pytest.raises(EventError, match="DAT cannot store a first event time"):
                write_events(folder / "x.dat", ev, 640, 480)
            continue
        dst = write_events(folder / f"to_{target}_{tname}", iter_events(src, chunk=97), 640, 480,
                           **tkw)  # fmt: skip
        back, info = read_events(dst)
        assert np.array_equal(back, ev), f"{source} -> {target}"
        assert (info.width, info.height) == (640, 480)
