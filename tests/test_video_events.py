"""``emulate VIDEO``: frames through the emulator (sub-steps, still runs, writers, bad input)."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from evgrasp.perception.events import get_preset
from evgrasp.perception.events.cli import load_surface_png
from evgrasp.perception.events.emulator import EventEmulator
from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.io import read_events
from evgrasp.perception.events.video import (
    PrintFrames,
    VideoStats,
    _chord_deviation,
    emulate_frames,
    open_video,
    ratio_limits,
    substep_count,
)


def small_preset(w: int = 64, h: int = 48):
    return get_preset("evk1-vga").with_(width=w, height=h, cx=w / 2, cy=h / 2, k1=0.0, k2=0.0)


def texture(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """A smooth 8-bit picture (sRGB values)."""
    img = cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), 3)
    img = (img - img.min()) / (img.max() - img.min())
    return np.round(255 * (0.1 + 0.8 * img)).astype(np.uint8)


def run_cli(*args: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "evgrasp.cli", *args],
        capture_output=True, text=True, timeout=600, cwd=cwd,
    )  # fmt: skip


def test_still_video_has_the_statistics_of_emulate_image(tmp_path) -> None:
    preset = small_preset()
    rng = np.random.default_rng(3)
    pic = texture(rng, preset.height, preset.width)
    folder = tmp_path / "frames"
    folder.mkdir()
    for k in range(41):
        cv2.imwrite(str(folder / f"f{k:03d}.png"), pic)
    cv2.imwrite(str(tmp_path / "pic.png"), pic)
    fps, duration = 20.0, 2.0  # 41 frames at 20 fps span 2 s
    src = open_video(folder, fps)
    assert src.duration_s == pytest.approx(duration)
    to_print = PrintFrames(preset.width, preset.height)
    em_v = EventEmulator(preset, scene_lux=30.0, seed=5)
    stats = VideoStats()
    ev_v = np.concatenate(
        list(emulate_frames(em_v, (to_print(f) for f in src.raw_frames()), fps, stats=stats))
    )
    em_i = EventEmulator(preset, scene_lux=30.0, seed=5)
    surface = load_surface_png(str(tmp_path / "pic.png"), preset.width, preset.height)
    em_i.reset(surface)
    ev_i = np.concatenate(list(em_i.static(surface, duration)))
    assert stats.frames == 41 and stats.still_frames == 40 and stats.substeps == 0
    assert stats.duration_s == pytest.approx(duration)
    assert len(ev_i) > 1000
    assert len(ev_v) == pytest.approx(len(ev_i), rel=0.05)
    on_v, on_i = ev_v["p"].mean(), ev_i["p"].mean()
    assert on_v == pytest.approx(on_i, abs=0.02)


def test_signal_path_of_a_still_video_keeps_the_static_rates() -> None:
    """Frames that differ by less than a threshold's thousandth run through the signal path
    (one sub-step each); the noise and leak rates are still those of the static path."""
    preset = small_preset()
    rng = np.random.default_rng(4)
    surface = PrintFrames(preset.width, preset.height)(texture(rng, 48, 64) / 255.0)
    frames = [surface * (1.0 + 0.002 * (k % 2)) for k in range(201)]  # 2e-3 log change
    em = EventEmulator(preset, scene_lux=30.0, seed=1, distortion=False)
    stats = VideoStats()
    n_moving = sum(len(e) for e in emulate_frames(em, iter(frames), 50.0, stats=stats))
    assert stats.substeps == 200 and stats.still_frames == 0
    em2 = EventEmulator(preset, scene_lux=30.0, seed=1, distortion=False)
    em2.reset(surface)
    n_still = int(em2.accumulate_static(surface, 4.0).sum())
    assert n_moving == pytest.approx(n_still, rel=0.1)


@pytest.mark.parametrize("rule", ["change", "deviation"])
def test_substeps_bound_every_pixel(rule) -> None:
    rng = np.random.default_rng(0)
    theta = rng.uniform(0.15, 0.3, 500)
    a = rng.normal(0, 1, 500)
    b = a + rng.normal(0, 1.5, 500)
    limits = ratio_limits(theta, 0.5, rule)
    n = substep_count(np.exp(a), np.exp(b), limits)
    worst = 1 + np.expm1(np.abs(b - a)) / n  # the darker end's sub-step ratio
    measure = np.log(worst) if rule == "change" else _chord_deviation(worst)
    assert np.all(measure <= 0.5 * theta + 1e-9)
    if n > 1:  # one sub-step fewer breaks the bound somewhere
        worse = 1 + np.expm1(np.abs(b - a)) / (n - 1)
        m2 = np.log(worse) if rule == "change" else _chord_deviation(worse)
        assert np.any(m2 > 0.5 * theta)


def test_held_rates_are_installed_for_substeps_only() -> None:
    """The sub-steps of a frame share one evaluation of the noise hazards (the emulator's
    ``_rates`` hook): if the emulator's internals rename it, this fails."""
    preset = small_preset()
    rng = np.random.default_rng(2)
    base = PrintFrames(64, 48)(texture(rng, 48, 64) / 255.0)
    # The numpy signal path (the compiled one recomputes only changed pixels' hazards itself).
    em = EventEmulator(preset, scene_lux=30.0, seed=0, distortion=False, fast=False)
    calls = {"n": 0}
    original = em._rates

    def counting(lam, log_lam=None):
        calls["n"] += 1
        return original(lam, log_lam)

    em._rates = counting  # the held rates wrap this one
    stats = VideoStats()
    frames = [base, np.roll(base, 3, axis=1), np.roll(base, 6, axis=1)]
    list(emulate_frames(em, iter(frames), 10.0, stats=stats))
    assert stats.substeps > 4
    # reset: 1; per moving frame: one held evaluation (n > 1) instead of one per sub-step.
    assert calls["n"] == 1 + 2
    assert "_rates" in em.__dict__  # our counting hook, restored after the sub-steps


