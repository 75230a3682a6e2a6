"""Transparent-cube detection and localisation (small versions of the acceptance checks)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from test_cli import run_cli

from evgrasp.jobs.detect import run_sim
from evgrasp.perception.cube_detection import detect_cube


@pytest.mark.parametrize("window", [2.0, 10.0, 20.0])
def test_randomized_trials_detect_and_localise(window: float) -> None:
    r = run_sim(6, seed=11, window=window, empty_trials=3, quiet=True)
    assert r["detected"] == 6, r["failures"]
    assert r["false_positives"] == 0
    if window < 10.0:
        # In the thesis lab's light a 2 s frame is sparse: found every time, but a cube at
        # the sponge's edge may be placed a few mm off (the accuracy targets hold from 10 s).
        return
    assert r["position_error_mm"]["median"] <= 2.0 and r["position_error_mm"]["max"] <= 5.0
    assert r["yaw_error_deg"]["median"] <= 1.0 and r["yaw_error_deg"]["max"] <= 3.0
    assert r["false_positives"] == 0


def test_bad_frames_are_not_found_never_raise() -> None:
    h, w = 480, 640
    cases = {
        "empty": np.zeros((h, w)),
        "saturated": np.full((2, h, w), 50),
        "nan": np.full((h, w), np.nan),
        "tiny": np.ones((4, 4)),
    }
    for name, frame in cases.items():
        det = detect_cube(frame, 2.0)
        assert not det.found and det.reason, name
    det = detect_cube(np.random.default_rng(0).poisson(2.0, (240, 320)), 2.0, shape=(480, 640))
    assert not det.found and "expected 640x480" in det.reason
    assert not detect_cube("not a frame", 2.0).found


def test_detect_cli_on_a_recording_and_bad_calibration(tmp_path) -> None:
    import mujoco

    from evgrasp.envs.observation import observation_pose, servo_to
    from evgrasp.envs.rendering import SceneRenderer
    from evgrasp.envs.scene import SceneOptions, build_scene, reset_home
    from evgrasp.perception.events import EventEmulator
    from evgrasp.perception.events.io import write_events

    model = build_scene(SceneOptions(cube_xy=(0.02, -0.01), cube_yaw=0.3))
    data = mujoco.MjData(model)
    reset_home(model, data)
    servo_to(model, data, observation_pose(model))
    renderer = SceneRenderer(model)
    radiance = renderer.radiance(data)
    renderer.close()
    em = EventEmulator(seed=1)
    em.reset(radiance)
    raw = write_events(tmp_path / "static.raw", em.static(radiance, 2.0), 640, 480)
    png = tmp_path / "annotated.png"
    proc = run_cli("detect", "--recording", str(raw), "--out", str(png), "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["found"] and abs(result["window_s"] - 2.0) < 0.01
    assert cv2.imread(str(png)).shape == (480, 640, 3)
    proc = run_cli("detect", "--sim", "--trials", "1", "--calib", str(tmp_path / "none.yaml"))
    assert proc.returncode == 2 and "none.yaml" in proc.stderr and "Traceback" not in proc.stderr


def test_hole_cut_by_the_sponge_edge_is_found() -> None:
    """A cube at the sponge's edge: its hole opens onto the (also event-poor) table."""
    rng = np.random.default_rng(3)
    h, w = 480, 640
    rate = np.full((h, w), 0.2)
    rate[100:380, 120:520] = 5.0  # the sponge
    box = cv2.boxPoints(((500.0, 240.0), (70.0, 70.0), 45.0))  # a corner beyond the right edge
    hole = np.zeros((h, w), np.uint8)
    cv2.fillConvexPoly(hole, np.round(box).astype(np.int32), 1)
    rate[hole > 0] = 0.3
    counts = rng.poisson(rate * 2.0)
    det = detect_cube(counts, 2.0, expected_area_px=4900.0, shape=(h, w))
    assert det.found, det.reason
    assert det.observable is not None
    inside = hole.astype(bool) & det.observable
    # The found hole covers the part of the cube that is visible against the sponge.
    assert (det.mask & inside).sum() > 0.8 * inside.sum()
    # The same hole well inside the sponge is not clipped.
    rate2 = np.full((h, w), 0.2)
    rate2[100:380, 120:520] = 5.0
    rate2[205:275, 300:370] = 0.3
    det2 = detect_cube(rng.poisson(rate2 * 2.0), 2.0, expected_area_px=4900.0, shape=(h, w))
    assert det2.found and not det2.clipped
