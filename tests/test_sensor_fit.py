"""The sensor model against measurements: surface model, preset files, recording statistics,
``sensor fit`` parameter recovery and ``sensor check`` prediction (small versions of the
acceptance checks; ``scripts/sensor_fit_recovery.py`` runs the full one)."""

from __future__ import annotations

import dataclasses
import itertools
import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_cli import run_cli

from evgrasp.core.surface import INK_FLOOR, PAPER_WHITE, print_reflectance, print_values
from evgrasp.perception.events import (
    EventEmulator,
    EventError,
    get_preset,
    load_preset,
    write_preset,
)
from evgrasp.perception.events.io import write_events
from evgrasp.perception.events.recording_stats import gather, grouped_median, static_check
from evgrasp.perception.events.types import make_events

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import gen3_noise_recordings as gen3
import sensor_fit_recovery as recovery

GEN3 = Path(__file__).resolve().parents[2] / "shared" / "data" / "gen3_noise"
needs_gen3 = pytest.mark.skipif(
    not all((GEN3 / f"noise_{p}_{t}.npy").is_file() for p in ("pos", "neg") for t in gen3.LEVELS),
    reason="../shared/data/gen3_noise/ not present",
)


def small_base(w: int = 160, h: int = 120):
    vga = get_preset("evk1-vga")
    s = w / vga.width
    return vga.with_(name="small", width=w, height=h, fx=vga.camera.fx * s, fy=vga.camera.fy * s,
                     cx=(w - 1) / 2, cy=(h - 1) / 2, k1=0.0, k2=0.0)  # fmt: skip


# ---------------------------------------------------------------------------- surface model
def test_print_values_are_srgb_between_ink_and_paper() -> None:
    v = np.linspace(0, 1, 256)
    rho = print_reflectance(v)
    assert rho[0] == pytest.approx(INK_FLOOR) and rho[-1] == pytest.approx(PAPER_WHITE)
    assert np.all(np.diff(rho) > 0)
    # A print of value 25 reflects about the ink's floor plus 1 % (sRGB), not 10 %.
    assert print_reflectance(np.array(25 / 255)) == pytest.approx(0.048, abs=0.002)
    # Mid gray (sRGB 128) is ~22 % linear, far below the 50 % a linear reading gives.
    assert 0.2 < print_reflectance(np.array(0.5)) < 0.25
    assert np.allclose(print_values(rho), v, atol=1e-5)
    lin = np.array([-0.1, 0.3, 1.2])
    assert np.allclose(print_reflectance(lin, linear=True), [0.0, 0.3, 1.0])