def test_compiled_substeps_hold_the_hazards_as_the_numpy_path_does() -> None:
    """Sub-steps of a moving video on the compiled path (hazards held by the kernels'
    caches) against the numpy path (held by the ``_rates`` hook): the same events on >= 99 %
    of them, counts per polarity within 1 %."""
    pytest.importorskip("numba")
    preset = small_preset(96, 72)
    rng = np.random.default_rng(4)
    base = PrintFrames(96, 72)(texture(rng, 72, 96) / 255.0)
    frames = [np.roll(base, 4 * k, axis=1) for k in range(5)]
    runs = []
    for fast in (False, True):
        em = EventEmulator(preset, scene_lux=30.0, seed=1, distortion=False, fast=fast)
        stats = VideoStats()
        runs.append(np.concatenate(list(emulate_frames(em, iter(frames), 25.0, stats=stats))))
        assert stats.substeps > 2 * (len(frames) - 1)  # sub-steps, held hazards
    ref, got = runs
    assert len(ref) > 2000
    assert abs(len(got) - len(ref)) <= 0.01 * len(ref)
    assert abs(int(got["p"].sum()) - int(ref["p"].sum())) <= 0.01 * len(ref)
    n = min(len(ref), len(got))
    assert np.mean(ref[:n] == got[:n]) >= 0.99


def test_checked_frames_give_the_same_events_and_bad_frames_still_raise() -> None:
    """``checked=True`` (PrintFrames output, not scanned again) gives the checked path's
    events bit for bit; a frame that is not float32 is still validated."""
    preset = small_preset()
    rng = np.random.default_rng(8)
    base = PrintFrames(64, 48)(texture(rng, 48, 64))
    frames = [np.roll(base, 3 * k, axis=1) for k in range(6)]
    runs = []
    for checked in (False, True):
        em = EventEmulator(preset, scene_lux=30.0, seed=2)
        runs.append(np.concatenate(list(emulate_frames(em, iter(frames), 25.0, checked=checked))))
    assert len(runs[0]) > 500
    assert np.array_equal(runs[0], runs[1])
    em = EventEmulator(preset, scene_lux=30.0, seed=2)
    bad = base.astype(np.float64)
    bad[3, 4] = np.nan
    with pytest.raises(EventError, match="NaN"):
        em.photocurrent(bad, checked=True)


