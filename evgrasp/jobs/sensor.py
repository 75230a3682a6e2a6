"""``evgrasp sensor fit`` and ``evgrasp sensor check``: the pixel model against a real camera.

``fit REC:LUX [REC:LUX ...] [--dark REC] --out PRESET.toml``: each recording (any format
``evgrasp events`` reads) is one static view of a uniform white card, streamed once
(:mod:`evgrasp.perception.events.recording_stats`); LUX is the illuminance measured on the card
(converted with the base preset's optics and ``--card-reflectance``), or at the sensor plane
with ``--sensor-lux``. The fit (:mod:`evgrasp.perception.events.sensor_fit`) writes a preset
file every ``--preset`` option reads, a PNG report (measured vs fitted per-pixel count
distributions and interval histograms per recording) and, with ``--json``, the fitted and
held parameters and the goodness of fit.

``check --preset FILE REC:LUX``: the preset's prediction for that recording against it
(:mod:`evgrasp.perception.events.sensor_check`).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from evgrasp.core.errors import UsageError
from evgrasp.core.files import atomic_path, log

UNCERTAINTY_METHOD = (
    "profile likelihood, quadratic (Gauss-Newton) approximation at the solution, scaled by "
    "the reduced chi-square when above 1; plus the held parameters' prior ranges, propagated "
    "by the linearised shift of the fit when each moves to the ends of its range"
)


def model_error(goodness: dict) -> dict:
    """The model's own error at the fitted levels, which widens every prediction interval:
    the largest relative error of the mean rate, ON and OFF together (at least 3 %), and the
    largest active-fraction error (at least 0.01). (Not per polarity: at a bright level OFF
    is ~1 % of the events, and its relative error, up to 100 % on a few hundred events, says
    little about the total rate's.)"""
    rate = max([abs(g.get("mean_rel_err", 0.0)) for g in goodness.values()] + [0.03])
    active = max([abs(g["active_fraction_fitted"] - g["active_fraction_measured"])
                  for g in goodness.values()] + [0.01])  # fmt: skip
    return {"model_error_rate": rate, "model_error_active": active}


def parse_rec_lux(text: str) -> tuple[str, float]:
    """``PATH:LUX`` (split at the last colon) -> (path, lux)."""
    path, sep, lux = text.rpartition(":")
    if not sep or not path:
        raise UsageError(f"{text!r}: give each recording as REC:LUX (illuminance in lux)")
    try:
        value = float(lux)
    except ValueError:
        raise UsageError(f"{text!r}: the illuminance {lux!r} is not a number") from None
    if not math.isfinite(value) or value <= 0:
        raise UsageError(f"{text!r}: the illuminance must be a positive number of lux")
    return path, value


def read_stats(path: str, preset, quiet: bool):
    """Stream one recording into :class:`RecordingStats` (progress bar over its bytes)."""
    from evgrasp.core.progress import Progress
    from evgrasp.perception.events.io import iter_events
    from evgrasp.perception.events.recording_stats import gather

    p = Path(path)
    if not p.is_file():
        raise UsageError(f"recording {path!r} does not exist")
    info: list = []
    chunks = iter_events(p, chunk=2_000_000, width=None, height=None, info_out=info)
    first = next(chunks, None)
    if first is None or not info:
        raise UsageError(f"{path}: no events")
    meta = info[0]
    if meta.geometry_inferred:
        w, h = preset.width, preset.height
        log(f"sensor: {p.name} has no geometry; taking the preset's {w}x{h}")
    else:
        w, h = meta.width, meta.height

    def all_chunks():
        yield first
        yield from chunks

    with Progress(p.stat().st_size, f"read {p.name}", unit="B", enabled=not quiet) as bar:
        done = [0]

        def tick(ev):
            # Progress by events (about 4 bytes each in RAW / EVT 3; a fair scale elsewhere).
            step = min(len(ev) * 4, p.stat().st_size - done[0])
            done[0] += step
            bar.update(step)

        return gather(all_chunks(), (h, w), on_chunk=tick)


def sensor_lux_of(lux: float, args: argparse.Namespace, preset) -> float:
    """Sensor-plane illuminance [lux] of the white card."""
    if args.sensor_lux:
        return lux
    return lux * args.card_reflectance * preset.optics.sensor_fraction


def cmd_sensor(args: argparse.Namespace) -> dict:
    if args.action == "fit":
        return cmd_fit(args)
    return cmd_check(args)


def cmd_fit(args: argparse.Namespace) -> dict:
    from evgrasp.perception.events import get_preset
    from evgrasp.perception.events.preset_file import write_preset
    from evgrasp.perception.events.presets import PRESETS
    from evgrasp.perception.events.sensor_fit import PARAMS, Recording, fit

    t0 = time.perf_counter()
    if not args.out or not args.out.endswith(".toml"):
        raise UsageError(f"--out must be a .toml preset file, got {args.out!r}")
    if not 0 < args.card_reflectance <= 1:
        raise UsageError(f"--card-reflectance must be in (0, 1], got {args.card_reflectance}")
    base = get_preset(args.base_preset)
    specs = [parse_rec_lux(s) for s in args.recordings]
    from evgrasp.jobs.outputs import refuse_overwrite

    report_path = args.report or str(Path(args.out).with_suffix(".png"))
    refuse_overwrite([args.out, report_path], [*(p for p, _ in specs), args.dark])
    recs = []
    for path, lux in specs:
        stats = read_stats(path, base, args.quiet)
        recs.append(Recording(Path(path).name, stats, sensor_lux_of(lux, args, base)))
    if args.dark:
        recs.append(Recording(Path(args.dark).name, read_stats(args.dark, base, args.quiet), 0.0))
    name = Path(args.out).stem
    res = fit(recs, base, name=name)
    base_name = base.name if base.name in PRESETS else "evk1-vga"
    held_names = [k for k in res.held if k in PARAMS or k == "dead_fraction"]
    provenance = {"recordings": [r.name for r in recs],
                  "sensor_lux": [r.sensor_lux for r in recs], "base": base.name,
                  "free": res.free, "x": [float(v) for v in res.x],
                  "cov": [float(v) for v in res.cov.ravel()], "held": held_names,
                  "held_lo": [res.held[k]["prior"][0] for k in held_names],
                  "held_hi": [res.held[k]["prior"][1] for k in held_names],
                  **model_error(res.goodness)}  # fmt: skip
    write_preset(args.out, res.preset, base_name, provenance)
    report = Path(args.report) if args.report else Path(args.out).with_suffix(".png")
    _report_png(report, recs, res)
    for w in res.warnings:
        log(f"sensor fit: warning: {w}")
    out = {
        "out": args.out,
        "report": str(report),
        "fitted": res.fitted,
        "uncertainty": {"interval_90": res.interval, "method": UNCERTAINTY_METHOD},
        "held": res.held,
        "hot_pixels": res.hot_pixels,
        "refractory_s": res.refractory_s,
        "goodness": res.goodness,
        "warnings": res.warnings,
        "recordings": [
            {
                "file": r.name,
                "sensor_lux": r.sensor_lux,
                "events": r.stats.events,
                "duration_s": r.stats.duration_s,
            }
            for r in recs
        ],
        "wall_s": time.perf_counter() - t0,
    }
    if not args.json:
        print(f"fitted {', '.join(f'{k}={v:.4g}' for k, v in res.fitted.items())}")
        print(f"held {', '.join(res.held) or 'nothing'}")
        print(f"{res.hot_pixels} hot pixels; preset -> {args.out}, report -> {report}")
    return out


def cmd_check(args: argparse.Namespace) -> dict:
    from evgrasp.perception.events import get_preset
    from evgrasp.perception.events.preset_file import fit_table
    from evgrasp.perception.events.recording_stats import static_check
    from evgrasp.perception.events.sensor_check import (
        INTERVAL_STATS,
        compare,
        predict,
        predict_interval,
        sampling_margin,
        summary,
    )

    if not args.preset:
        raise UsageError("sensor check needs --preset FILE (or a built-in preset name)")
    if len(args.recordings) != 1:
        raise UsageError("sensor check takes one REC:LUX")
    preset = get_preset(args.preset)
    path, lux = parse_rec_lux(args.recordings[0])
    stats = read_stats(path, preset, args.quiet)
    if stats.shape != (preset.height, preset.width):
        raise UsageError(f"{path} is {stats.shape[1]}x{stats.shape[0]}; preset "
                         f"{preset.name!r} is {preset.width}x{preset.height}")  # fmt: skip
    chk = static_check(stats)
    warnings = [] if chk.static else [f"{Path(path).name}: {chk.reason}"]
    measured = summary(stats.counts, stats.duration_s)
    s_lux = sensor_lux_of(lux, args, preset)
    predicted = predict(preset, s_lux, stats.duration_s, seed=args.seed)
    model, interval = predict_interval(preset, fit_table(args.preset), s_lux, stats.duration_s,
                                       seed=args.seed, emulated=predicted)  # fmt: skip
    margin = sampling_margin(measured, stats.counts)
    within = {k: bool(interval[k][0] - margin[k] <= measured[k] <= interval[k][1] + margin[k])
              for k in INTERVAL_STATS}  # fmt: skip
    out = {"preset": preset.name, "recording": path, "sensor_lux": s_lux,
           "duration_s": stats.duration_s, "predicted": predicted, "measured": measured,
           "predicted_interval": interval, "within_interval": within,
           "measured_margin": margin, "model_estimate": model,
           "errors": compare(predicted, measured), "warnings": warnings}  # fmt: skip
    for w in warnings:
        log(f"sensor check: warning: {w}")
    if not args.json:
        for k in ("median_on_hz", "median_off_hz", "on_fraction", "active_fraction"):
            print(f"{k:16s} predicted {predicted[k]:.4g}  measured {measured[k]:.4g}")
        for k in INTERVAL_STATS:
            lo, hi = interval[k]
            print(f"{k:16s} 90 % interval [{lo:.4g}, {hi:.4g}]  measured {measured[k]:.4g}")
    return out


def _report_png(path: Path, recs, res) -> None:
    """Measured vs fitted, one column per recording: count tails P(n >= k) (ON, OFF) and the
    same-pixel interval histogram (measured vs the fitted preset emulated)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from evgrasp.perception.events.emulator import EventEmulator
    from evgrasp.perception.events.recording_stats import INTERVAL_EDGES_S, gather
    from evgrasp.perception.events.sensor_fit import TAIL_K, TailModel, hot_bounds, measured_tails

    hot = np.zeros(recs[0].stats.shape, bool)
    for x, y, _ in res.preset.hot_pixels:
        hot[y, x] = True
    model = TailModel(res.preset, recs)
    pred, _, _ = model.predict(res.preset.pixel, hot_bounds(recs))
    fig, axes = plt.subplots(2, len(recs), figsize=(4.2 * len(recs), 7.0), squeeze=False)
    centres = np.sqrt(INTERVAL_EDGES_S[1:] * INTERVAL_EDGES_S[:-1])
    for j, (rec, (f_on, f_off, _, _)) in enumerate(zip(recs, pred, strict=True)):
        m_on, m_off, *_ = measured_tails(rec, ~hot)
        ax = axes[0, j]
        ax.loglog(TAIL_K, np.maximum(m_on, 1e-7), "o", color="C0", label="ON measured")
        ax.loglog(TAIL_K, np.maximum(f_on, 1e-7), "-", color="C0", label="ON fitted")
        ax.loglog(TAIL_K, np.maximum(m_off, 1e-7), "s", color="C3", label="OFF measured")
        ax.loglog(TAIL_K, np.maximum(f_off, 1e-7), "-", color="C3", label="OFF fitted")
        ax.set_title(f"{rec.name}: {rec.sensor_lux:.3g} lux at the sensor", fontsize=9)
        ax.set_xlabel("events per pixel k")
        ax.set_ylabel("share of pixels with >= k")
        ax.set_ylim(1e-6, 1.5)
        ax.legend(fontsize=7)
        # Interval histograms: the fitted preset emulated for (at most) 10 s at this light.
        t = min(rec.stats.duration_s, 10.0)
        lux = max(rec.sensor_lux, 1e-12) / res.preset.optics.sensor_fraction
        em = EventEmulator(res.preset, scene_lux=lux, seed=1, distortion=False)
        img = np.full(em.shape, 1.0 if rec.sensor_lux > 0 else 0.0, np.float32)
        em.reset(img)
        sim = gather(em.static(img, t), em.shape)
        ax = axes[1, j]
        for hist, style, label in ((rec.stats.intervals, "o", "measured"),
                                   (sim.intervals, "-", "fitted (emulated)")):  # fmt: skip
            total = max(hist.sum(), 1)
            ax.semilogx(centres, hist / total, style, label=label)
        ax.set_xlabel("same-pixel interval [s]")
        ax.set_ylabel("share of intervals")
        ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)
