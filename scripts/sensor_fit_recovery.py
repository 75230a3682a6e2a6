"""Parameter recovery and prediction of ``evgrasp sensor fit`` on emulated cameras.

python scripts/sensor_fit_recovery.py [--presets 5] [--size 320x240] [--seconds 30] [--json]

For each of ``--presets`` random cameras (the evk1-vga pixel model with every fitted parameter
drawn around its value, a fast-leak tail population and pixels without the light-driven leak
included, a fixed sensor instance per camera): record a uniform white card at three light
levels (3, 100 and 1000 lux at the sensor, ``--seconds`` each: one noise-rich, two
leak-dominated 10x apart, which separate the dark and light-driven leak) plus a 1 s
lens-capped recording, as EVT 3.0 files; fit them with the ``evgrasp sensor fit`` command;
compare the fitted parameters with the truth (and whether the truth is inside each one's 90 %
interval: ``max_abs_rel_error_outside_interval``) and the hot pixels found with the camera's own;
then record a level between them (30 lux) and compare ``evgrasp sensor check``'s prediction
and its 90 % intervals with it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from evgrasp.perception.events import EventEmulator, get_preset, write_preset
from evgrasp.perception.events.io import write_events

LEVELS = (3.0, 100.0, 1000.0)
"""Fitted light levels, [lux] at the sensor."""
THIRD = 30.0
"""The level the fit has not seen, [lux] at the sensor."""


def random_camera(base, rng: np.random.Generator, seed: int):
    """A camera of the base's model with every fitted parameter drawn around its value."""
    p = base.pixel

    def f(lo, hi):
        return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))

    px = dataclasses.replace(
        p,
        noise_bandwidth_max=p.noise_bandwidth_max * f(0.7, 1.4),
        noise_exponent=float(rng.uniform(1.05, 1.4)),
        theta_off=p.theta_on * f(1.1, 1.6),
        noise_gain_sigma=float(rng.uniform(0.4, 0.8)),
        leak_rate=p.leak_rate * f(0.5, 2.0),
        leak_sigma=float(rng.uniform(1.5, 2.6)),
        leak_photo=p.leak_photo * f(0.5, 2.0),
        leak_photo_sigma=float(rng.uniform(0.2, 0.5)),
        tail_fraction=float(rng.uniform(0.01, 0.04)),
        tail_rate=f(0.6, 2.0),
        tail_sigma=float(rng.uniform(0.3, 0.6)),
        photo_silent_fraction=float(rng.uniform(0.02, 0.08)),
    )
    return dataclasses.replace(base, name=f"camera-{seed}", pixel=px, sensor_seed=seed)


def record(camera, sensor_lux: float, seconds: float, path: Path, seed: int) -> EventEmulator:
    lux = max(sensor_lux, 1e-12) / camera.optics.sensor_fraction
    em = EventEmulator(camera, scene_lux=lux, seed=seed, distortion=False)
    img = np.full(em.shape, 1.0 if sensor_lux > 0 else 0.0, np.float32)
    em.reset(img)
    write_events(path, em.static(img, seconds), camera.width, camera.height)
    return em


def truth_values(p) -> dict:
    return {
        "noise_bandwidth_max": p.noise_bandwidth_max,
        "noise_exponent": p.noise_exponent,
        "theta_ratio": p.theta_off / p.theta_on,
        "noise_gain_sigma": p.noise_gain_sigma,
        "leak_rate": p.leak_rate,
        "leak_sigma": p.leak_sigma,
        "leak_photo": p.leak_photo,
        "leak_photo_sigma": p.leak_photo_sigma,
        "tail_fraction": p.tail_fraction,
        "tail_rate": p.tail_rate,
        "tail_sigma": p.tail_sigma,
        "photo_silent_fraction": p.photo_silent_fraction,
        "refractory": p.refractory,
    }


def recovery_keys(rows: list[dict]) -> list[str]:
    """Parameters fitted for at least one camera (the others were held for all)."""
    return sorted({k for r in rows for k in r["rel_errors"]})


