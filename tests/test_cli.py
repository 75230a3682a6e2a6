"""The README's main job for now: ``evgrasp render`` writes PNGs from both cameras."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile

import cv2
import numpy as np
import pytest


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


# ---------------------------------------------------------------- defects of issue 33


def _main(capsys, *argv: str) -> tuple[int, str, str]:
    """The CLI in this process (cheap: no interpreter start), its exit status and streams."""
    from evgrasp.cli import main

    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _emulated_npz(tmp_path, seconds: str = "1", lux: str = "30") -> str:
    rec = tmp_path / "rec.npz"
    proc = run_cli("emulate", _ramp_png(tmp_path / "ramp.png"), "--duration", seconds,
                   "--lux", lux, "--out", str(rec), "--quiet")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return str(rec)


def test_reconstruct_never_overwrites_its_input(tmp_path) -> None:
    """`reconstruct rec.npz --out rec.png` wrote its float image over rec.npz (item 1)."""
    rec = _emulated_npz(tmp_path)
    before = (tmp_path / "rec.npz").read_bytes()
    proc = run_cli("reconstruct", rec, "--out", str(tmp_path / "rec.png"), "--lux", "30",
                   "--window", "0:0.5", "--json", cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "rec.npz").read_bytes() == before
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["npz"] == str(tmp_path / "rec.reconstruction.npz") and "rec.npz" in proc.stderr
    with np.load(result["npz"]) as z:
        assert z["reflectance"].shape == (480, 640)
    # --window 0:0.5 counts the window's events, not the file's (item 11).
    assert 0 < result["events"] < result["events_in_file"]
    assert run_cli("reconstruct", rec, "--out", str(tmp_path / "again.png"), "--lux", "30",
                   cwd=tmp_path).returncode == 0  # still an event file  # fmt: skip


@pytest.mark.parametrize(
    "argv",
    [
        ["events", "convert", "{rec}", "{rec}"],
        ["events", "accumulate", "{rec}", "--out", "{rec}"],
        ["events", "accumulate", "{rec}", "--out", "{tmp}/acc.jpg"],
        ["detect", "--recording", "{rec}", "--out", "{rec}"],
        ["detect", "--recording", "{rec}", "--out", "{tmp}/det.jpg"],
        ["reconstruct", "--sim", "--images", "{tmp}", "--out", "{tmp}", "--durations", "1"],
        ["calibrate", "--recordings", "{rec}", "--out", "{rec}"],
        ["demo", "--video", "{tmp}/x.avi"],
        ["sensor", "fit", "{rec}:20", "--out", "{tmp}/cam.toml", "--report", "{rec}"],
    ],
    ids=["convert-onto-input", "accumulate-onto-input", "accumulate-jpg", "detect-onto-input",
         "detect-jpg", "sim-grids-into-images", "calib-onto-input",
         "demo-avi", "sensor-report-onto-input"],
)  # fmt: skip
def test_outputs_never_overwrite_inputs_nor_lie_about_format(tmp_path, capsys, argv) -> None:
    from evgrasp.perception.events.io import write_events
    from evgrasp.perception.events.types import make_events

    rec = tmp_path / "rec.npz"
    ev = make_events(np.arange(100) * 1000, np.arange(100) % 640, np.zeros(100, int),
                     np.ones(100, bool))  # fmt: skip
    write_events(rec, ev, 640, 480)
    (tmp_path / "x.npz").write_bytes(rec.read_bytes())
    _ramp_png(tmp_path / "pic.png")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    args = [a.format(rec=rec, tmp=tmp_path) for a in argv]
    code, out, err = _main(capsys, *args, "--json")
    assert code == 2, err
    assert err.startswith("evgrasp: error:") and err.count("\n") == 1, err
    assert json.loads(out.splitlines()[-1])["outcome"] == "refused"
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


REFUSALS = {
    "demo": ["demo", "--episodes", "0"],
    "render": ["render", "--out", "{blocker}/sub"],
    "emulate": ["emulate", "{tmp}/missing.png", "--duration", "1", "--lux", "1",
                "--out", "{tmp}/o.npz"],
    "events-info": ["events", "info", "{tmp}/none.raw"],
    "events-convert": ["events", "convert", "{tmp}/none.raw", "{tmp}/o.dat"],
    "events-accumulate": ["events", "accumulate", "{tmp}/none.raw", "--out", "{tmp}/o.png"],
    "experiment": ["experiment", "all", "--out", "{tmp}/exp", "--trials", "0"],
    "calibrate": ["calibrate"],
    "detect": ["detect"],
    "reconstruct": ["reconstruct"],
    "sensor": ["sensor", "check", "{tmp}/none.raw:10", "--preset", "nope"],
    "run": ["run", "--config", "{tmp}/missing.toml"],
    "dataset-generate": ["dataset", "generate", "--out", "{tmp}/d", "--samples", "0"],
    "dataset-info": ["dataset", "info", "{tmp}/none"],
    "evaluate": ["evaluate", "--episodes", "0"],
    "bench": ["bench", "emulator", "--repeat", "0"],
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(REFUSALS))
def test_every_json_command_ends_a_refusal_with_a_json_object(tmp_path, capsys, name) -> None:
    """Item 3: scripts that parse the last stdout line get an object for every outcome."""
    blocker = tmp_path / "blocker"
    blocker.write_text("x")
    args = [a.format(tmp=tmp_path, blocker=blocker) for a in REFUSALS[name]]
    code, out, err = _main(capsys, *args, "--json")
    assert code == 2
    assert err.startswith("evgrasp: error:") and err.count("\n") == 1, err
    result = json.loads(out.strip().splitlines()[-1])
    assert result["outcome"] == "refused" and result["exit_code"] == 2
    assert result["error"] and result["error"] in err


def test_every_command_with_json_is_covered() -> None:
    """The list above drives each command (and subcommand) that has --json."""
    import argparse

    from evgrasp.cli import build_parser

    def with_json(parser, prefix=()):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    yield from with_json(sub, (*prefix, name))
            elif "--json" in action.option_strings:
                yield "-".join(prefix)

    assert set(with_json(build_parser())) == set(REFUSALS)


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["detect", "--sim", "--trials", "-3"], "--trials"),
        (["detect", "--sim", "--trials", "0"], "--trials"),
        (["demo", "--accumulate", "-1"], "--accumulate"),
        (["demo", "--episodes", "2.5"], "--episodes"),
        (["evaluate", "--workers", "0"], "--workers"),
        (["dataset", "generate", "--out", "d", "--samples", "3", "--duration", "0"], "--duration"),
        (["calibrate", "--sim", "--poses", "-1"], "--poses"),
        (["events", "accumulate", "f.raw", "--out", "f.png", "--t0", "-5"], "--t0"),
        (["reconstruct", "r.raw", "--out", "r.png", "--window", "-1:1"], "--window"),
        (["reconstruct", "r.raw", "--out", "r.png", "--window=3:2"], "--window"),
        (["reconstruct", "--sim", "--durations", "1,-2"], "--durations"),
        (["bench", "env", "--steps", "0"], "--steps"),
        (["ursim", "--seed", "-1"], "--seed"),
    ],
)  # fmt: skip
def test_counts_durations_windows_are_checked_at_parse_time(capsys, argv, option) -> None:
    """Item 9: bad numbers are refused before anything runs, in one line naming the option."""
    code, out, err = _main(capsys, *argv)
    assert code == 2 and out == ""
    assert err.startswith("evgrasp: error:") and err.count("\n") == 1 and option in err, err
    assert "expected one argument" not in err


def test_smaller_messages_name_what_to_do(tmp_path, capsys) -> None:
    """Item 11: the option to pass, the types read, the host not reached."""
    rec = tmp_path / "ramp.npz"
    from evgrasp.perception.events.io import write_events
    from evgrasp.perception.events.types import make_events

    write_events(rec, make_events([0, 1], [0, 1], [0, 0], [True, False]), 640, 480)
    code, _, err = _main(capsys, "events", "convert", str(rec), str(tmp_path / "out.xyz"))
    assert code == 2 and "--out-format" in err and "format=" not in err
    (tmp_path / "x.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 64)
    code, _, err = _main(capsys, "events", "info", str(tmp_path / "x.png"))
    assert code == 2 and ".aedat4" in err and ".bag" in err
    code, _, err = _main(capsys, "ursim", "--host", "127.0.0.93", "--send", "evgrasp status")
    assert code == 2 and "127.0.0.93:29999" in err


def test_evaluate_takes_the_preset_and_refuses_an_unknown_one(capsys) -> None:
    """Item 6: --preset means the sensor model wherever events are emulated."""
    code, out, err = _main(capsys, "evaluate", "--episodes", "1", "--preset", "nope", "--json")
    assert code == 2 and "nope" in err
    assert json.loads(out.splitlines()[-1])["outcome"] == "refused"


def test_dry_run_json_says_the_arm_did_not_move(tmp_path) -> None:
    """Item 10: a dry run reported "moved": true next to "executed": false."""
    from evgrasp.assets import asset_path

    proc = run_cli("run", "--config", str(asset_path("configs", "sim.toml")), "--json",
                   cwd=tmp_path)  # fmt: skip
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["executed"] is False and result["moved"] is False
    assert result["planned_motions"] > 0 and proc.returncode == result["exit_code"]


def test_quiet_demo_prints_no_speed_line(tmp_path) -> None:
    """Item 11: --quiet printed "demo: 3.6x real time" anyway."""
    proc = run_cli("demo", "--episodes", "1", "--oracle", "--quiet", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "real time" not in proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1])["episodes"] == 1