def test_emulate_srgb_ramp_at_300_lux(tmp_path) -> None:
    """Acceptance: a 25..235 sRGB gray ramp at 300 lux, Spearman <= -0.9, dark/bright >= 5x."""
    from evgrasp.jobs.experiments import spearman

    levels = np.linspace(25, 235, 12).round().astype(np.uint8)
    img = np.repeat(np.repeat(levels[None, :], 480, 0), 640 // 12 + 1, 1)[:, :640]
    png = tmp_path / "ramp.png"
    cv2.imwrite(str(png), img)
    out = tmp_path / "ramp.npz"
    proc = run_cli("emulate", str(png), "--duration", "10", "--lux", "300", "--out", str(out),
                   "--json", "--quiet")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    d = np.load(out)
    counts = np.zeros((480, 640))
    np.add.at(counts, (d["y"], d["x"]), 1)
    band = 640 // 12 + 1
    rates = [counts[:, k * band + 5 : (k + 1) * band - 5].mean() for k in range(12)]
    assert spearman(levels, rates) <= -0.9
    assert rates[0] / rates[-1] >= 5.0
    assert json.loads(proc.stdout.strip().splitlines()[-1])["linear"] is False


# ----------------------------------------------------------------------------- preset files
def test_preset_file_round_trip_and_every_command_reads_it(tmp_path) -> None:
    p = dataclasses.replace(get_preset("evk1-vga"), name="mine", sensor_seed=4,
                            hot_pixels=((3, 4, 25.0), (600, 470, 31.5)))  # fmt: skip
    path = tmp_path / "mine.toml"
    write_preset(path, p, "evk1-vga", {"note": "test"})
    q = load_preset(path)
    assert q == p
    assert get_preset(str(path)) == p
    em = EventEmulator(str(path), seed=0)
    assert em.sensor.hot[4, 3] == 25.0 and em.sensor.hot[470, 600] == 31.5
    assert np.count_nonzero(em.sensor.hot) == 2
    # The same sensor every run (the camera's seed), whatever the noise seed.
    assert np.array_equal(EventEmulator(q, seed=1).sensor.gain, em.sensor.gain)
    img = tmp_path / "gray.png"
    cv2.imwrite(str(img), np.full((48, 64), 90, np.uint8))
    proc = run_cli("emulate", str(img), "--duration", "0.2", "--lux", "100", "--preset",
                   str(path), "--out", str(tmp_path / "e.npz"), "--json", "--quiet")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1])["preset"] == "mine"
    import gymnasium as gym

    import evgrasp  # noqa: F401  (registers the env)

    env = gym.make("evgrasp/TransparentCubeGrasp-v0", obs_mode="events", preset=str(path))
    try:
        assert env.unwrapped.emulator.preset.name == "mine"
    finally:
        env.close()


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[preset]\nbase = 'nope'\n", "nope"),
        ("[preset]\n[pixel]\ntheta_onn = 0.2\n", "pixel.theta_onn"),
        ("[preset]\n[pixel]\ntheta_on = 'x'\n", "pixel.theta_on"),
        ("[preset]\n[pixel]\ntheta_on = -1.0\n", "theta_on"),
        ("[preset]\n[hot_pixels]\nx = [700]\ny = [1]\nrate_hz = [20.0]\n", "outside"),
        ("[preset]\n[camera]\nwidth = 0\n", "camera.width"),
        ("[preset\n", "not valid TOML"),
        ("[pixel]\ntheta_on = 0.2\n", "[preset]"),
    ],
)
def test_bad_preset_files_name_what_is_wrong(tmp_path, text, needle) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(EventError) as exc:
        load_preset(path)
    assert needle in str(exc.value) and str(path) in str(exc.value)


# ------------------------------------------------------------------------ recording stats
def test_gather_counts_intervals_and_refractory(tmp_path) -> None:
    em = EventEmulator(small_base(), scene_lux=2.0 / small_base().optics.sensor_fraction, seed=2,
                       distortion=False)  # fmt: skip
    white = np.ones(em.shape, np.float32)
    em.reset(white)
    ev = np.concatenate(list(em.static(white, 3.0)))
    stats = gather(np.array_split(ev, 7), em.shape)  # chunk borders must not matter
    counts = np.zeros((2, *em.shape), np.int64)
    np.add.at(counts, (1 - ev["p"].astype(int), ev["y"], ev["x"]), 1)
    assert np.array_equal(stats.counts, counts)
    idx = ev["y"].astype(np.int64) * em.shape[1] + ev["x"]
    order = np.lexsort((ev["t"], idx))
    same = idx[order][1:] == idx[order][:-1]
    assert stats.intervals.sum() == int((np.diff(ev["t"][order])[same] > 0).sum())
    # No same-pixel interval below the 1 ms refractory period.
    assert stats.short[:999].sum() == 0 and stats.short[1000:1100].sum() > 0
    assert static_check(stats).static


def test_grouped_median_is_smooth_in_the_rate() -> None:
    rng = np.random.default_rng(0)
    meds = [grouped_median(rng.poisson(mu, 200_000)) for mu in (0.3, 0.6, 1.2, 2.4, 4.8)]
    assert all(a < b for a, b in itertools.pairwise(meds))
    assert abs(grouped_median(rng.poisson(4.8, 200_000)) - 4.8) < 0.3  # a median, near the mean


def _synthetic(rate_of_t, seconds: float, rng: np.random.Generator, w=160, h=120) -> np.ndarray:
    """Events of independent pixels whose total rate follows ``rate_of_t`` [Hz], 1 ms bins."""
    t_bins = np.arange(0, seconds, 1e-3)
    n = rng.poisson(rate_of_t(t_bins) * 1e-3)
    t = np.repeat(t_bins, n) + rng.random(n.sum()) * 1e-3
    t.sort()
    return make_events((t * 1e6).astype(np.int64), rng.integers(0, w, t.size),
                       rng.integers(0, h, t.size), rng.random(t.size) < 0.6)  # fmt: skip


