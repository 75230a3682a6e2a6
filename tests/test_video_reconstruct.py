"""``reconstruct --video``: the static frame as the start of an event video, and its baselines."""

from __future__ import annotations

import argparse
import subprocess
import sys

import cv2
import numpy as np
import pytest

from evgrasp.perception.events import get_preset
from evgrasp.perception.events.emulator import EventEmulator
from evgrasp.perception.events.io import write_events
from evgrasp.perception.events.video import emulate_frames


def small_preset(w: int = 96, h: int = 72):
    return get_preset("evk1-vga").with_(width=w, height=h, cx=w / 2, cy=h / 2, k1=0.0, k2=0.0)


def picture(seed: int, h: int = 200, w: int = 260) -> np.ndarray:
    """A smooth random picture as print reflectance (blobs at two scales)."""
    rng = np.random.default_rng(seed)
    img = sum(cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), s) * s
              for s in (2.0, 6.0))  # fmt: skip
    img = (img - img.mean()) / img.std()
    return (0.04 + 0.8 / (1.0 + np.exp(-3.0 * img))).astype(np.float32)  # sharp-edged blobs


def test_video_beats_the_flat_filter_and_the_held_frame() -> None:
    """Small version of the acceptance check: still 6 s, then a pan."""
    from evgrasp.jobs.reconstruct_video import simulate_video

    r = simulate_video(
        picture(0), small_preset(), lux=30.0, static_s=6.0, motion_s=1.5, motion="pan",
        speed=12.0, zoom_rate=0.05, fps=25.0, seed=0,
    )  # fmt: skip
    m = {k: float(np.mean(v)) for k, v in r["psnr"].items()}
    assert len(r["t_s"]) == 37
    assert m["ours"] >= m["complementary_flat"] + 3.0, m
    assert m["ours"] >= m["static_held"] + 2.5, m
    # The held frame is as good at the start; the video keeps more of it at the end.
    assert r["psnr"]["ours"][-1] > r["psnr"]["static_held"][-1] + 2.0


def _recording(path, preset, static_s: float, motion_s: float, seed: int = 0) -> None:
    from evgrasp.jobs.reconstruct_video import MovingPicture

    scene = MovingPicture(picture(seed), preset_shape(preset), "pan", motion_s, 12.0, 0.0)
    em = EventEmulator(preset, scene_lux=30.0, seed=seed, distortion=False)
    n = round(motion_s * 50)
    chunks = emulate_frames(em, (scene.frame(k / 50) for k in range(n + 1)), 50.0,
                            static_s=static_s)  # fmt: skip
    write_events(path, chunks, preset.width, preset.height)


def preset_shape(preset) -> tuple[int, int]:
    return preset.height, preset.width


def _args(rec, out, **kw) -> argparse.Namespace:
    base = {"recording": str(rec), "video": str(out), "fps": 25.0, "lux": None,
            "static_window": None, "json": True, "quiet": True}  # fmt: skip
    return argparse.Namespace(**{**base, **kw})


def test_recording_to_video_finds_the_static_part(tmp_path) -> None:
    from evgrasp.jobs.reconstruct_video import run_recording

    preset = small_preset()
    rec = tmp_path / "rec.npz"
    _recording(rec, preset, static_s=4.0, motion_s=1.0)
    res = run_recording(_args(rec, tmp_path / "v.mp4", lux=[30.0]), preset)
    lo, hi = res["static_window_s"]
    assert lo == 0.0 and 3.5 <= hi <= 4.0, res
    assert res["from_static"] and res["static_window_detected"]
    with np.load(tmp_path / "v.npz") as z:
        frames, t = z["frames"], z["t_s"]
    assert frames.dtype == np.float32 and frames.shape[1:] == (72, 96)
    assert len(frames) == len(t) == res["frames"]
    assert np.allclose(np.diff(t), 0.04, atol=1e-5) and t[0] == pytest.approx(hi)
    cap = cv2.VideoCapture(str(tmp_path / "v.mp4"))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == len(frames)
    # The given window gives the same start.
    res2 = run_recording(_args(rec, tmp_path / "w.mp4", lux=[30.0], static_window="0:3.5"), preset)
    assert res2["static_window_s"] == [0.0, 3.5] and not res2["static_window_detected"]
    # ``--lux`` as the parser gives it (a list, as ``--sim`` takes several): one value only.
    from evgrasp.core.errors import UsageError

    with pytest.raises(UsageError, match="one illuminance"):
        run_recording(_args(rec, tmp_path / "x.mp4", lux=[30.0, 300.0]), preset)


def test_moving_from_the_start_says_so_and_starts_flat(tmp_path) -> None:
    from evgrasp.jobs.reconstruct_video import run_recording
    from evgrasp.perception.reconstruct.video import FLAT_LEVEL

    preset = small_preset()
    rec = tmp_path / "rec.npz"
    _recording(rec, preset, static_s=0.0, motion_s=1.5)
    res = run_recording(_args(rec, tmp_path / "v.mp4", lux=[30.0]), preset)
    assert not res["from_static"] and res["static_window_s"] is None
    assert any("no static part" in w for w in res["warnings"])
    with np.load(tmp_path / "v.npz") as z:
        assert np.allclose(z["frames"][0], FLAT_LEVEL)


def test_recording_without_geometry_is_one_line(tmp_path) -> None:
    ev = np.zeros(50, dtype=[("t", "<i8"), ("x", "<u2"), ("y", "<u2"), ("p", "u1")])
    ev["t"] = np.arange(50) * 100
    ev["x"] = np.arange(50) % 7
    from evgrasp.perception.events.types import EVENT_DTYPE

    write_events(tmp_path / "full.raw", ev.astype(EVENT_DTYPE), 640, 480)
    data = (tmp_path / "full.raw").read_bytes()
    body = data.split(b"% end\n", 1)[1]
    (tmp_path / "bare.raw").write_bytes(b"% evt 2.0\n" + body)
    proc = subprocess.run(
        [sys.executable, "-m", "evgrasp.cli", "reconstruct", "bare.raw", "--video", "v.mp4",
         "--fps", "25"], capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 2
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("evgrasp: error")]
    assert len(errors) == 1 and "geometry" in errors[0], proc.stderr
    assert not (tmp_path / "v.mp4").exists() and not (tmp_path / "v.npz").exists()
