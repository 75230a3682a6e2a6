"""``evgrasp bench TARGET``: benchmarks whose numbers go into closing notes (not timed tests).

Each target prints one JSON object with ``--json``; ratios are measured in the same run.
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
import time

import numpy as np

from evgrasp.core.files import log


def _scene_radiance() -> np.ndarray:
    """Event-camera radiance of the default grasp scene, overhead mount. (480, 640, 3)."""
    import mujoco

    from evgrasp.envs.rendering import SceneRenderer
    from evgrasp.envs.scene import SceneOptions, build_scene, reset_home

    model = build_scene(SceneOptions(camera_mount="overhead"))
    data = mujoco.MjData(model)
    reset_home(model, data)
    r = SceneRenderer(model)
    try:
        return r.radiance(data)
    finally:
        r.close()


def bench_emulator(args: argparse.Namespace) -> dict:
    """Static accumulation, reference path, signal path vs render, and 60 s peak memory."""
    import mujoco

    from evgrasp.envs.rendering import SceneRenderer
    from evgrasp.envs.scene import SceneOptions, build_scene, reset_home
    from evgrasp.perception.events import EventEmulator
    from evgrasp.perception.events.pixel import simulate_reference

    out: dict = {}
    radiance = _scene_radiance()
    # 1. Fast static path: 20 s accumulation at 640 x 480 of the grasp scene.
    em = EventEmulator(seed=0)
    em.reset(radiance)
    em.accumulate_static(radiance, 0.5)  # warm-up
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        counts = em.accumulate_static(radiance, 20.0)  # cheap at any size: not scaled
        times.append(time.perf_counter() - t0)
    static_s = float(np.median(times))
    out["static_20s_vga_s"] = static_s
    out["static_20s_vga_events"] = int(counts.sum())
    log(f"bench: static 20 s VGA accumulation {static_s:.3f} s ({counts.sum()} events)")
    # 2. Reference path on a crop at equal statistics, scaled per pixel-second.
    crop = (slice(200, 248), slice(280, 344))
    lam = em.photocurrent(radiance)[crop]
    # Every per-pixel field of the sensor, cropped (whatever fields the pixel model has).
    fields = dataclasses.fields(em.sensor)
    sensor = dataclasses.replace(
        em.sensor, **{f.name: getattr(em.sensor, f.name)[crop] for f in fields}
    )
    dt, dur = em.preset.pixel.refractory / 2, args.reference_seconds
    t0 = time.perf_counter()
    ref = simulate_reference(
        lambda t: lam, 0.0, dur, dt, sensor, em.preset.pixel, np.random.default_rng(1)
    )
    ref_s = time.perf_counter() - t0
    ref_per_pixel_s = ref_s / (lam.size * dur)
    ref_vga_20s = ref_per_pixel_s * 640 * 480 * 20.0
    out["reference_20s_vga_s_extrapolated"] = ref_vga_20s
    out["reference_dt_s"] = dt
    out["reference_events_crop"] = len(ref)
    out["static_speedup_vs_reference"] = ref_vga_20s / static_s
    log(f"bench: reference path {ref_vga_20s:.0f} s extrapolated -> {ref_vga_20s / static_s:.0f}x")
    # 3. Signal path per frame vs one MuJoCo VGA render (shadows off), arm moving.
    model = build_scene(SceneOptions(camera_mount="overhead"))
    data = mujoco.MjData(model)
    reset_home(model, data)
    renderer = SceneRenderer(model, shadows=False)
    frames, render_t = [], []
    for _ in range(args.frames):
        data.qpos[model.joint("shoulder_pan_joint").qposadr[0]] += 0.004
        mujoco.mj_forward(model, data)
        t0 = time.perf_counter()
        frames.append(renderer.radiance(data))
        render_t.append(time.perf_counter() - t0)
    renderer.close()
    em2 = EventEmulator(seed=0)
    em2.reset(frames[0])
    step_t, n_ev = [], 0
    for i, f in enumerate(frames[1:], start=1):
        t0 = time.perf_counter()
        n_ev += len(em2.step(f, i * 0.002))
        step_t.append(time.perf_counter() - t0)
    render_ms = 1e3 * float(np.median(render_t[1:]))
    step_ms = 1e3 * float(np.median(step_t))
    out.update(
        render_vga_ms=render_ms, signal_step_vga_ms=step_ms, signal_over_render=step_ms / render_ms
    )
    out["signal_events"] = n_ev
    log(f"bench: signal path {step_ms:.2f} ms/frame vs render {render_ms:.2f} ms")
    # 4. Peak memory of a 60 s VGA run at 5 Hz/pixel, in a fresh process.
    if not args.skip_memory:
        code = (
            "import resource, time, numpy as np\n"
            "from evgrasp.perception.events import EventEmulator, get_preset, count_frames\n"
            "p = get_preset('evk1-vga')\n"
            f"p = p.with_(scene_lux={args.run60_sensor_lux} / p.optics.sensor_fraction)\n"
            "em = EventEmulator(p, seed=0, distortion=False)\n"
            "img = np.ones((480, 640), np.float32)\n"
            "em.reset(img); acc = np.zeros((2, 480, 640), np.int64); n = 0\n"
            "t0 = time.perf_counter()\n"
            "for ev in em.static(img, 60.0):\n"
            "    acc += count_frames(ev, (480, 640)); n += len(ev)\n"
            "el = time.perf_counter() - t0\n"
            "print(n, el, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
        )
        res = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        )
        n, el, rss_kb = res.stdout.split()
        out.update(
            run60_events=int(n), run60_wall_s=float(el), run60_peak_rss_mb=int(rss_kb) / 1024
        )
        log(
            f"bench: 60 s run {n} events in {float(el):.1f} s, peak RSS {int(rss_kb) / 1024:.0f} MB"
        )
    return out