def test_static_check_finds_flicker_and_motion() -> None:
    rng = np.random.default_rng(1)
    steady = _synthetic(lambda t: np.full_like(t, 20_000.0), 6.0, rng)
    assert static_check(gather([steady], (120, 160))).static
    flicker = _synthetic(lambda t: 20_000.0 * (1 + 0.3 * np.sin(2 * np.pi * 100 * t)), 6.0, rng)
    chk = static_check(gather([flicker], (120, 160)))
    assert not chk.static and chk.flicker_hz == pytest.approx(100.0, abs=1.0)
    starts = np.sort(rng.uniform(0, 6.0, 5))  # something moving now and then

    def moving(t):
        return 20_000.0 + 4e5 * np.any(np.abs(t[:, None] - starts[None]) < 0.03, axis=1)

    bursts = _synthetic(moving, 6.0, rng)
    chk = static_check(gather([bursts], (120, 160)))
    assert not chk.static and "motion" in chk.reason


# ---------------------------------------------------------------------- fit and prediction
@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """One random camera at 160 x 120: two lit levels and a dark recording, fitted by the
    command-line tool, and a third level for the prediction."""
    d = tmp_path_factory.mktemp("fit")
    base = small_base()
    write_preset(d / "base.toml", base, "evk1-vga")
    cam = recovery.random_camera(base, np.random.default_rng([5, 0]), 77)
    recs = []
    for k, lux in enumerate(recovery.LEVELS):
        path = d / f"{lux:g}.raw"
        em = recovery.record(cam, lux, 30.0, path, seed=k)
        recs.append(f"{path}:{lux}")
    recovery.record(cam, 0.0, 1.0, d / "dark.raw", seed=8)
    recovery.record(cam, recovery.THIRD, 30.0, d / "third.raw", seed=9)
    out = d / "cam.toml"
    proc = run_cli("sensor", "fit", *recs, "--dark", str(d / "dark.raw"), "--sensor-lux",
                   "--base-preset", str(d / "base.toml"), "--out", str(out), "--json",
                   "--quiet")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return d, cam, em, json.loads(proc.stdout.strip().splitlines()[-1]), out


def test_fit_recovers_the_camera(fitted) -> None:
    _, cam, em, fit, out = fitted
    truth = recovery.truth_values(cam.pixel)
    # What these recordings cannot pin (the light-driven leak's spread and its silent pixels
    # when that leak is small at 1000 lux) is held, with what would identify it.
    assert set(fit["held"]) <= {"leak_photo_sigma", "photo_silent_fraction", "tail_sigma"}
    assert all(h["identify_with"] and h["reason"] for h in fit["held"].values())
    # The dark leak shares the fast pixels with the tail population (a few hundred pixels
    # here): 15 % and 30 %.
    tol = {"noise_bandwidth_max": 0.10, "noise_exponent": 0.10, "theta_ratio": 0.10,
           "leak_rate": 0.15, "leak_photo": 0.10, "tail_fraction": 0.30, "tail_rate": 0.30,
           "tail_sigma": 0.35}  # fmt: skip
    for k in ("noise_bandwidth_max", "noise_exponent", "theta_ratio", "leak_rate", "leak_photo",
              "noise_gain_sigma", "leak_sigma", "tail_fraction", "tail_rate"):  # fmt: skip
        assert fit["fitted"][k] == pytest.approx(truth[k], rel=tol.get(k, 0.20)), k
    # Every fitted parameter carries its 90 % interval, and the truth is near it.
    ci = fit["uncertainty"]["interval_90"]
    for k in truth:
        if k in ci:
            lo, hi = ci[k]
            assert lo <= fit["fitted"][k] <= hi and hi / lo < 4.0, (k, lo, hi)
    assert fit["fitted"]["refractory"] == pytest.approx(1e-3, abs=5e-6)
    true_hot = {(int(x), int(y)) for y, x in zip(*np.nonzero(em.sensor.hot), strict=True)}
    found = {(x, y) for x, y, _ in load_preset(out).hot_pixels}
    assert true_hot and len(true_hot & found) >= 0.95 * len(true_hot)
    assert Path(fit["report"]).is_file() and cv2.imread(fit["report"]) is not None


