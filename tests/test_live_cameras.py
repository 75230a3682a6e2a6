"""Live camera sources of ``evgrasp run``: iniVation event cameras through dv-processing (driven
here by dv-processing's own recording reader, which has the camera capture's event-batch
interface, so only the device is missing) and RealSense depth through pyrealsense2; with no
camera attached, ``evgrasp run`` says so in one line and exits 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evgrasp.assets.arm import HOME_Q
from evgrasp.config import ConfigError, parse_config
from evgrasp.controllers.dry_run import DryRunRobot
from evgrasp.controllers.errors import ControllerError
from evgrasp.controllers.ur_rtde_config import UrRtdeConfig

dv = pytest.importorskip("dv_processing")

T0_US = 1_700_000_000_000_000
"""Recording start, Unix time in [us] as DV stamps events."""


def _record(path: Path, n: int, span_s: float, size=(640, 480), seed: int = 0) -> Path:
    """A real AEDAT 4 recording written by dv-processing: ``n`` random events over ``span_s``."""
    rng = np.random.default_rng(seed)
    t = T0_US + np.sort(rng.integers(0, int(span_s * 1e6), n))
    x, y = rng.integers(0, size[0], n), rng.integers(0, size[1], n)
    on = rng.random(n) < 0.7
    store = dv.EventStore()
    for ti, xi, yi, pi in zip(t.tolist(), x.tolist(), y.tolist(), on.tolist(), strict=True):
        store.push_back(ti, xi, yi, pi)
    writer = dv.io.MonoCameraWriter(
        str(path), dv.io.MonoCameraWriter.EventOnlyConfig("DVXplorer_T", size)
    )
    writer.writeEvents(store)
    del writer  # closes the file
    return path


def _robot() -> DryRunRobot:
    return DryRunRobot(HOME_Q, UrRtdeConfig())


def test_dv_source_counts_the_window_as_the_aedat4_reader_reads_it(tmp_path) -> None:
    from evgrasp.controllers.inivation import DvEventSource
    from evgrasp.perception.events.io import read_events

    path = _record(tmp_path / "rec.aedat4", 40_000, 3.0)
    source = DvEventSource(_robot(), dv.io.MonoCameraRecording(str(path)))
    counts = source.accumulate(1.0)
    ev, _ = read_events(path)  # evgrasp's own AEDAT 4 reader
    sel = ev[ev["t"] < ev["t"][0] + 1_000_000]
    expected = np.zeros((2, 480, 640), np.int32)
    np.add.at(expected, (1 - sel["p"].astype(np.int64), sel["y"], sel["x"]), 1)
    assert counts.dtype == np.int32 and counts.shape == (2, 480, 640)
    np.testing.assert_array_equal(counts, expected)
    assert 0.6 < counts[0].sum() / counts.sum() < 0.8  # channel 0 is ON (70 % of the events)


def test_dv_source_with_a_clock_drops_what_came_before_the_window(tmp_path) -> None:
    """A live camera's window starts when accumulate is called (its clock), not at the first
    buffered event: with the clock at 0.5 s into the recording, the window is 0.5-1.5 s."""
    from evgrasp.controllers.inivation import DvEventSource
    from evgrasp.perception.events.io import read_events

    path = _record(tmp_path / "rec.aedat4", 30_000, 2.0, seed=2)
    start = T0_US + 500_000
    source = DvEventSource(_robot(), dv.io.MonoCameraRecording(str(path)), clock=lambda: start)
    counts = source.accumulate(1.0)
    ev, _ = read_events(path)
    sel = ev[(ev["t"] >= start) & (ev["t"] < start + 1_000_000)]
    expected = np.zeros((2, 480, 640), np.int32)
    np.add.at(expected, (1 - sel["p"].astype(np.int64), sel["y"], sel["x"]), 1)
    np.testing.assert_array_equal(counts, expected)


def test_store_events_convert_as_the_aedat4_reader(tmp_path) -> None:
    from evgrasp.controllers.inivation import store_events
    from evgrasp.perception.events.io import read_events

    path = _record(tmp_path / "rec.aedat4", 5_000, 0.5, seed=1)
    reader = dv.io.MonoCameraRecording(str(path))
    cols = []
    while (batch := reader.getNextEventBatch()) is not None:
        cols.append(store_events(batch))
    t, x, y, p = (np.concatenate(c) for c in zip(*cols, strict=True))
    ev, _ = read_events(path)
    for mine, theirs in ((t, ev["t"]), (x, ev["x"]), (y, ev["y"]), (p, ev["p"])):
        np.testing.assert_array_equal(mine, theirs)
    assert t[0] >= T0_US  # Unix time in [us], as recorded


def test_dv_source_refuses_a_short_recording_and_another_resolution(tmp_path) -> None:
    from evgrasp.controllers.inivation import DvEventSource

    short = _record(tmp_path / "short.aedat4", 2_000, 0.3)
    source = DvEventSource(_robot(), dv.io.MonoCameraRecording(str(short)))
    with pytest.raises(ControllerError, match="stopped before the window ended"):
        source.accumulate(1.0)
    davis = _record(tmp_path / "davis.aedat4", 100, 0.1, size=(346, 260))
    with pytest.raises(ControllerError, match="is 346x260; the grasp's perception needs 640x480"):
        DvEventSource(_robot(), dv.io.MonoCameraRecording(str(davis)))


def test_serial_is_validated_at_load() -> None:
    ok = parse_config({"camera": {"event": {"source": "inivation", "serial": "DXA00093"}}})
    assert ok.event.source == "inivation" and ok.event.serial == "DXA00093"
    with pytest.raises(ConfigError, match=r"\[camera.event\] serial = 'DX A' is not a serial"):
        parse_config({"camera": {"event": {"source": "inivation", "serial": "DX A"}}})
    with pytest.raises(ConfigError, match='serial is only for source = "inivation"'):
        parse_config({"camera": {"event": {"source": "emulated", "serial": "DXA00093"}}})
    with pytest.raises(ConfigError, match="must be a string"):
        parse_config({"camera": {"event": {"source": "inivation", "serial": 93}}})


def _error_line(out: subprocess.CompletedProcess) -> str:
    """The one error line (the last line on stderr; a dry run's notice may come before)."""
    assert out.returncode == 2, out.stderr[-2000:]
    assert "Traceback" not in out.stderr, out.stderr
    lines = out.stderr.strip().splitlines()
    errors = [line for line in lines if line.startswith("evgrasp: error:")]
    assert len(errors) == 1 and lines[-1] == errors[0], out.stderr
    return errors[0]


def _run(tmp_path: Path, toml: str) -> subprocess.CompletedProcess:
    cfg = tmp_path / "run.toml"
    cfg.write_text(toml)
    return subprocess.run([sys.executable, "-m", "evgrasp", "run", "--config", str(cfg)],
                          cwd=tmp_path, capture_output=True, text=True, timeout=600)  # fmt: skip


@pytest.mark.parametrize("serial", ["", "DXA99999"])
def test_run_with_no_inivation_camera_is_one_line_exit_2(tmp_path, serial) -> None:
    if dv.io.camera.discover():
        pytest.skip("an iniVation camera is attached")
    line = f'serial = "{serial}"\n' if serial else ""
    error = _error_line(_run(tmp_path, f'[camera.event]\nsource = "inivation"\n{line}'))
    assert error.startswith('evgrasp: error: [camera.event] source = "inivation": no iniVation')
    assert (f'serial "{serial}"' in error) == bool(serial)


def test_run_with_no_realsense_camera_is_one_line_exit_2(tmp_path) -> None:
    try:
        import pyrealsense2 as rs
    except (ImportError, OSError) as exc:
        pytest.skip(f"pyrealsense2 does not load here: {exc}")
    if len(rs.context().query_devices()):
        pytest.skip("a RealSense camera is attached")
    error = _error_line(_run(tmp_path, '[camera.depth]\nsource = "realsense"\n'))
    assert error.startswith('evgrasp: error: [camera.depth] source = "realsense": no RealSense')
