"""Static scene reconstruction: it recovers emulated pictures better than the baselines, uses a
flat field, estimates the illuminance, handles the HD sensor's non-monotone rate curve, detects
motion and flicker, and refuses bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from evgrasp.core.surface import PAPER_WHITE
from evgrasp.perception.errors import PerceptionError
from evgrasp.perception.events import EventEmulator, get_preset
from evgrasp.perception.events.types import make_events
from evgrasp.perception.reconstruct import baselines
from evgrasp.perception.reconstruct.metrics import affine_fit, psnr, scores, ssim
from evgrasp.perception.reconstruct.motion import detect_motion
from evgrasp.perception.reconstruct.reconstruction import (
    flat_field_gain,
    reconstruct,
    reconstruct_counts,
)

VGA = get_preset("evk1-vga")


def picture(rng: np.random.Generator, h: int = 480, w: int = 640) -> np.ndarray:
    """A test card: a gradient, discs and bars of several reflectances, smooth texture."""
    y, x = np.mgrid[0:h, 0:w] / np.array([h, w])[:, None, None]
    img = 0.08 + 0.8 * x
    for _ in range(8):
        cy, cx, r = rng.uniform(0.1, 0.9), rng.uniform(0.1, 0.9), rng.uniform(0.04, 0.15)
        img[(y - cy) ** 2 + ((x - cx) * w / h) ** 2 < r * r] = rng.uniform(0.05, 0.95)
    img[int(0.8 * h) :, : w // 2] = np.where((np.arange(w // 2) // 12) % 2, 0.1, 0.8)
    return np.clip(cv2.GaussianBlur(img.astype(np.float32), (0, 0), 1.0), 0.03, 1.0)


def emulate(truth, lux, duration, seed=0, preset=VGA):
    em = EventEmulator(preset, scene_lux=lux, seed=seed, distortion=False)
    em.reset(truth)
    return em, em.accumulate_static(truth, duration)


@pytest.fixture(scope="module")
def card() -> np.ndarray:
    return picture(np.random.default_rng(3))


def test_beats_both_baselines_and_improves_with_time(card) -> None:
    em, c2 = emulate(card, 30.0, 2.0)
    c10 = c2 + em.accumulate_static(card, 8.0)
    r2 = reconstruct_counts(c2, 2.0, VGA, lux=30.0)
    r10 = reconstruct_counts(c10, 10.0, VGA, lux=30.0)
    ours = scores(r10.reflectance, card)
    acc = baselines.best_blur(baselines.accumulation(c10), card)[2]
    inv = baselines.best_blur(baselines.curve_inversion(c10, 10.0, VGA, 30.0), card)[2]
    assert ours["psnr_db"] > acc["psnr_db"] + 6
    assert ours["psnr_db"] > inv["psnr_db"] + 0.5 and ours["ssim"] > inv["ssim"] + 0.03
    assert ours["psnr_db"] > scores(r2.reflectance, card)["psnr_db"] + 1
    assert r10.reflectance.shape == card.shape and np.all(r10.sigma > 0)


def test_flat_field_helps_and_lux_is_estimated(card) -> None:
    em = EventEmulator(VGA, scene_lux=30.0, seed=5, distortion=False)
    flats = []
    for level in (0.1, 0.8):
        flat = np.full_like(card, level)
        em.reset(flat)
        flats.append((em.accumulate_static(flat, 20.0), 20.0))
    em.reset(card)
    counts = em.accumulate_static(card, 10.0)
    plain = scores(reconstruct_counts(counts, 10.0, VGA, lux=30.0).reflectance, card)
    gain = flat_field_gain(flats)
    flat = scores(reconstruct_counts(counts, 10.0, VGA, lux=30.0, gain=gain).reflectance, card)
    # +0.2-0.4 dB on this smooth card over seeds 5-7 (+1.4 dB on natural photos at 30 lux, 10 s:
    # `evgrasp reconstruct --sim`); a flat field that did nothing would give +0.
    assert flat["psnr_db"] > plain["psnr_db"] + 0.15
    est = reconstruct_counts(counts, 10.0, VGA)
    # The card's brightest is 0.88, taken as paper white (0.85): about 30 * 0.88 / 0.85 lux.
    assert est.lux_estimated and est.light.found and 30.0 / 1.35 < est.lux < 30.0 * 1.35
    assert abs(np.quantile(est.reflectance, 0.995) - PAPER_WHITE) < 0.08


def test_hd_sensor_non_monotone_curve_keeps_dark_below_bright() -> None:
    hd = get_preset("prophesee-hd")
    truth = np.full((hd.height, hd.width), 0.9, np.float32)
    truth[:, : hd.width // 2] = 0.05  # both sides of the rate peak at 30 lux
    _, counts = emulate(truth, 30.0, 20.0, preset=hd)
    r = reconstruct_counts(counts, 20.0, hd, lux=30.0)
    left, right = r.reflectance[:, 40 : hd.width // 2 - 40], r.reflectance[:, hd.width // 2 + 40 :]
    assert np.median(left) < 0.5 * np.median(right)
    assert r.dark_branch_pixels > 0.3 * left.size


def test_motion_and_flicker_are_detected(card) -> None:
    em = EventEmulator(VGA, scene_lux=30.0, seed=1, distortion=False)
    em.reset(card)
    static = np.concatenate(list(em.static(card, 2.0)))
    report = detect_motion(static, (480, 640))
    assert report.moving_fraction == 0 and not report.flicker and report.checked_blocks > 1000
    rng = np.random.default_rng(0)
    # A bar sweeping across: bursts of events moving from block to block.
    t = np.sort(rng.integers(0, 2_000_000, 300_000))
    x = np.clip((t / 2_000_000 * 600 + rng.normal(0, 3, t.size)).astype(int), 0, 639)
    y = rng.integers(100, 300, t.size)
    moving = make_events(t, x, y, rng.integers(0, 2, t.size))
    both = np.concatenate([static, moving])
    both = both[np.argsort(both["t"], kind="stable")]
    assert detect_motion(both, (480, 640)).moving_fraction > 0.1
    # A light flickering: every pixel's events bunched in the same half-periods.
    keep = ((static["t"] // 125_000) % 2 == 0) | (rng.random(len(static)) < 0.2)
    flick = detect_motion(static[keep], (480, 640))
    assert flick.flicker and "flickers" in flick.warning()


def test_real_sample_is_reported_as_moving(evt2_sample) -> None:
    from evgrasp.perception.events.io import read_events

    ev, _ = read_events(evt2_sample)
    r = reconstruct(ev, VGA)
    assert r.motion.moving_fraction > 0.5 and "not static" in r.warnings[0]


def test_bad_input_is_refused(card) -> None:
    _, counts = emulate(card, 30.0, 1.0)
    with pytest.raises(PerceptionError, match="too short"):
        reconstruct_counts(counts, 0.01, VGA)
    with pytest.raises(PerceptionError, match="preset 'prophesee-hd' is 1280x720"):
        reconstruct_counts(counts, 1.0, get_preset("prophesee-hd"))
    with pytest.raises(PerceptionError, match="no events"):
        reconstruct_counts(np.zeros_like(counts), 1.0, VGA)
    with pytest.raises(PerceptionError, match="no events in the window"):
        reconstruct(make_events([5, 6], [1, 2], [1, 2], [1, 0]), VGA, window=(100, 200))


def test_metrics() -> None:
    rng = np.random.default_rng(0)
    truth = rng.random((64, 64))
    assert psnr(truth, truth) == float("inf") and ssim(truth, truth) == pytest.approx(1.0)
    assert np.allclose(affine_fit(3 * truth - 1, truth), truth)  # the fit undoes gain + offset
    noisy = np.clip(truth + rng.normal(0, 0.1, truth.shape), 0, 1)
    assert 19 < psnr(noisy, truth) < 21


def test_cli_round_trip_emulate_then_reconstruct(tmp_path, card) -> None:
    png = tmp_path / "card.png"
    cv2.imwrite(str(png), np.round(card * 255).astype(np.uint8))
    rec = tmp_path / "rec.npz"
    cli = [sys.executable, "-m", "evgrasp.cli"]
    done = subprocess.run(
        [
            *cli,
            "emulate",
            str(png),
            "--duration",
            "10",
            "--lux",
            "30",
            "--out",
            str(rec),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    out = tmp_path / "back.png"
    done = subprocess.run(
        [*cli, "reconstruct", str(rec), "--out", str(out), "--lux", "30", "--json"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.splitlines()[-1])
    assert result["static"] and not result["lux_estimated"] and result["events"] > 0
    back = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert back.dtype == np.uint16 and back.shape == (480, 640)
    saved = np.load(tmp_path / "back.npz")
    assert set(saved.files) == {"reflectance", "sigma", "scale_px", "motion"}
    # The emulator distorts the picture (lens): compare through the same distortion.
    em = EventEmulator(VGA, scene_lux=30.0)
    distorted = cv2.remap(card, *em._maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    r = np.corrcoef(back.astype(float).ravel(), distorted.ravel())[0, 1]
    assert r > 0.95 and scores(back / 65535.0, distorted)["psnr_db"] > 24
    bad = subprocess.run(
        [*cli, "reconstruct", str(rec), "--out", str(out), "--window", "12:14"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert bad.returncode == 2 and "no events in the window" in bad.stderr