def test_check_predicts_a_level_the_fit_did_not_see(fitted) -> None:
    d, _, _, _, out = fitted
    proc = run_cli("sensor", "check", "--preset", str(out), f"{d / 'third.raw'}:{recovery.THIRD}",
                   "--sensor-lux", "--json", "--quiet")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(r["predicted"]) == set(r["measured"])
    keys = {"median_on_hz", "median_off_hz", "on_fraction", "rate_percentiles_hz",
            "active_fraction"}  # fmt: skip
    assert keys <= set(r["measured"])
    assert r["predicted"]["median_on_hz"] == pytest.approx(r["measured"]["median_on_hz"], rel=0.1)
    # OFF is ~0.001 Hz at 30 lux (0.03 events per pixel in 30 s): 15 %.
    assert r["predicted"]["median_off_hz"] == pytest.approx(
        r["measured"]["median_off_hz"], rel=0.15
    )
    assert abs(r["predicted"]["on_fraction"] - r["measured"]["on_fraction"]) <= 0.03
    # The 90 % intervals contain what was measured and are informative.
    assert set(r["within_interval"]) == {"mean_rate_hz", "active_fraction", "on_fraction"}
    assert all(r["within_interval"].values()), (r["predicted_interval"], r["measured"])
    lo, hi = r["predicted_interval"]["mean_rate_hz"]
    assert lo <= r["predicted"]["mean_rate_hz"] <= hi and hi / lo <= 3.0


def test_fit_refuses_bad_input(fitted, tmp_path) -> None:
    d, cam, *_ = fitted
    base = str(d / "base.toml")
    lit = f"{d / '3.raw'}:3"

    def fit(*args: str):
        return run_cli("sensor", "fit", *args, "--sensor-lux", "--base-preset", base,
                       "--out", str(tmp_path / "x.toml"), "--quiet")  # fmt: skip

    cases = {
        "REC:LUX": fit(str(d / "3.raw"), f"{d / '1000.raw'}:1000"),
        "not a number": fit(f"{d / '3.raw'}:bright", f"{d / '1000.raw'}:1000"),
        "same illuminance": fit(lit, f"{d / '1000.raw'}:3"),
        "does not exist": fit(lit, f"{d / 'none.raw'}:5"),
    }
    short = tmp_path / "short.raw"
    recovery.record(cam, 3.0, 2.0, short, seed=3)
    cases["needs >= 5"] = fit(f"{short}:30", f"{d / '1000.raw'}:1000")
    moving = tmp_path / "moving.raw"
    rng = np.random.default_rng(2)
    starts = np.sort(rng.uniform(0, 8.0, 6))
    burst = lambda t: 3e3 + 3e5 * np.any(np.abs(t[:, None] - starts[None]) < 0.03, axis=1)  # noqa: E731
    write_events(moving, [_synthetic(burst, 8.0, rng)], 160, 120)
    cases["not a static"] = fit(f"{moving}:30", f"{d / '1000.raw'}:1000")
    vga = tmp_path / "vga.raw"
    write_events(vga, [make_events(np.arange(10) * 10**6, np.arange(10), np.arange(10),
                                   np.ones(10, bool))], 640, 480)  # fmt: skip
    cases["geometry"] = fit(f"{vga}:30", f"{d / '1000.raw'}:1000")
    for needle, proc in cases.items():
        assert proc.returncode == 2, (needle, proc.stderr)
        assert needle in proc.stderr and "Traceback" not in proc.stderr, (needle, proc.stderr)
        assert len(proc.stderr.strip().splitlines()) <= 2, proc.stderr
    assert not (tmp_path / "x.toml").exists()


