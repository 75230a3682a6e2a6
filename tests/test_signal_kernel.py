"""The compiled signal path (numba) against the numpy path that defines it, on moving scenes.

Both paths run here (numba is in the test extra). The kernels follow the numpy path's float32 /
float64 operations in order, take the log from numpy, and approximate only the drift
suppression's exponentials (within 3e-6), so on this machine nearly every event comes out
identical; the test holds them to that on >= 99.5 % of events and to the statistics (counts per
polarity within 0.5 %, event times within 2 us at the quartiles), so that rounding differences
pass while a real divergence fails.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

from evgrasp.core.workers import SPIN_COUNT
from evgrasp.envs.event_window import EventWindow
from evgrasp.perception.events import EventEmulator, get_preset

pytest.importorskip("numba")


def _preset(name: str, width: int, height: int):
    p = get_preset(name)
    return dataclasses.replace(p, camera=p.camera.resized(width, height))


def _frames(w: int, h: int, n: int) -> list[np.ndarray]:
    """A textured pattern sliding by a few pixels per frame over a dim-to-bright ramp
    (bright parts fire threshold events, dim parts noise), uint8 as the env renders."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    ramp = 0.02 + 0.9 * xx / w
    out = []
    for k in range(n):
        s = 0.5 + 0.45 * np.sin((xx + 2.5 * k) / 5.0) * np.cos((yy - 1.5 * k) / 7.0)
        img = np.stack([s, 0.8 * s, 0.6 * s], -1) * ramp[..., None]
        out.append((np.clip(img, 0, 1) * 255).astype(np.uint8))
    return out


def _run(preset, frames, fast: bool, pixels: bool = False) -> list[np.ndarray]:
    em = EventEmulator(preset, seed=5, fast=fast)
    assert em.fast is fast
    em.reset(frames[0], 0.0)
    step = em.step_pixels if pixels else em.step
    # Frame intervals as an env produces them (sums of 2 ms physics steps: not exactly 0.02).
    return [step(f, sum([0.002] * (10 * k))) for k, f in enumerate(frames[1:], 1)]


@pytest.mark.parametrize(
    ("name", "size"),
    [("evk1-vga", (160, 120)), ("prophesee-hd", (160, 90))],  # noise law beta != 1; order 2
)
def test_compiled_signal_path_gives_the_numpy_paths_events(name, size) -> None:
    preset = _preset(name, *size)
    frames = _frames(*size, 9)
    ref = np.concatenate(_run(preset, frames, fast=False))
    got = np.concatenate(_run(preset, frames, fast=True))
    assert len(ref) > 5000  # a moving scene: many threshold events
    on_ref, on_got = int(ref["p"].sum()), int(got["p"].sum())
    assert abs(on_got - on_ref) <= 0.005 * on_ref
    assert abs((len(got) - on_got) - (len(ref) - on_ref)) <= 0.005 * (len(ref) - on_ref)
    q = [0.25, 0.5, 0.75]
    assert np.allclose(np.quantile(got["t"], q), np.quantile(ref["t"], q), atol=2)
    n = min(len(ref), len(got))
    assert np.mean(ref[:n] == got[:n]) >= 0.995


