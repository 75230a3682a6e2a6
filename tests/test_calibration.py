"""Static calibration and hand-eye (small versions of the acceptance checks), files, bad input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from test_cli import run_cli

from evgrasp.jobs.calibration import (
    calibrate_frames,
    frames_from_recordings,
    simulate_intrinsic_captures,
)
from evgrasp.perception.board_detection import Board
from evgrasp.perception.calibration import FlatField, detect_views
from evgrasp.perception.calibration_io import read_opencv_yaml
from evgrasp.perception.errors import PerceptionError
from evgrasp.perception.events import get_preset
from evgrasp.perception.events.io import write_events
from evgrasp.perception.events.types import make_events


def test_sim_calibration_small_close_to_truth(tmp_path) -> None:
    out = tmp_path / "calib.yaml"
    images = tmp_path / "views"
    proc = run_cli("calibrate", "--sim", "--poses", "10", "--seed", "4", "--out", str(out),
                   "--images", str(images), "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(r["detection_rate"]) == {"fixed", "adaptive", "extra"}
    assert r["detection_rate"]["extra"] >= 0.9 and r["n_views"] >= 9
    # A small version of the 50-pose acceptance (0.5 %, 0.02, 0.13 px), with some slack.
    for k in ("fx", "fy", "cx", "cy"):
        assert r["relative_error"][k] < 0.005, k
    assert r["abs_error"]["k1"] < 0.02 and r["abs_error"]["k2"] < 0.03
    assert r["rms_px"] < 0.13 and r["flat_field"]
    assert r["intrinsics"]["skew"] == 0 and set(r["ground_truth"]) >= {"fx", "k2"}
    intr, w, h, _ = read_opencv_yaml(out)
    assert (w, h) == (640, 480) and intr.fx == pytest.approx(r["intrinsics"]["fx"])
    ros = (tmp_path / "calib_camera_info.yaml").read_text()
    assert "distortion_model: plumb_bob" in ros and "camera_matrix:" in ros
    pngs = sorted(images.glob("view_*.png"))
    assert len(pngs) == 10 and cv2.imread(str(pngs[0])).shape == (480, 640, 3)


def test_hand_eye_small_adds_camera_to_flange_to_the_calibration_file(tmp_path) -> None:
    from evgrasp.core.camera import CameraModel
    from evgrasp.perception.calibration_io import read_rms, write_opencv_yaml

    # An intrinsic calibration file as `calibrate --sim --out` writes it (here: the truth).
    calib = tmp_path / "calib.yaml"
    intr = CameraModel(640, 480, 552.0, 568.0, 311.0, 251.0, 0.0, 0.022, -0.24)
    write_opencv_yaml(calib, intr, 640, 480, 0.05)
    proc = run_cli("calibrate", "--hand-eye", "--sim", "--poses", "10", "--seed", "2",
                   "--out", str(calib), "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    assert r["n_views"] >= 9 and r["intrinsics_from"] == str(calib)
    assert r["translation_error_mm"] <= 2.0 and r["rotation_error_deg"] <= 0.2
    got, w, h, T = read_opencv_yaml(calib)
    assert got.fx == pytest.approx(552.0) and (w, h) == (640, 480) and read_rms(calib) == 0.05
    assert T is not None and np.allclose(T, np.asarray(r["T_flange_camera"]))


def test_round_trip_through_raw_files_gives_the_same_result(tmp_path) -> None:
    board = Board()
    spec = Board()
    # The thesis's 20 s views: in the thesis lab's light a black square fires a few times.
    paths, flat, truth = simulate_intrinsic_captures(5, 7, 20.0, board, raw_dir=tmp_path,
                                                     quiet=True, flat_seconds=30.0)  # fmt: skip
    from_files, size, durations = frames_from_recordings(paths)
    mem, _, _ = simulate_intrinsic_captures(5, 7, 20.0, board, quiet=True, events=True,
                                            flat_seconds=30.0)  # fmt: skip
    assert size == (640, 480)
    # A recording's duration is its first-to-last event span: just under the 20 s accumulated.
    assert all(19.9 < d <= 20.0 for d in durations)
    for a, b in zip(from_files, mem, strict=True):
        assert np.array_equal(a, b)
    beta = get_preset("evk1-vga").pixel.noise_exponent
    ra = calibrate_frames(from_files, flat, spec, size, truth, durations, beta=beta)
    rb = calibrate_frames(mem, flat, spec, size, truth, durations, beta=beta)
    assert ra["intrinsics"] == rb["intrinsics"] and ra["rms_px"] == rb["rms_px"]
    assert ra["flat_field"] and ra["rms_px"] < 0.2


def test_recordings_with_flat_field_files(tmp_path) -> None:
    from evgrasp.envs.experiment_scenes import INK_BLACK, PAPER_WHITE
    from evgrasp.perception.events import EventEmulator

    views = tmp_path / "views"
    views.mkdir()
    simulate_intrinsic_captures(5, 8, 20.0, Board(), raw_dir=views, quiet=True, flat_seconds=1.0)
    # The same sensor (same seed) recording a black and a white sheet in the scene's light
    # (ambient 0.15 + diffuse 0.7 of the calibration scene's key light).
    em = EventEmulator(seed=8)
    flats = {}
    for name, reflectance in (("black", INK_BLACK), ("white", PAPER_WHITE)):
        img = np.full(em.shape, 0.85 * reflectance, np.float32)
        em.reset(img)
        flats[name] = tmp_path / f"{name}.raw"
        write_events(flats[name], em.static(img, 30.0), 640, 480)
    out = tmp_path / "calib.yaml"
    proc = run_cli("calibrate", "--recordings", str(views), "--flat-dark", str(flats["black"]),
                   "--flat-bright", str(flats["white"]), "--out", str(out), "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    assert r["flat_field"] and r["n_views"] == 5 and len(r["files"]) == 5
    assert r["rms_px"] < 0.2 and out.exists()
    # Swapped flats are refused with a message naming both files.
    proc = run_cli("calibrate", "--recordings", str(views), "--flat-dark", str(flats["white"]),
                   "--flat-bright", str(flats["black"]))  # fmt: skip
    assert proc.returncode == 2 and "white.raw" in proc.stderr and "swapped" in proc.stderr


def test_flat_field_checks_its_captures() -> None:
    rng = np.random.default_rng(3)
    dark = rng.poisson(40.0, (2, 48, 64))
    bright = rng.poisson(4.0, (2, 48, 64))
    flat = FlatField.from_counts(dark, bright, 20.0, 10.0)
    low, high = flat.levels(5.0)
    assert low.shape == high.shape == (48, 64)
    assert low.mean() == pytest.approx(bright.sum(axis=0).mean() / 2, rel=1e-9)
    assert high.mean() == pytest.approx(dark.sum(axis=0).mean() / 4, rel=1e-9)
    with pytest.raises(PerceptionError, match="swapped"):
        FlatField.from_counts(bright, dark, 20.0, 20.0)
    with pytest.raises(PerceptionError, match="shape"):
        FlatField.from_counts(dark, bright[:, :10], 20.0, 20.0)
    with pytest.raises(PerceptionError, match="durations"):
        FlatField.from_counts(dark, bright, 0.0, 20.0)
    with pytest.raises(PerceptionError, match="accumulation time"):
        detect_views([dark], Board(), "extra", flat)
    with pytest.raises(PerceptionError, match="flat field is 64x48"):
        detect_views([np.zeros((480, 640))], Board(), "extra", flat, [20.0])


def test_bad_recordings_are_clear_errors(tmp_path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    proc = run_cli("calibrate", "--recordings", str(empty), "--out", str(tmp_path / "c.yaml"))
    assert proc.returncode == 2 and "no event recordings" in proc.stderr
    rng = np.random.default_rng(0)
    noise = tmp_path / "noise"
    noise.mkdir()
    for i in range(4):
        n = 2000
        ev = make_events(np.sort(rng.integers(0, 1_000_000, n)), rng.integers(0, 640, n),
                         rng.integers(0, 480, n), rng.integers(0, 2, n))  # fmt: skip
        write_events(noise / f"pose_{i}.raw", ev, 640, 480)
    proc = run_cli("calibrate", "--recordings", str(noise), "--out", str(tmp_path / "c.yaml"))
    assert proc.returncode == 2 and "pose_0.raw" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "c.yaml").exists()
    write_events(noise / "small.raw", make_events([1, 2], [1, 2], [1, 2], [0, 1]), 320, 240)
    proc = run_cli("calibrate", "--recordings", str(noise))
    assert proc.returncode == 2 and "different resolutions" in proc.stderr
    proc = run_cli("calibrate", "--recordings", str(tmp_path / "missing.raw"))
    assert proc.returncode == 2 and "missing.raw" in proc.stderr
    views = tmp_path / "views"
    views.mkdir()
    (noise / "pose_0.raw").rename(views / "pose_0.raw")
    f1, f2, small = (str(noise / n) for n in ("pose_1.raw", "pose_2.raw", "small.raw"))
    proc = run_cli("calibrate", "--recordings", str(views), "--flat-dark", f1)
    assert proc.returncode == 2 and "--flat-bright" in proc.stderr
    proc = run_cli(
        "calibrate", "--recordings", str(views), "--flat-dark", small, "--flat-bright", f1
    )
    assert proc.returncode == 2 and "different resolutions" in proc.stderr
    out = str(tmp_path / "c.yaml")
    proc = run_cli("calibrate", "--recordings", str(views), "--flat-dark", f1, "--flat-bright", f2,
                   "--out", out)  # fmt: skip
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert not (tmp_path / "c.yaml").exists()


def test_yaml_reader_rejects_other_files(tmp_path) -> None:
    from evgrasp.perception.errors import PerceptionError

    bad = tmp_path / "bad.yaml"
    fs = cv2.FileStorage(str(bad), cv2.FILE_STORAGE_WRITE)
    fs.write("something", 1)
    fs.release()
    with pytest.raises(PerceptionError, match="camera_matrix"):
        read_opencv_yaml(bad)
    with pytest.raises(PerceptionError, match="does not exist"):
        read_opencv_yaml(tmp_path / "none.yaml")


def test_calibration_yaml_round_trip_and_ros_camera_info(tmp_path) -> None:
    from evgrasp.core.camera import CameraModel
    from evgrasp.perception.calibration_io import (
        read_opencv_yaml,
        read_rms,
        write_opencv_yaml,
        write_ros_camera_info,
    )

    intr = CameraModel(640, 480, 552.1, 568.2, 311.3, 251.4, 0.0, 0.021, -0.238)
    T = np.eye(4)
    T[:3, 3] = [0.01, -0.02, 0.03]
    path = write_opencv_yaml(tmp_path / "calib.yaml", intr, 640, 480, 0.045, T)
    back, w, h, T_back = read_opencv_yaml(path)
    assert (w, h) == (640, 480) and read_rms(path) == pytest.approx(0.045)
    assert back.as_dict() == pytest.approx(intr.as_dict(), abs=1e-9)
    assert np.allclose(T_back, T)
    ros = write_ros_camera_info(tmp_path / "camera_info.yaml", intr, 640, 480).read_text()
    assert "image_width: 640" in ros and "plumb_bob" in ros and "552.1" in ros