# ------------------------------------------------------------- a real sensor's statistics
def test_tail_silent_and_dead_pixels_are_drawn_after_the_rest() -> None:
    """The new populations keep every other per-pixel draw (same seed, same sensor)."""
    from evgrasp.perception.events.pixel import SensorInstance

    p = get_preset("evk1-vga").pixel
    q = dataclasses.replace(p, tail_fraction=0.05, tail_rate=1.5, tail_sigma=0.4, leak_max=5.0,
                            photo_silent_fraction=0.1, dead_fraction=0.01)  # fmt: skip
    a = SensorInstance.sample((200, 200), p, np.random.default_rng(3))
    b = SensorInstance.sample((200, 200), q, np.random.default_rng(3))
    assert np.array_equal(a.gain[b.gain > 1e-20], b.gain[b.gain > 1e-20])
    assert (b.gain < 1e-20).mean() == pytest.approx(0.01, abs=0.003)
    silent = (b.leak_photo == 0) & (b.gain > 1e-20)
    assert silent.mean() == pytest.approx(0.1, abs=0.01)
    extra = b.leak_dark - np.minimum(a.leak_dark, 5.0)
    tail = extra > 1e-9
    assert tail.mean() == pytest.approx(0.05, abs=0.006)
    assert np.median(extra[tail]) == pytest.approx(1.5, rel=0.1) and extra.max() <= 5.0


@needs_gen3
def test_gen3_recordings_read_the_histograms_as_published() -> None:
    """Read at bin centres, the measured histograms give 6.0 ON / 4.5 OFF Hz median at 0.1 lux
    (the published values the evk1-vga preset matches, +-15 %), and the built recording has
    them; at 3000 lux no OFF event."""
    ev = gen3.uniform_field(GEN3, "0.1lux", (40, 50), 5.0, seed=1)
    stats = gather([ev], (40, 50))
    med_on = grouped_median(stats.counts[0]) / stats.duration_s
    med_off = grouped_median(stats.counts[1]) / stats.duration_s
    assert med_on == pytest.approx(6.0, rel=0.15) and med_off == pytest.approx(4.5, rel=0.15)
    bright = gen3.uniform_field(GEN3, "3klux", (40, 50), 10.0, seed=1)
    assert bright.size and bright["p"].all()


@pytest.fixture(scope="module")
def gen3_fit(tmp_path_factory):
    """The README recipe on the real sensor's statistics: uniform-field recordings at 0.1 and
    3000 lux at the sensor (96 x 72 pixels, 10 s and 40 s), fitted by the command."""
    d = tmp_path_factory.mktemp("gen3")
    base = small_base(96, 72)
    write_preset(d / "base.toml", base, "evk1-vga")
    files = gen3.write_recordings(GEN3, d, (72, 96), {"0.1lux": 10.0, "3klux": 40.0}, seed=0)
    out = d / "gen3.toml"
    proc = run_cli("sensor", "fit", *(f"{p}:{lux:g}" for p, lux in files.values()),
                   "--sensor-lux", "--base-preset", str(d / "base.toml"), "--out", str(out),
                   "--json", "--quiet")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return d, files, out, json.loads(proc.stdout.strip().splitlines()[-1])


@needs_gen3
def test_fit_matches_the_real_sensor_distributions(gen3_fit) -> None:
    """Acceptance: at both fitted levels the per-pixel ON and OFF rate distributions within KS
    0.05, the active fraction within 0.03 and the top-1 % share within 0.05."""
    _, _, out, fit = gen3_fit
    assert len(fit["goodness"]) == 2
    for name, g in fit["goodness"].items():
        assert g["ks_on"] <= 0.05 and g["ks_off"] <= 0.05, (name, g)
        assert abs(g["active_fraction_fitted"] - g["active_fraction_measured"]) <= 0.03, g
        assert abs(g["top1_share_fitted"] - g["top1_share_measured"]) <= 0.05, g
        assert g["window_s"] > 9.0
    # The tail carries a large share of the bright events (measured ~0.2).
    assert fit["goodness"]["gen3_3klux.raw"]["top1_share_measured"] > 0.15
    # One leak-dominated level: the dark leak is held, saying what would identify it.
    for k in ("leak_rate", "leak_sigma", "noise_exponent"):
        assert k in fit["held"] and fit["held"][k]["identify_with"], k
        lo, hi = fit["held"][k]["prior"]
        assert lo < fit["held"][k]["value"] < hi
    ci = fit["uncertainty"]["interval_90"]
    assert "profile likelihood" in fit["uncertainty"]["method"]
    for k in fit["fitted"]:
        assert k in ci or k in ("refractory", "dead_fraction"), k
        assert k not in fit["held"]
    preset = load_preset(out)
    assert preset.pixel.tail_fraction > 0 and preset.pixel.photo_silent_fraction > 0


