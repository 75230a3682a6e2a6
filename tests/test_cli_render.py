"""The README's main job for now: ``evgrasp render`` writes PNGs from both cameras."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "evgrasp.cli", *args], capture_output=True, text=True, timeout=300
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
