"""``evgrasp emulate --json`` names the sensor-plane lux of the picture's white: white paper
(reflectance 0.85, what a white PNG prints as) and an ideal white diffuser (1.0)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from evgrasp.core.surface import PAPER_WHITE
from evgrasp.perception.events.cli import load_surface_png
from evgrasp.perception.events.preset_file import get_preset
from evgrasp.perception.events.radiometry import photoelectron_rate


def _emulate(tmp_path: Path, png: Path, lux: float, *extra: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-m", "evgrasp", "emulate", str(png), "--duration", "0.05",
         "--lux", str(lux), "--out", str(tmp_path / "ev.npz"), "--quiet", "--json", *extra],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("linear", [False, True])
def test_emulate_reports_the_sensor_lux_of_paper_and_ideal_white(tmp_path, linear) -> None:
    png = tmp_path / "white.png"
    cv2.imwrite(str(png), np.full((48, 64), 255, np.uint8))
    lux = 500.0
    result = _emulate(tmp_path, png, lux, *(["--linear"] if linear else []))
    optics = get_preset("evk1-vga").optics
    ideal = lux * optics.transmission / (4 * optics.f_number**2)  # the camera equation
    assert result["sensor_lux_ideal_white"] == pytest.approx(ideal, rel=1e-12)
    assert result["sensor_lux_paper_white"] == pytest.approx(PAPER_WHITE * ideal, rel=1e-12)
    assert "sensor_lux_white" not in result  # the ambiguous name is gone
    assert result["picture_white"] == ("ideal" if linear else "paper")
    # What the emulator puts on the sensor for this white picture is the named one.
    surface = load_surface_png(str(png), 640, 480, linear=linear)
    rate = photoelectron_rate(surface, lux, optics, dark_current=0.0)
    at_sensor = float(np.median(rate)) / optics.electrons_per_lux
    named = result[f"sensor_lux_{result['picture_white']}_white"]
    assert at_sensor == pytest.approx(named, rel=1e-5)