def test_moving_video_to_every_writer(tmp_path) -> None:
    """CLI: a folder of VGA frames (slow brightness ramp) to EVT 2 and HDF5: same events."""
    rng = np.random.default_rng(1)
    pic = texture(rng, 480, 640).astype(np.float32)
    folder = tmp_path / "frames"
    folder.mkdir()
    for k in range(4):
        cv2.imwrite(
            str(folder / f"{k}.png"), np.clip(pic * (1 + 0.05 * k), 0, 255).astype(np.uint8)
        )
    results = []
    for name in ("out.raw", "out.h5"):
        proc = run_cli(
            "emulate", str(folder), "--fps", "25", "--static", "0.2", "--lux", "30",
            "--out", str(tmp_path / name), "--json", cwd=tmp_path,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        results.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    assert results[0]["events"] == results[1]["events"] > 1000
    assert results[0]["duration_s"] == pytest.approx(0.2 + 3 / 25)
    assert results[0]["substeps"] >= 3 and "emulate" in proc.stderr  # progress on stderr
    assert results[0]["steady_real_time_factor"] is None  # 0.12 s of motion: too short to say
    a, _ = read_events(tmp_path / "out.raw")
    b, _ = read_events(tmp_path / "out.h5")
    assert np.array_equal(a["t"], b["t"]) and np.array_equal(a["x"], b["x"])


def test_steady_factor_counts_from_the_first_moving_frame() -> None:
    from evgrasp.jobs.emulate_video import _steady_factor

    # 3 s emulated over 1.5 s of wall after the first mark: 2x, whatever came before it.
    assert _steady_factor([(10.0, 0.02), (11.5, 3.02)]) == pytest.approx(2.0)
    assert _steady_factor([(10.0, 0.02), (10.2, 0.9)]) is None  # under 1 s emulated
    assert _steady_factor([(10.0, 0.02)]) is None


def test_bad_video_input_is_one_line_and_writes_nothing(tmp_path) -> None:
    (tmp_path / "bad.mp4").write_bytes(b"not a video at all" * 100)
    sizes = tmp_path / "sizes"
    sizes.mkdir()
    cv2.imwrite(str(sizes / "a.png"), np.zeros((48, 64), np.uint8))
    cv2.imwrite(str(sizes / "b.png"), np.zeros((40, 64), np.uint8))
    cases = [
        (["emulate", "bad.mp4", "--fps", "25"], "not a readable video"),
        (["emulate", "sizes", "--fps", "25"], "frames must have one size"),
        (["emulate", "sizes"], "--fps"),
    ]
    for argv, needle in cases:
        proc = run_cli(*argv, "--lux", "30", "--out", "out.npz", "--quiet", cwd=tmp_path)
        assert proc.returncode == 2, proc.stderr
        errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("evgrasp: error")]
        assert len(errors) == 1 and needle in errors[0], proc.stderr
        assert "Traceback" not in proc.stderr
        assert not (tmp_path / "out.npz").exists()
        assert not list(tmp_path.glob(".out.npz*"))


def test_open_video_reads_an_mp4(tmp_path) -> None:
    path = tmp_path / "clip.mp4"
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (64, 48))
    for k in range(5):
        wr.write(np.full((48, 64, 3), 40 * k, np.uint8))
    wr.release()
    src = open_video(path)
    assert src.fps == pytest.approx(30.0) and (src.width, src.height) == (64, 48)
    frames = list(src.raw_frames())
    assert len(frames) == 5 and frames[0].ndim == 3
    assert open_video(path, 50.0).fps == 50.0
    with pytest.raises(EventError, match="does not exist"):
        open_video(tmp_path / "missing.mp4")


