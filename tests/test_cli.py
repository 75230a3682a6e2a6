"""The README's main job for now: ``evgrasp render`` writes PNGs from both cameras."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile

import cv2
import numpy as np


def run_cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    """Run the CLI of the installed package (from a folder without a source checkout)."""
    return subprocess.run(
        [sys.executable, "-m", "evgrasp.cli", *args],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=cwd or tempfile.gettempdir(),
    )


def test_render_writes_pngs_and_json(tmp_path) -> None:
    out = tmp_path / "render"
    proc = run_cli("render", "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    for name in ("event_camera", "depth_camera", "depth", "external"):
        img = cv2.imread(result["files"][name])
        assert img is not None and img.std() > 5, f"{name}.png is blank"
    assert cv2.imread(str(out / "event_camera.png")).shape == (480, 640, 3)
    assert 0.5 < result["depth_valid_fraction"] <= 1.0


def test_cli_bad_input_is_one_line_and_nonzero(tmp_path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = run_cli("render", "--out", str(blocker / "sub"))
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0


def _ramp_png(path) -> str:

    cv2.imwrite(str(path), np.tile(np.linspace(0, 255, 320).astype(np.uint8), (240, 1)))
    return str(path)


def test_emulate_writes_npz_and_json(tmp_path) -> None:

    out = tmp_path / "ev.npz"
    proc = run_cli(
        "emulate", _ramp_png(tmp_path / "ramp.png"), "--duration", "1", "--lux", "100",
        "--seed", "3", "--out", str(out), "--json",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in ("events", "duration_s", "width", "height", "rate_hz_per_pixel", "on_fraction"):
        assert key in result
    assert (result["width"], result["height"]) == (640, 480)
    with np.load(out) as z:
        assert len(z["t"]) == result["events"] > 0
        assert np.all(np.diff(z["t"]) >= 0)
        assert z["x"].max() < 640 and z["y"].max() < 480
    # Darker columns (left of the ramp) fire more.
    with np.load(out) as z:
        assert (z["x"] < 160).sum() > 2 * (z["x"] >= 480).sum()


def test_emulate_bad_input_writes_nothing(tmp_path) -> None:
    png = _ramp_png(tmp_path / "ramp.png")
    out = tmp_path / "ev.npz"
    cases = [
        ["--duration", "0", "--lux", "10"],
        ["--duration", "1", "--lux", "-3"],
        ["--duration", "1", "--lux", "10", "--preset", "nope"],
    ]
    for extra in cases:
        proc = run_cli("emulate", png, *extra, "--out", str(out))
        assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
        assert proc.stderr.strip().startswith("evgrasp: error:")
    proc = run_cli("emulate", str(tmp_path / "missing.png"), "--duration", "1", "--lux", "1",
                   "--out", str(out))  # fmt: skip
    assert proc.returncode == 2 and "missing.png" in proc.stderr
    assert not out.exists() and not list(tmp_path.glob(".ev.npz*"))


def _write_sample_file(tmp_path):

    from evgrasp.perception.events.io import write_events
    from evgrasp.perception.events.types import make_events

    rng = np.random.default_rng(0)
    n = 5000
    ev = make_events(np.sort(rng.integers(0, 2_000_000, n)), rng.integers(0, 640, n),
                     rng.integers(0, 480, n), rng.random(n) < 0.7)  # fmt: skip
    return write_events(tmp_path / "s.raw", ev, 640, 480), ev


def test_events_info_convert_accumulate(tmp_path) -> None:
    path, ev = _write_sample_file(tmp_path)
    proc = run_cli("events", "info", str(path), "--json")
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    assert info["count"] == len(ev) and info["format"] == "evt2"
    assert info["t_first_us"] == int(ev["t"][0]) and info["t_last_us"] == int(ev["t"][-1])
    assert abs(info["on_fraction"] - ev["p"].mean()) < 1e-9
    for fmt, ext in (("evt3", ".raw"), ("dat", ".dat"), ("hdf5", ".h5")):
        out = tmp_path / f"c_{fmt}{ext}"
        proc = run_cli("events", "convert", str(path), str(out), "--out-format", fmt, "--json")
        assert proc.returncode == 0, proc.stderr
        again = json.loads(run_cli("events", "info", str(out), "--json").stdout.splitlines()[-1])
        assert again["count"] == len(ev) and again["format"] == fmt
    png = tmp_path / "frame.png"
    proc = run_cli("events", "accumulate", str(path), "--t0", "0", "--t1", "1000000",
                   "--out", str(png), "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    img = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
    assert img.shape == (480, 640)
    expected = len(set(zip(ev["x"][ev["t"] < 1_000_000], ev["y"][ev["t"] < 1_000_000],
                           strict=True)))  # fmt: skip
    assert (img > 0).sum() == expected


def test_events_bad_files_exit_nonzero(tmp_path) -> None:
    bad = tmp_path / "bad.raw"
    bad.write_bytes(b"% evt 2.0\n% geometry 640x480\n% end\n" + b"\xff\xff\xff\x3f" * 4)
    for args in (["events", "info", str(bad)], ["events", "info", str(tmp_path / "none.raw")],
                 ["events", "convert", str(bad), str(tmp_path / "out.dat")]):  # fmt: skip
        proc = run_cli(*args)
        assert proc.returncode == 2 and "Traceback" not in proc.stderr
        assert proc.stderr.startswith("evgrasp: error:")
    assert not (tmp_path / "out.dat").exists()


def test_events_info_on_the_real_sample(evt2_sample) -> None:
    proc = run_cli("events", "info", str(evt2_sample), "--json")
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    assert (info["count"], info["t_first_us"], info["t_last_us"]) == (539481, 1317888, 1367888)
    assert (info["width"], info["height"]) == (640, 480)


def test_written_files_have_normal_permissions(tmp_path) -> None:
    import os

    from evgrasp.core.files import atomic_path

    umask = os.umask(0o022)
    try:
        with atomic_path(tmp_path / "x.txt") as tmp:
            tmp.write_text("ok")
    finally:
        os.umask(umask)
    assert (tmp_path / "x.txt").stat().st_mode & 0o777 == 0o644


def test_dat_without_geometry_reads_converts_and_says_inferred(tmp_path) -> None:
    """N-CARS-style DAT: no Width / Height lines. Counting and converting work with the
    geometry inferred (and flagged); a frame needs the real geometry and asks for it."""
    from evgrasp.perception.events import dat
    from evgrasp.perception.events.io import read_events

    _, ev = _write_sample_file(tmp_path)
    ev = ev[(ev["x"] < 120) & (ev["y"] < 100)]
    path = tmp_path / "ncars.dat"
    path.write_bytes(b"% Data file containing CD events.\n% Version 2\n"
                     + bytes([dat.EVENT_TYPE_CD, 8]) + dat.encode(ev).tobytes())  # fmt: skip
    info = json.loads(run_cli("events", "info", str(path), "--json").stdout.splitlines()[-1])
    assert info["count"] == len(ev) and info["geometry_inferred"] is True
    assert (info["width"], info["height"]) == (ev["x"].max() + 1, ev["y"].max() + 1)
    out = tmp_path / "ncars.npz"
    proc = run_cli("events", "convert", str(path), str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.splitlines()[-1])["geometry_inferred"] is True
    back, binfo = read_events(out)
    assert np.array_equal(back, ev) and not binfo.geometry_inferred
    proc = run_cli("events", "accumulate", str(path), "--out", str(tmp_path / "f.png"))
    assert proc.returncode == 2 and "pass --width and --height" in proc.stderr
    proc = run_cli("events", "accumulate", str(path), "--width", "120", "--height", "100",
                   "--out", str(tmp_path / "f.png"))  # fmt: skip
    assert proc.returncode == 0, proc.stderr


def test_events_info_lists_bag_topics_and_converts_bags_and_aedat4(tmp_path) -> None:
    """RAW -> ROS 2 bag (EVT3 packets) -> AEDAT 4 -> ROS 1 bag, each read by ``info``."""
    path, ev = _write_sample_file(tmp_path)
    bag = tmp_path / "rec_bag"
    proc = run_cli("events", "convert", str(path), str(bag), "--out-format", "rosbag",
                   "--message", "evt3", "--storage", "sqlite3", "--out-topic", "/cam/events",
                   "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    info = json.loads(run_cli("events", "info", str(bag), "--json").stdout.splitlines()[-1])
    assert info["format"] == "rosbag" and info["count"] == len(ev)
    assert [(s["name"], s["type"]) for s in info["streams"]] == [
        ("/cam/events", "event_camera_msgs/msg/EventPacket")
    ]
    aedat = tmp_path / "rec.aedat4"
    proc = run_cli("events", "convert", str(bag), str(aedat), "--topic", "/cam/events")
    assert proc.returncode == 0, proc.stderr
    ros1 = tmp_path / "rec.bag"
    assert (
        run_cli("events", "convert", str(aedat), str(ros1), "--message", "prophesee").returncode
        == 0
    )
    info = json.loads(run_cli("events", "info", str(ros1), "--json").stdout.splitlines()[-1])
    assert (info["count"], info["t_first_us"], info["t_last_us"]) == (
        len(ev),
        int(ev["t"][0]),
        int(ev["t"][-1]),
    )
    proc = run_cli("events", "info", str(bag), "--topic", "/missing")
    assert proc.returncode == 2 and "no event topic '/missing'" in proc.stderr