def evgrasp(*args: str, cwd: Path) -> dict:
    proc = subprocess.run([sys.executable, "-m", "evgrasp.cli", *args, "--json", "--quiet"],
                          capture_output=True, text=True, cwd=cwd)  # fmt: skip
    if proc.returncode != 0:
        raise SystemExit(f"evgrasp {' '.join(args)} failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", type=int, default=5)
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.lower().split("x"))
    vga = get_preset("evk1-vga")
    s = w / vga.width
    base = vga.with_(name="base", width=w, height=h, fx=vga.camera.fx * s, fy=vga.camera.fy * s,
                     cx=(w - 1) / 2, cy=(h - 1) / 2, k1=0.0, k2=0.0)  # fmt: skip
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        write_preset(d / "base.toml", base, "evk1-vga")
        for i in range(args.presets):
            cam = random_camera(base, np.random.default_rng([args.seed, i]), 1000 + i)
            recs = []
            for k, lux in enumerate(LEVELS):
                path = d / f"cam{i}_{lux:g}lux.raw"
                em = record(cam, lux, args.seconds, path, seed=10 * i + k)
                recs.append(f"{path}:{lux}")
            record(cam, 0.0, 1.0, d / f"cam{i}_dark.raw", seed=10 * i + 8)
            out = d / f"cam{i}.toml"
            fit = evgrasp("sensor", "fit", *recs, "--dark", str(d / f"cam{i}_dark.raw"),
                          "--sensor-lux", "--base-preset", str(d / "base.toml"),
                          "--out", str(out), cwd=d)  # fmt: skip
            truth = truth_values(cam.pixel)
            errors = {k: v / truth[k] - 1 for k, v in fit["fitted"].items() if k in truth}
            ci = fit["uncertainty"]["interval_90"]
            contains = {k: bool(ci[k][0] <= truth[k] <= ci[k][1]) for k in ci if k in truth}
            true_hot = {(int(x), int(y)) for y, x in zip(*np.nonzero(em.sensor.hot), strict=True)}
            from evgrasp.perception.events import load_preset

            found = {(x, y) for x, y, _ in load_preset(out).hot_pixels}
            third = d / f"cam{i}_{THIRD:g}lux.raw"
            record(cam, THIRD, args.seconds, third, seed=10 * i + 9)
            chk = evgrasp("sensor", "check", "--preset", str(out), f"{third}:{THIRD}",
                          "--sensor-lux", cwd=d)  # fmt: skip
            rows.append({
                "camera": i,
                "rel_errors": errors,
                "truth_in_interval": contains,
                "interval": ci,
                "held": fit["held"],
                "hot_true": len(true_hot),
                "hot_found": len(found),
                "hot_recall": len(true_hot & found) / max(len(true_hot), 1),
                "fit_wall_s": fit["wall_s"],
                "prediction": chk["errors"],
                "within_interval": chk["within_interval"],
                "mean_rate_interval_ratio": (chk["predicted_interval"]["mean_rate_hz"][1]
                                             / max(chk["predicted_interval"]["mean_rate_hz"][0],
                                                   1e-300)),
                "predicted_interval": chk["predicted_interval"],
                "fitted": fit["fitted"],
                "predicted": chk["predicted"],
                "measured": chk["measured"],
            })  # fmt: skip
            if not args.json:
                worst = max(errors.items(), key=lambda kv: abs(kv[1]))
                e = chk["errors"]
                print(f"camera {i}: worst parameter {worst[0]} {worst[1]:+.1%}; hot recall "
                      f"{rows[-1]['hot_recall']:.2f} ({len(found)} found, {len(true_hot)} true); "
                      f"at {THIRD:g} lux median ON {e['median_on_rel_err']:+.1%}, OFF "
                      f"{e['median_off_rel_err']:+.1%}, ON fraction "
                      f"{e['on_fraction_abs_err']:+.3f}", file=sys.stderr)  # fmt: skip
    summary = {
        "presets": rows,
        "max_abs_rel_error": {
            k: max(abs(r["rel_errors"][k]) for r in rows if k in r["rel_errors"])
            for k in recovery_keys(rows)
        },
        "max_abs_rel_error_outside_interval": {
            k: max(
                (
                    abs(r["rel_errors"][k])
                    for r in rows
                    if k in r["rel_errors"] and not r["truth_in_interval"].get(k, False)
                ),
                default=0.0,
            )
            for k in recovery_keys(rows)
        },
        "min_hot_recall": min(r["hot_recall"] for r in rows),
        "all_within_interval": all(all(r["within_interval"].values()) for r in rows),
        "max_mean_rate_interval_ratio": max(r["mean_rate_interval_ratio"] for r in rows),
        "max_abs_prediction": {
            k: max(abs(r["prediction"][k]) for r in rows) for k in rows[0]["prediction"]
        },
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