@needs_gen3
def test_check_on_the_real_sensor_reports_intervals(gen3_fit) -> None:
    """The recipe's check: the fitted level is inside its own intervals."""
    _, files, out, _ = gen3_fit
    path, lux = files["3klux"]
    proc = run_cli("sensor", "check", "--preset", str(out), f"{path}:{lux:g}", "--sensor-lux",
                   "--json", "--quiet")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    assert all(r["within_interval"].values()), (r["predicted_interval"], r["measured"])
    assert {"mean_rate_hz", "active_fraction"} <= set(r["predicted"])


@needs_gen3
@pytest.mark.slow
def test_real_level_the_fit_did_not_see(gen3_fit, tmp_path) -> None:
    """Acceptance: fitted on the real 3000 lux level alone, the check at the real 0.1 lux level
    (extrapolated across four decades of light; every noise parameter held over its prior)
    reports intervals containing the measured values, the mean rate's within 3x."""
    d, files, _, _ = gen3_fit
    out = tmp_path / "bright.toml"
    path, lux = files["3klux"]
    proc = run_cli("sensor", "fit", f"{path}:{lux:g}", "--sensor-lux", "--base-preset",
                   str(d / "base.toml"), "--out", str(out), "--json", "--quiet")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    fit = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "noise_bandwidth_max" in fit["held"]
    path, lux = files["0.1lux"]
    proc = run_cli("sensor", "check", "--preset", str(out), f"{path}:{lux:g}", "--sensor-lux",
                   "--json", "--quiet")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    assert all(r["within_interval"].values()), (r["predicted_interval"], r["measured"])
    lo, hi = r["predicted_interval"]["mean_rate_hz"]
    assert hi / lo <= 3.0


@pytest.mark.parametrize(
    "command",
    [
        ("detect", "--sim", "--trials", "1", "--empty-trials", "0", "--quiet"),
        ("demo", "--episodes", "1", "--quiet"),
    ],
)
def test_commands_take_a_preset_file(tmp_path, command) -> None:
    path = tmp_path / "cam.toml"
    write_preset(path, dataclasses.replace(get_preset("evk1-vga"), name="cam"), "evk1-vga")
    proc = run_cli(*command, "--preset", str(path), "--json")
    assert proc.returncode == 0, proc.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text("[preset]\n[pixel]\nleak_rate = -1.0\n")
    proc = run_cli(*command, "--preset", str(bad), "--json")
    assert proc.returncode == 2 and "leak_rate" in proc.stderr and "Traceback" not in proc.stderr


SAMPLE = Path(__file__).resolve().parents[2] / "shared" / "data" / "evt2_sample.raw"


@pytest.mark.skipif(not SAMPLE.is_file(), reason="../shared/data/evt2_sample.raw not present")
def test_real_moving_recording_is_not_fitted(tmp_path) -> None:
    """The real Gen3 sample is 50 ms of a moving scene: the fit refuses it, the check warns."""
    proc = run_cli("sensor", "fit", f"{SAMPLE}:10", f"{SAMPLE}:100", "--out",
                   str(tmp_path / "x.toml"), "--quiet")  # fmt: skip
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "0.05 s" in proc.stderr and not (tmp_path / "x.toml").exists()
    proc = run_cli("sensor", "check", "--preset", "evk1-vga", f"{SAMPLE}:100", "--json",
                   "--quiet")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    assert r["warnings"] and "motion" in r["warnings"][0]
    assert r["measured"]["active_fraction"] > 0