def test_frame_change_compiled_and_numpy_agree(monkeypatch) -> None:
    """The frame-change pass (largest log change, sub-steps, the pixels that need them) gives
    the same numbers compiled and in numpy, the log change is the largest ``|log b - log a|``
    and the listed pixels are those whose own sub-step count exceeds 1."""
    pytest.importorskip("numba")
    from evgrasp.perception.events.video import frame_change, frame_change_pixels

    rng = np.random.default_rng(4)
    a = rng.uniform(1e3, 1e6, 20_000).astype(np.float32)
    b = (a * np.exp(rng.normal(0, 0.3, a.size))).astype(np.float32)
    limits = ratio_limits(rng.uniform(0.15, 0.3, a.size), 0.5, "deviation")
    fast = frame_change(a, b, limits)
    big, n, pixels = frame_change_pixels(a, b, limits)
    own = [substep_count(a[i : i + 1], b[i : i + 1], limits[i : i + 1]) for i in range(500)]
    assert list(pixels[pixels < 500]) == [i for i in range(500) if own[i] > 1]
    assert 0 < pixels.size < a.size
    monkeypatch.setenv("EVGRASP_NO_NUMBA", "1")
    slow = frame_change(a, b, limits)
    assert fast == slow == (big, n)
    assert np.array_equal(frame_change_pixels(a, b, limits)[2], pixels)
    want = np.max(np.abs(np.log(b.astype(np.float64)) - np.log(a.astype(np.float64))))
    assert fast[0] == pytest.approx(want, rel=1e-12)
    assert fast[1] == substep_count(a, b, limits) > 1


@pytest.mark.parametrize("shape", [(48, 64), (48, 64, 3), (96, 128, 3), (96, 128)])
@pytest.mark.parametrize("linear", [False, True])
def test_8bit_frames_print_as_their_unit_values(shape, linear) -> None:
    """8-bit frames go through the print table as stored; the reflectance equals that of the
    same frames as float values in [0, 1] (gray, colour, gray stored as three channels, to be
    resized or not), and a colour frame after a gray first frame is averaged as before."""
    from pathlib import Path

    from evgrasp.perception.events.video import _to_unit, _values

    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, shape, dtype=np.uint8)
    frames = [img]
    if img.ndim == 3:
        gray3 = np.repeat(img[..., :1], 3, axis=2)
        frames = [gray3, img]  # the first decides gray; the second is colour
    fast, ref = PrintFrames(64, 48, linear), PrintFrames(64, 48, linear)
    for f in frames:
        a, b = fast(_values(f, Path("x"))), ref(_to_unit(f, Path("x")))
        assert a.dtype == np.float32 and np.array_equal(a, b)


def test_prefetched_keeps_order_raises_in_place_and_stops() -> None:
    """Frames decoded ahead on a thread: the same items in order; a bad frame's error comes
    after the frames before it; a consumer that stops early stops the thread."""
    import threading

    from evgrasp.perception.events.video import prefetched

    assert list(prefetched(iter(range(50)), depth=2)) == list(range(50))

    def bad():
        yield from range(3)
        raise EventError("frame 3 is not a readable image file")

    got = []
    with pytest.raises(EventError, match="frame 3"):
        for x in prefetched(bad()):
            got.append(x)
    assert got == [0, 1, 2]
    pulled, released = [], []

    def endless():
        k = 0
        try:
            while True:
                pulled.append(k)
                yield k
                k += 1
        finally:
            released.append(True)  # a video source releases its capture here

    it = prefetched(endless(), depth=2)
    assert [next(it) for _ in range(5)] == list(range(5))
    it.close()  # the consumer stops: the thread ends, having read at most depth + 2 ahead
    assert not any(t.name == "evgrasp-prefetch" for t in threading.enumerate())
    assert len(pulled) <= 5 + 2 + 2 and released == [True]