def test_compiled_path_keeps_noise_and_refractory_statistics_in_the_dark() -> None:
    # A dim scene that barely moves: the events are mostly noise, split by threshold
    # crossings and held off by the refractory period.
    preset = _preset("evk1-vga", 160, 120)
    frames = [(f // 12).astype(np.uint8) for f in _frames(160, 120, 12)]
    ref = np.concatenate(_run(preset, frames, fast=False))
    got = np.concatenate(_run(preset, frames, fast=True))
    assert len(ref) > 100
    assert abs(len(got) - len(ref)) <= 0.005 * len(ref) + 2
    assert abs(int(got["p"].sum()) - int(ref["p"].sum())) <= 0.005 * len(ref) + 2


@pytest.mark.parametrize("fast", [False, True])
def test_step_pixels_counts_the_events_of_step(fast) -> None:
    preset = _preset("evk1-vga", 160, 120)
    frames = _frames(160, 120, 5)
    events = _run(preset, frames, fast)
    flats = _run(preset, frames, fast, pixels=True)
    hw = 160 * 120
    for ev, flat in zip(events, flats, strict=True):
        want = (1 - ev["p"].astype(np.int64)) * hw + ev["y"].astype(np.int64) * 160 + ev["x"]
        assert np.array_equal(np.sort(flat), np.sort(want))


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("f", [1, 4])
def test_event_window_pools_and_forgets(compiled, f) -> None:
    rng = np.random.default_rng(0)
    h, w = 12, 16
    win = EventWindow((h, w), window_s=0.05, factor=f)
    win._compiled = compiled  # the numba scatter and the numpy add.at / bincount paths
    steps, kept_as = [], set()
    for k in range(1, 8):
        # Up to ~3 events per bin, or fewer events than half the bins: both ways to keep a
        # step (its counts, its indices), on either path.
        n = int(rng.integers(0, 1200)) if k % 2 else int(rng.integers(0, h * w // f**2))
        flat = rng.integers(0, 2 * h * w, size=n)
        win.add_flat(flat, 0.02 * k)
        kept_as.add(win._chunks[-1][2])
        steps.append(flat)
    assert kept_as == {True, False}
    kept = np.concatenate(steps[-3:])  # steps ending within (t - 0.05, t]: the last three
    c, rest = np.divmod(kept, h * w)
    y, x = np.divmod(rest, w)
    want = np.zeros((2, h // f, w // f), np.int64)
    np.add.at(want, (c, y // f, x // f), 1)
    assert np.array_equal(win.counts(), want)
    assert win.counts().dtype == np.uint16


@pytest.mark.parametrize("compiled", [False, True])
def test_event_window_counts_saturate_at_the_uint16_top(compiled) -> None:
    win = EventWindow((4, 4), window_s=1.0)
    win._compiled = compiled
    win.add_flat(np.full(70_000, 5), 0.1)  # one pixel's ON count past 65535
    win.add_flat(np.array([6, 6, 20]), 0.2)
    c = win.counts()
    assert c.dtype == np.uint16
    assert c[0, 1, 1] == 65535 and c[0, 1, 2] == 2 and c[1, 1, 0] == 1 and c.sum() == 65538


def _record_routes(monkeypatch) -> tuple[list, object]:
    """Record each step's rates route: (True, keep) where its terms were left to the pixels
    kernel (into the caches if keep), (False, None) where the caches served. Returns the list
    and the unpatched ``FastSignal._cache``."""
    from evgrasp.perception.events import signal_kernel as sk

    cache = sk.FastSignal._cache
    routes = []

    def spy(self, em, lam, consts, parts, defer=False):
        keep = cache(self, em, lam, consts, parts, defer)
        routes.append((keep is not None, keep))
        return keep

    monkeypatch.setattr(sk.FastSignal, "_cache", spy)
    return routes, cache


def _dense_kernel_first(monkeypatch, cache) -> None:
    """The reference route: every step's terms from the rates kernels ahead of the pixels
    kernel (``cache``: the unpatched ``FastSignal._cache``)."""
    from evgrasp.perception.events import signal_kernel as sk

    monkeypatch.setattr(sk.FastSignal, "_cache", lambda self, em, lam, c, parts, defer=False:
                        cache(self, em, lam, c, parts, False))  # fmt: skip


@pytest.mark.parametrize("name", ["evk1-vga", "prophesee-hd"])  # beta != 1; order 2
def test_terms_in_the_pixels_kernel_give_the_dense_kernels_events(name, monkeypatch) -> None:
    """A step where most pixels changed computes their terms inside the pixels kernel, block
    by block: the same events, bit for bit, as the dense rates kernel run first, on one
    thread and on two (slices and blocks that do not line up)."""
    import numba

    from evgrasp.perception.events import signal_kernel as sk

    preset = _preset(name, 200, 150)  # 30,000 pixels: blocks of 4096 end inside a slice
    frames = _frames(200, 150, 5)
    calls, cache = _record_routes(monkeypatch)
    with sk.kernel_threads(1):
        fused = _run(preset, frames, fast=True)
    assert len(calls) == 4 and all(d for d, _ in calls)  # every step's terms in the kernel
    _dense_kernel_first(monkeypatch, cache)
    separate = _run(preset, frames, fast=True)
    assert sum(len(e) for e in fused) > 5000
    for a, b in zip(fused, separate, strict=True):
        assert np.array_equal(a, b)
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    monkeypatch.setattr(sk.FastSignal, "_cache", cache)
    for a, b in zip(_run(preset, frames, fast=True), separate, strict=True):  # two threads
        assert np.array_equal(a, b)


def test_terms_kept_in_blocks_only_are_recomputed_before_a_listed_step(monkeypatch) -> None:
    """A step where most pixels changed keeps their terms in its blocks only; the next step
    with few changes must then compute every pixel's (into the caches) before a later one
    lists the changed pixels: the events equal those of the dense kernel run first, bit for
    bit, over big change, small change, small change, big change."""

    preset = _preset("evk1-vga", 160, 120)
    big = _frames(160, 120, 3)
    rng = np.random.default_rng(3)

    def touched(img):  # ~2 % of the pixels one level brighter
        out = img.copy()
        sel = rng.random(img.shape[:2]) < 0.02
        out[sel] = np.minimum(out[sel].astype(np.int16) + 6, 255).astype(np.uint8)
        return out

    f2 = touched(big[1])
    f3 = touched(f2)
    frames = [big[0], big[1], f2, f3, big[2]]
    routes, cache = _record_routes(monkeypatch)
    got = _run(preset, frames, fast=True)
    # Kept in blocks only; every pixel's again (into the caches); listed; blocks only.
    assert routes == [(True, False), (True, True), (False, None), (True, False)]
    _dense_kernel_first(monkeypatch, cache)
    ref = _run(preset, frames, fast=True)
    assert sum(len(e) for e in ref) > 2000
    for a, b in zip(got, ref, strict=True):
        assert np.array_equal(a, b)


def test_parallel_kernels_give_the_serial_kernels_events() -> None:
    """The kernels split the pixels into one slice per thread and join the lists in order:
    one thread and two give the same events, in the same order, bit for bit (slices that
    overflow the event buffers included: the first call's buffer is smaller than a step)."""
    import numba

    from evgrasp.perception.events.signal_kernel import kernel_threads

    preset = _preset("evk1-vga", 320, 240)
    frames = _frames(320, 240, 5)
    with kernel_threads(1):
        one = _run(preset, frames, fast=True)
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    two = _run(preset, frames, fast=True)
    assert max(len(e) for e in one) > 1 << 16  # a step overflowed the first buffer
    for a, b in zip(one, two, strict=True):
        assert np.array_equal(a, b)


def test_counting_sort_orders_events_as_numpys_stable_argsort() -> None:
    """The compiled path's time sort: the records in the order of ``argsort(kind="stable")``,
    ties included (many events share a microsecond), x / y from the flat index, and the
    fallback for a long sparse span."""
    from evgrasp.perception.events.signal_kernel import sorted_events
    from evgrasp.perception.events.types import EVENT_DTYPE

    rng = np.random.default_rng(3)
    for t in (rng.uniform(0.10, 0.12, 50_000), rng.uniform(0.0, 100.0, 300), np.zeros(0)):
        idx = rng.integers(0, 640 * 480, t.size)
        on = rng.integers(0, 2, t.size).astype(bool)
        ev = sorted_events(t, idx, on, 640, EVENT_DTYPE)
        want = np.floor(t * 1e6).astype(np.int64)
        order = np.argsort(want, kind="stable")
        assert np.array_equal(ev["t"], want[order])
        assert np.array_equal(ev["y"].astype(np.int64) * 640 + ev["x"], idx[order])
        assert np.array_equal(ev["p"], on[order].astype(np.uint8))


def test_emulators_in_several_threads_run_and_give_their_events() -> None:
    """Emulators stepped from two Python threads at once (the parallel kernels' launches take
    turns: numba's workqueue pool is not documented safe for concurrent launches): each
    thread's emulator gives the events it gives alone (no state shared between them)."""
    import threading

    preset = _preset("evk1-vga", 160, 120)
    frames = _frames(160, 120, 6)
    alone = _run(preset, frames, fast=True)
    out: list = [None, None]

    def work(k: int) -> None:
        out[k] = _run(preset, frames, fast=True)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for got in out:
        assert got is not None and all(
            np.array_equal(a, b) for a, b in zip(alone, got, strict=True)
        )


@pytest.mark.parametrize("distortion", [True, False])
def test_compiled_photocurrent_of_a_render_has_the_numpy_paths_bits(distortion) -> None:
    """8-bit renders (flipped views, as the renderer returns them): the compiled photocurrent
    (channel tables, then OpenCV's bilinear order with fused multiply-adds) is bit for bit the
    numpy / OpenCV path's, and within float32 rounding (a few ulp through the resampling) of the
    float image's photocurrent."""
    preset = _preset("evk1-vga", 160, 120)
    rng = np.random.default_rng(3)
    fast = EventEmulator(preset, fast=True, distortion=distortion)
    ref = EventEmulator(preset, fast=False, distortion=distortion)
    assert (fast._maps is not None) is distortion
    for _ in range(3):
        img = np.flipud(rng.integers(0, 256, (120, 160, 3), dtype=np.uint8))
        want = ref.photocurrent(img)
        assert np.array_equal(fast.photocurrent(img), want)
        linear = ref.photocurrent(img.astype(np.float32) / np.float32(255))
        assert np.allclose(want, linear, rtol=5e-6, atol=0)


@pytest.mark.parametrize("name", ["evk1-vga", "prophesee-hd"])  # beta != 1; order 2
def test_dense_and_listed_rates_kernels_give_the_same_bits(name) -> None:
    """Most pixels changed (a video frame): the hazards, leak drift and photoreceptor steps
    come from the vectorised all-pixel kernel; they equal the listed-pixel kernel's bit for
    bit, dark pixels (the saturated suppression ratio, the ``expm1`` photoreceptor) included."""
    from evgrasp.perception.events import signal_kernel as sk

    preset = _preset(name, 160, 120)
    rng = np.random.default_rng(7)
    em = EventEmulator(preset, scene_lux=30.0, seed=0, fast=True)
    em.reset(rng.random((120, 160)).astype(np.float32), 0.0)
    fs = em._fast
    lam = em.photocurrent(rng.random((120, 160)).astype(np.float32) ** 3).ravel()
    lam[::11] = np.float32(1e-3)  # a few nearly dark pixels
    consts = fs._consts(em, 0.02)
    caches = (fs.lam_c, fs.log_c, fs.ron_c, fs.roff_c, fs.lth_c, fs.alpha_c)
    out = []
    for dense in (True, False):
        fs.invalidate()
        for c in caches[1:]:
            c[:] = -1.0
        if dense:
            fs._cache(em, lam, consts, 1)  # every pixel changed: the dense kernel
        else:
            k = sk._kernels()
            m = k["changed"](lam, fs.lam_c, fs.changed, fs.values)
            z, bits = fs._scratch[3], fs._scratch[4]
            k["alpha"](lam, fs.alpha_c, z, bits, consts[3], consts[4], consts[2], 1)
            logs = np.log(fs.values[:m])
            k["rates"](fs.changed, m, lam, logs, em._theta_on, em._theta_off, em._gain,
                       em._leak_dark, em._leak_photo, em._c_on, em._c_off, em._hot_on, *caches,
                       consts, *fs._scratch, 1)  # fmt: skip
        out.append([c.copy() for c in caches])
        # Both branches of each special case were taken.
        assert np.any(fs._scratch[1] > 30.0) and np.any(fs._scratch[1] < 30.0)
    alpha = out[0][5]
    # 1 - exp(z) below z = -0.1, the series above: both taken, and saturated pixels.
    assert np.any(alpha == 1.0) and np.any((alpha > 0.1) & (alpha < 1.0)) and np.any(alpha < 0.09)
    p = preset.pixel
    z = p.photoreceptor_bandwidth_max * lam / (lam + np.float64(p.photoreceptor_corner))
    exact = -np.expm1(z * (-2.0 * np.pi * 0.02))
    assert np.max(np.abs(alpha / exact - 1.0)) < 1e-6
    for a, b in zip(*out, strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize(
    ("env", "expected"),
    [({}, SPIN_COUNT), ({"OMP_WAIT_POLICY": "ACTIVE"}, None), ({"GOMP_SPINCOUNT": "7"}, "7")],
)
def test_kernels_shorten_openmps_idle_spin_unless_the_user_chose(env, expected, tmp_path) -> None:
    # Before the first parallel launch loads OpenMP (which reads the variable once).
    code = (
        "import os, evgrasp\n"
        "from evgrasp.perception.events import photocurrent_kernel, signal_kernel\n"
        "assert 'GOMP_SPINCOUNT' not in os.environ or os.environ['GOMP_SPINCOUNT'] == '7'\n"
        "signal_kernel._kernels()\n"
        "print(os.environ.get('GOMP_SPINCOUNT'))\n"
    )
    base = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    # From a folder without the source checkout: the installed package (a regular install's
    # evgrasp/ folder in the checkout lacks the subpackages mapped from envs/, ...).
    proc = subprocess.run([sys.executable, "-c", code], env={**base, **env}, capture_output=True,
                          text=True, timeout=120, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[-1] == str(expected)