@pytest.mark.slow
def test_full_recovery_five_cameras(tmp_path) -> None:
    """The acceptance at full size: 5 random cameras, 320 x 240, 30 s per level."""
    import subprocess

    script = Path(__file__).resolve().parents[1] / "scripts" / "sensor_fit_recovery.py"
    proc = subprocess.run([sys.executable, str(script), "--presets", "5", "--json"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=900)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    # A parameter is recovered within its limit, or held (with its reason) for that camera,
    # or, where a held one confounds it (the dark leak fitted at one leak-dominated level
    # beside the held light-driven one), its interval says so: the truth is inside it.
    err = r["max_abs_rel_error_outside_interval"]
    limits = {"noise_bandwidth_max": 0.10, "noise_exponent": 0.10, "theta_ratio": 0.10,
              "leak_photo": 0.10, "leak_sigma": 0.10, "leak_rate": 0.15,
              "noise_gain_sigma": 0.20, "leak_photo_sigma": 0.20, "tail_fraction": 0.30,
              "tail_rate": 0.30, "photo_silent_fraction": 0.25, "tail_sigma": 0.35}  # fmt: skip
    for k, lim in limits.items():
        assert err.get(k, 0.0) <= lim, k
    # And no fitted parameter of any camera is off by more than 35 %.
    assert max(r["max_abs_rel_error"].values()) <= 0.35
    assert r["min_hot_recall"] >= 0.95
    assert r["all_within_interval"] and r["max_mean_rate_interval_ratio"] <= 3.0
    pred = r["max_abs_prediction"]
    assert pred["median_on_rel_err"] <= 0.10 and pred["median_off_rel_err"] <= 0.10
    assert pred["on_fraction_abs_err"] <= 0.03


def test_model_error_widens_the_mean_rate_by_the_total_rates_error() -> None:
    """A bright level's OFF events are ~1 % of its events: their relative error (here 100 %)
    must not widen the mean-rate interval to zero, only the total rate's error does."""
    from evgrasp.jobs.sensor import model_error
    from evgrasp.perception.events.sensor_check import predict_interval

    level = {"mean_on_rel_err": 0.01, "mean_off_rel_err": -1.0, "mean_rel_err": 0.02,
             "active_fraction_fitted": 0.5, "active_fraction_measured": 0.49}  # fmt: skip
    goodness = {"a.raw": level}
    err = model_error(goodness)
    assert err["model_error_rate"] == pytest.approx(0.03)  # the floor, not the OFF error
    base = small_base()
    fit = {"model_error_rate": 1.0, "model_error_active": 0.01}
    best, interval = predict_interval(base, fit, 30.0, 30.0, draws=8)
    lo, hi = interval["mean_rate_hz"]
    # Even a 100 % model error widens in ratio: [lo / 2, 2 hi], never to zero.
    assert 0 < lo <= best["mean_rate_hz"] <= hi


def test_population_tail_fractions_match_the_poisson_law() -> None:
    """The fit's count tails skip the incomplete gamma function far from the mean: the same
    P(n >= k) as the full Poisson law (with the leak's periodic part) to 1e-12."""
    from scipy.stats import poisson

    from evgrasp.perception.events.sensor_fit import Population

    rng = np.random.default_rng(3)
    m = 400
    mu_on = np.exp(rng.uniform(np.log(1e-3), np.log(2000.0), m))
    mu_off = np.exp(rng.uniform(np.log(1e-3), np.log(500.0), m))
    leak = np.where(rng.random(m) < 0.5, 0.0, np.exp(rng.uniform(np.log(0.1), np.log(300.0), m)))
    w = rng.random(m)
    pop = Population(w, mu_on, mu_off, leak, 30.0)
    k = np.array([1, 2, 5, 16, 45, 128, 512, 2048])
    f_on, f_off = pop.sf(k)
    fl, ph = np.floor(leak), leak - np.floor(leak)
    kk = k[:, None]
    on = (1 - ph) * poisson.sf(kk - fl - 1, mu_on) + ph * poisson.sf(kk - fl - 2, mu_on)
    np.testing.assert_allclose(f_on, on @ w / w.sum(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(f_off, poisson.sf(kk - 1, mu_off) @ w / w.sum(), rtol=0, atol=1e-12)


def test_held_population_the_base_lacks_has_a_prior_from_zero() -> None:
    from evgrasp.perception.events.sensor_fit import ABSENT_PRIOR, prior_range

    assert prior_range("photo_silent_fraction", 0.0) == [0.0, ABSENT_PRIOR["photo_silent_fraction"]]
    assert prior_range("tail_fraction", 0.0)[1] > 0
    assert prior_range("tail_fraction", 0.02) == pytest.approx([0.01, 0.04])
