"""Event emulator: physics, the two paths' agreement, presets, determinism and bad input."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import stats

from evgrasp.core.camera import CameraModel
from evgrasp.perception.events import (
    EventEmulator,
    EventError,
    count_frames,
    get_preset,
    static_sensitivity,
)
from evgrasp.perception.events.pixel import (
    PixelParams,
    SensorInstance,
    expected_static_rates,
    simulate_reference,
)
from evgrasp.perception.events.presets import SensorPreset
from evgrasp.perception.events.radiometry import Optics, band_weights

SMALL = SensorPreset(name="small", camera=CameraModel(64, 32, fx=50, fy=50, cx=31.5, cy=15.5))


def uniform_sensor_lux(preset, sensor_lux: float) -> float:
    """Scene lux that puts ``sensor_lux`` on the sensor for a white (1.0) image."""
    return sensor_lux / preset.optics.sensor_fraction


def gray_ramp(levels: int = 8, shape=(32, 64)) -> tuple[np.ndarray, np.ndarray]:
    h, w = shape
    region = np.repeat(np.arange(levels), w // levels)[None, :].repeat(h, axis=0)
    gray = 0.1 + 0.8 * region / (levels - 1)
    return gray.astype(np.float32), region


def intervals(events: np.ndarray, width: int) -> np.ndarray:
    """Inter-event intervals [us] within each pixel."""
    idx = events["y"].astype(np.int64) * width + events["x"]
    order = np.lexsort((events["t"], idx))
    idx, t = idx[order], events["t"][order]
    same = idx[1:] == idx[:-1]
    return np.diff(t)[same]


def test_reference_and_fast_static_paths_agree() -> None:
    gray, region = gray_ramp()
    preset = SMALL.with_(scene_lux=uniform_sensor_lux(SMALL, 0.02), pixel=PixelParams())
    duration = 12.0
    fast = EventEmulator(preset, seed=3)
    fast.reset(gray, steady_state=False)  # the reference also starts with m = L everywhere
    lam = fast.photocurrent(gray)
    ev_fast = np.concatenate(list(fast.static(gray, duration)))
    ev_ref = simulate_reference(
        lambda t: lam, 0.0, duration, 2.5e-4, fast.sensor, preset.pixel, np.random.default_rng(9)
    )
    c_fast = count_frames(ev_fast, gray.shape)
    c_ref = count_frames(ev_ref, gray.shape)
    for k in range(8):
        m = region == k
        fast_rate, ref_rate = c_fast[:, m].sum(), c_ref[:, m].sum()
        assert fast_rate == pytest.approx(ref_rate, rel=0.05), f"region {k}"
        ratio_f = c_fast[0, m].sum() / c_fast[1, m].sum()
        ratio_r = c_ref[0, m].sum() / c_ref[1, m].sum()
        assert ratio_f == pytest.approx(ratio_r, rel=0.05), f"ON/OFF ratio region {k}"
    for k in (0, 4, 7):
        cols = np.unique(np.nonzero(region == k)[1])
        sel_f = np.isin(ev_fast["x"], cols)
        sel_r = np.isin(ev_ref["x"], cols)
        iei_f, iei_r = intervals(ev_fast[sel_f], 64), intervals(ev_ref[sel_r], 64)
        # ~70k intervals per region: the KS test sees the reference's own 0.25 ms time steps
        # (about 1 % in the mean interval), so only a stronger difference fails it.
        assert stats.ks_2samp(iei_f, iei_r).pvalue > 1e-4, f"IEI distributions differ, region {k}"
    # Both match renewal theory.
    on, off = expected_static_rates(lam, fast.sensor, preset.pixel)
    assert c_fast.sum() / duration == pytest.approx((on + off).sum(), rel=0.03)


def _white_card(sensor_lux: float, duration: float = 20.0) -> np.ndarray:
    preset = get_preset("evk1-vga")
    preset = preset.with_(scene_lux=uniform_sensor_lux(preset, sensor_lux))
    em = EventEmulator(preset, seed=0, distortion=False)
    return em.accumulate_static(np.ones((480, 640), np.float32), duration) / duration


def test_evk1_noise_matches_real_sensor() -> None:
    """Gen3 measurements (sensor issue): 6.0 ON / 4.5 OFF Hz median at 0.1 lux (bin-centre
    reading), leak-dominated ON at 161 and 3000 lux rising with light, OFF nearly absent,
    about a third of the pixels firing within 20 s at 161 lux, nearly all at 3000 lux."""
    dim = _white_card(0.1, 5.0)
    assert np.median(dim[0]) == pytest.approx(6.0, rel=0.15)
    assert np.median(dim[1]) == pytest.approx(4.5, rel=0.15)
    # The measured upper tail: ~0.4 % of pixels above 5x the median rate.
    total = dim.sum(axis=0)
    assert 0.002 <= (total > 5 * np.median(total)).mean() <= 0.008
    mid, bright = _white_card(161.0), _white_card(3000.0)
    assert 0.07 <= mid[0].mean() <= 0.14
    assert bright[0].mean() >= 1.3 * mid[0].mean()
    assert mid[1].mean() < 0.01 * mid[0].mean() and bright[1].mean() < 0.01 * bright[0].mean()
    assert 0.25 <= (mid.sum(axis=0) > 0).mean() <= 0.5
    assert (bright.sum(axis=0) > 0).mean() >= 0.95


def test_darker_fires_more_and_colour_order() -> None:
    preset = SMALL.with_(scene_lux=30.0)
    em = EventEmulator(preset, seed=1)
    gray, region = gray_ramp()
    counts = em.accumulate_static(gray, 20.0)
    per_region = [counts[:, region == k].mean() for k in range(8)]
    assert all(a > b for a, b in itertools.pairwise(per_region))
    # Prints with only one channel at full value.
    rates = {}
    for c, name in enumerate(("red", "green", "blue")):
        img = np.zeros((32, 64, 3), np.float32)
        img[..., c] = 0.9
        rates[name] = EventEmulator(preset, seed=2).accumulate_static(img, 20.0).mean()
    assert rates["blue"] > rates["green"] > rates["red"]
    w = band_weights()
    assert w[0] > w[1] > w[2] and w.sum() == pytest.approx(1)


def test_hd_preset_has_dark_peak_then_monotone_fall_and_overdispersion() -> None:
    hd = get_preset("prophesee-hd")
    sensor = SensorInstance.sample((200, 200), hd.pixel, np.random.default_rng(0))
    lux = np.geomspace(0.05, 30, 25)
    k = hd.optics.electrons_per_lux
    mean_rate = []
    for x in lux:
        on, off = expected_static_rates(
            np.full((200, 200), x * k + hd.pixel.dark_current), sensor, hd.pixel
        )
        mean_rate.append(float((on + off).mean()))
    mean_rate = np.array(mean_rate)
    peak = int(np.argmax(mean_rate))
    assert 1.0 <= lux[peak] <= 3.0, f"peak at {lux[peak]:.2f} lux"
    assert np.all(np.diff(mean_rate[peak:]) < 0) and np.all(np.diff(mean_rate[: peak + 1]) > 0)
    assert 0.6 <= mean_rate[peak] <= 2.6
    assert mean_rate[0] < 0.5 * mean_rate[peak] and mean_rate[-1] < 0.3 * mean_rate[peak]
    # Over-dispersed per-pixel counts over 1 s at the peak (negative-binomial-like).
    preset = hd.with_(width=200, height=200, cx=99.5, cy=99.5)
    preset = preset.with_(scene_lux=lux[peak] / preset.optics.sensor_fraction)
    counts = EventEmulator(preset, seed=4).accumulate_static(np.ones((200, 200)), 1.0).sum(0)
    dispersion = counts.var() / counts.mean()
    assert 2.0 <= dispersion <= 5.0, f"variance/mean = {dispersion:.2f}"


def test_same_seed_same_events_and_chunks_sorted() -> None:
    gray, _ = gray_ramp()
    runs = []
    for seed in (5, 5, 6):
        em = EventEmulator(SMALL.with_(scene_lux=30.0), seed=seed)
        chunks = list(em.static(gray, 5.0, max_chunk_events=2000))
        runs.append(np.concatenate(chunks))
        assert len(chunks) > 3
        assert all(np.all(np.diff(c["t"]) >= 0) for c in chunks)
        assert np.all(np.diff(runs[-1]["t"]) >= 0)
    assert np.array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0][:100], runs[2][:100])
    counts = EventEmulator(SMALL.with_(scene_lux=30.0), seed=5).accumulate_static(gray, 5.0)
    assert counts.sum() == pytest.approx(len(runs[0]), rel=0.05)


def test_signal_path_moving_edge_interpolates_timestamps() -> None:
    em = EventEmulator(SMALL.with_(scene_lux=300.0), seed=0)
    h, w = 32, 64
    frame_dt = 0.01

    def bar(x0: float) -> np.ndarray:
        xs = np.arange(w)[None, :].repeat(h, 0)
        return np.where(np.abs(xs - x0) < 6, 0.9, 0.05).astype(np.float32)

    em.reset(bar(10.0))
    events = []
    for i in range(1, 31):
        events.append(em.step(bar(10.0 + i), i * frame_dt))
    ev = np.concatenate(events)
    assert len(ev) > 500
    frame_times = np.arange(1, 31) * int(frame_dt * 1e6)
    at_frame = np.isin(ev["t"], frame_times).mean()
    assert at_frame < 0.1, f"{at_frame:.0%} of events at frame times"
    # Leading edge (brightening) gives ON, trailing edge OFF.
    on_x, off_x = ev["x"][ev["p"] == 1], ev["x"][ev["p"] == 0]
    assert np.median(on_x) > np.median(off_x) + 8
    assert np.all(np.diff(ev["t"]) >= 0)


@pytest.mark.parametrize("fast", [False, True])
def test_step_from_photocurrent_gives_the_events_of_step(fast) -> None:
    """A video hands the emulator the photocurrent it already has: the same events as
    ``step`` with the image, for the same seed; a clear error before ``reset`` or for a
    photocurrent of another size."""
    if fast:
        pytest.importorskip("numba")
    rng = np.random.default_rng(2)
    frames = [rng.uniform(0.05, 0.9, (32, 64)).astype(np.float32) for _ in range(4)]
    runs = []
    for by_photocurrent in (False, True):
        em = EventEmulator(SMALL.with_(scene_lux=300.0), seed=1, fast=fast)
        if by_photocurrent:
            with pytest.raises(EventError, match="reset"):
                em.step_photocurrent(em.photocurrent(frames[0]), 0.01)
        em.reset(frames[0])
        out = []
        for k, f in enumerate(frames[1:], 1):
            t = 0.01 * k
            out.append(em.step_photocurrent(em.photocurrent(f), t) if by_photocurrent
                       else em.step(f, t))  # fmt: skip
        runs.append(np.concatenate(out))
        if by_photocurrent:
            with pytest.raises(EventError, match="pixels"):
                em.step_photocurrent(np.ones(10, np.float32), 1.0)
    assert len(runs[0]) > 100
    assert np.array_equal(runs[0], runs[1])


def test_static_sensitivity_units() -> None:
    counts = np.zeros((2, 4, 4), np.int32)
    counts[0, :2] = 10
    mask = np.zeros((4, 4), bool)
    mask[:2] = True
    s = static_sensitivity(counts, mask, 2.0, pixel_pitch_m=15e-6)
    assert s.per_pixel == pytest.approx(5.0)
    assert s.per_um2 == pytest.approx(5.0 / 225.0)


@pytest.mark.parametrize(
    ("call", "word"),
    [
        (lambda em: em.accumulate_static(np.ones((10, 10)), 1.0), "image"),
        (lambda em: em.accumulate_static(np.ones((32, 64), dtype=np.int32), 1.0), "dtype"),
        (lambda em: em.accumulate_static(np.full((32, 64), np.nan), 1.0), "NaN"),
        (lambda em: em.accumulate_static(np.ones((32, 64)), -1.0), "duration"),
        (lambda em: em.accumulate_static(np.ones((32, 64)), float("nan")), "duration"),
    ],
)
def test_bad_input_raises_value_error_naming_it(call, word) -> None:
    em = EventEmulator(SMALL, seed=0)
    with pytest.raises(ValueError, match=word):
        call(em)


def test_bad_constructor_arguments() -> None:
    with pytest.raises(EventError, match="preset"):
        EventEmulator("no-such-camera")
    with pytest.raises(EventError, match="scene_lux"):
        EventEmulator(SMALL, scene_lux=0.0)
    with pytest.raises(EventError, match="theta_on"):
        EventEmulator(SMALL.with_(pixel=PixelParams(theta_on=-1)))
    assert Optics().sensor_fraction == pytest.approx(0.9 / (4 * 1.96))


def test_supersampled_image_is_integrated_over_pixel_area() -> None:

    # Without distortion: a step edge at a quarter pixel, rendered 4x, gives each pixel its
    # exact area fraction.
    em = EventEmulator(SMALL, seed=0)
    fine = np.full((4 * 32, 4 * 64), 0.2, np.float32)
    fine[:, : 4 * 20 + 1] = 0.8  # bright up to sensor x = 19.75: pixels 0-19, 1/4 of 20
    lam = em.photocurrent(fine)
    lo = em.photocurrent(np.full((32, 64), 0.2, np.float32))[0, 0]
    hi = em.photocurrent(np.full((32, 64), 0.8, np.float32))[0, 0]
    frac = (lam[5] - lo) / (hi - lo)
    assert np.allclose(frac[:20], 1.0, atol=1e-5) and np.allclose(frac[21:], 0.0, atol=1e-5)
    assert frac[20] == pytest.approx(0.25, abs=1e-5)
    # With distortion: uniform stays uniform, and the sensor keeps its resolution.
    dist = EventEmulator(SMALL.with_(k1=0.05, k2=-0.2), seed=0)
    flat = dist.photocurrent(np.full((64, 128, 3), 0.5, np.float32))
    assert flat.shape == (32, 64)
    assert np.allclose(flat, dist.photocurrent(np.full((32, 64, 3), 0.5, np.float32)), rtol=1e-5)
    with pytest.raises(EventError, match="integer multiple"):
        dist.photocurrent(np.zeros((48, 96), np.float32))
