"""``evgrasp view``: MuJoCo's viewer on the randomized scene. Without a display it is one
line and exit 2, before any MuJoCo work (the display path itself needs a desktop)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evgrasp.jobs.view import OBJECT_KINDS, event_overlay

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux display rules")


def _view(tmp_path: Path, env: dict, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "evgrasp", "view", *args], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=120)  # fmt: skip


def _no_display() -> dict:
    return {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}


@linux
def test_view_without_a_display_is_one_line_exit_2(tmp_path: Path) -> None:
    out = _view(tmp_path, _no_display(), "--object", "cube")
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr
    assert lines[0].startswith("evgrasp: error:") and "display" in lines[0]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


@linux
def test_view_with_a_display_glfw_cannot_open_is_one_line_exit_2(tmp_path: Path) -> None:
    env = {**_no_display(), "DISPLAY": ":65000"}  # no X server listens there
    out = _view(tmp_path, env)
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip().splitlines() == [
        "evgrasp: error: evgrasp view cannot open the display ':65000' (GLFW init failed)"
    ]


def test_view_object_choices_come_from_one_list(tmp_path: Path) -> None:
    from evgrasp.envs.objects import CHOICES

    assert OBJECT_KINDS == CHOICES  # the viewer offers the whole object set
    out = _view(tmp_path, _no_display(), "--object", "no-such-object")
    assert out.returncode == 2 and "invalid choice" in out.stderr
    for kind in OBJECT_KINDS:
        assert kind in out.stderr


@pytest.mark.parametrize(("flag", "value"), [("--window", "-1"), ("--duration", "nan")])
def test_view_bad_numbers_are_one_line_exit_2(tmp_path: Path, flag: str, value: str) -> None:
    out = _view(tmp_path, os.environ.copy(), flag, value)
    assert out.returncode == 2 and out.stderr.strip().splitlines() == [
        f"evgrasp: error: {flag} must be "
        + ("in [0, 60] s" if flag == "--window" else ">= 0 s")
        + f", got {float(value)}"
    ]


def test_event_overlay_is_the_count_picture() -> None:
    counts = np.zeros((2, 480, 640), np.int32)
    counts[0, :, :320] = 5  # left half fired
    img = event_overlay(counts, width=320)
    assert img.shape == (240, 320, 3) and img.dtype == np.uint8
    inner = img[4:-4, 4:-4, 0]
    assert inner[:, :150].max() == 0 and inner[:, 170:].min() == 255


@linux
def test_view_opens_and_closes_on_a_virtual_display(tmp_path: Path) -> None:
    """The real viewer path (scene, event image, passive viewer, clean exit) on Xvfb."""
    import shutil

    if shutil.which("xvfb-run") is None:
        pytest.skip("xvfb-run is not installed (apt-get install xvfb)")
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x960x24", sys.executable, "-m", "evgrasp",
           "view", "--duration", "0.5", "--window", "0.2"]  # fmt: skip
    out = subprocess.run(cmd, cwd=tmp_path, env=_no_display(), capture_output=True, text=True,
                         timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    assert "Traceback" not in out.stderr and not (tmp_path / "MUJOCO_LOG.TXT").exists()