@pytest.mark.parametrize("fast", [False, True])
def test_signal_path_noise_does_not_depend_on_the_step(fast) -> None:
    """A still scene stepped through the signal path in 20 ms and in 2 ms steps: the same ON
    and OFF counts (a fresh budget carries the hazard past the old one's end, and a pixel
    whose two budgets run out in one step fires both, a step apart), and the static path's."""
    if fast:
        pytest.importorskip("numba")
    preset = small_preset()
    surface = PrintFrames(64, 48)(texture(np.random.default_rng(5), 48, 64))
    counts = []
    for span in (0.02, 0.002):
        em = EventEmulator(preset, scene_lux=30.0, seed=3, distortion=False, fast=fast)
        em.reset(surface, 0.0)
        lam = em.photocurrent(surface).ravel()
        ev = np.concatenate(
            [em.step_photocurrent(lam, k * span) for k in range(1, round(3.0 / span) + 1)]
        )
        ev = ev[ev["t"] >= 500_000]  # after the steady state's start
        counts.append((int(ev["p"].sum()), int((ev["p"] == 0).sum())))
    em = EventEmulator(preset, scene_lux=30.0, seed=3, distortion=False, fast=fast)
    em.reset(surface, 0.0)
    still = em.accumulate_static(surface, 2.5).reshape(2, -1).sum(1)
    (on20, off20), (on2, off2) = counts
    assert min(on2, off2) > 5000
    assert on20 == pytest.approx(on2, rel=0.03) and off20 == pytest.approx(off2, rel=0.03)
    assert on2 == pytest.approx(still[0], rel=0.04) and off2 == pytest.approx(still[1], rel=0.04)


def _edge_pan(n: int) -> list[np.ndarray]:
    """A smooth texture with one sharp bright square, panned 0.6 px per frame (sub-pixel):
    the square's edges need sub-steps, the rest of the frame does not."""
    rng = np.random.default_rng(6)
    img = texture(rng, 72, 128).astype(np.float32)
    img[24:48, 40:64] = 250.0
    out = []
    for k in range(n):
        m = np.float32([[1, 0, -0.6 * k], [0, 1, 0]])
        shifted = cv2.warpAffine(img, m, (96, 72), flags=cv2.INTER_LINEAR)
        out.append(PrintFrames(96, 72)(np.clip(np.round(shifted), 0, 255).astype(np.uint8)))
    return out


@pytest.mark.parametrize("fast", [False, True])
def test_substeps_where_needed_keep_the_statistics_of_fine_global_substeps(fast, monkeypatch):
    """Sub-steps only for the pixels whose own change needs them (the rest step once a
    frame) against every pixel in finer sub-steps (fraction 0.1): counts per polarity within
    2 %, event time quartiles within 1 ms."""
    if fast:
        pytest.importorskip("numba")
    from evgrasp.perception.events import video

    preset = small_preset(96, 72)
    frames = _edge_pan(26)

    def run(fraction: float) -> tuple[np.ndarray, VideoStats]:
        em = EventEmulator(preset, scene_lux=30.0, seed=2, distortion=False, fast=fast)
        stats = VideoStats()
        ev = list(emulate_frames(em, iter(frames), 50.0, fraction=fraction, stats=stats))
        return np.concatenate(ev), stats

    local, stats = run(0.5)
    assert stats.max_substeps > 1
    assert 0 < stats.substep_pixels < 0.2 * 96 * 72 * (len(frames) - 1)
    monkeypatch.setattr(video, "LOCAL_SUBSTEPS_MAX", 0.0)  # every pixel in the sub-steps
    fine, fine_stats = run(0.1)
    assert fine_stats.substeps >= 2.5 * stats.substeps
    assert len(fine) > 5000
    for p in (0, 1):
        n_l, n_f = int((local["p"] == p).sum()), int((fine["p"] == p).sum())
        assert n_l == pytest.approx(n_f, rel=0.02)
    q = [0.25, 0.5, 0.75]
    assert np.allclose(np.quantile(local["t"], q), np.quantile(fine["t"], q), atol=1000)
