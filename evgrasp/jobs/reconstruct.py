"""``evgrasp reconstruct``: a reflectance image from a static recording, and its evaluation.

A recording: ``evgrasp reconstruct REC --out IMAGE.png [--preset P] [--lux L] [--window
T0:T1] [--flat-dark F --flat-bright F]`` writes a 16-bit PNG encoded as ``evgrasp emulate``
reads pictures (sRGB print values through :mod:`evgrasp.core.surface`, ``--linear`` for
linear reflectance), so that emulate -> reconstruct gives back the picture, and
``IMAGE.npz`` beside it (``reflectance``, ``sigma``, ``scale_px``, ``motion``). ``--window``
is in seconds after the first event.

``--sim``: each PNG of ``--images`` (a print, read as ``emulate`` reads it) is emulated
(without lens distortion, so that truth and sensor share pixels) at every ``--lux`` and
``--durations`` with one sensor instance, reconstructed by evgrasp's estimator (without and
with a flat field of two 20 s uniform recordings of the same sensor) and by the two baselines
of :mod:`evgrasp.perception.reconstruct.baselines`; PSNR / SSIM after the affine fit of
:mod:`~evgrasp.perception.reconstruct.metrics`.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from evgrasp.core.errors import UsageError
from evgrasp.core.files import atomic_path, log, write_png
from evgrasp.core.progress import Progress
from evgrasp.jobs.outputs import refuse_overwrite, same_file

METHODS = ("estimator", "estimator_flat", "accumulation", "curve_inversion")
"""The methods ``--sim`` scores (see the module docstring)."""


def _floats(value, name: str) -> list[float]:
    """Positive numbers from a list (the parser's) or comma-separated text (a caller's)."""
    if isinstance(value, str):
        try:
            value = [float(v) for v in value.split(",") if v.strip()]
        except ValueError:
            raise UsageError(f"{name} must be comma-separated numbers, got {value!r}") from None
    values = [float(v) for v in value]
    if not values or any(not np.isfinite(v) or v <= 0 for v in values):
        raise UsageError(f"{name} must be positive numbers, got {value!r}")
    return values


def _window(value) -> tuple[float, float] | None:
    """``--window``: (T0, T1) [s] from the parser, or ``T0:T1`` text from a caller."""
    if not value:
        return None
    if isinstance(value, str):
        try:
            value = tuple(float(v) for v in value.split(":"))
        except ValueError:
            raise UsageError(f"--window must be T0:T1 in seconds, got {value!r}") from None
    if len(value) != 2 or not 0 <= value[0] < value[1]:
        raise UsageError(f"--window needs 0 <= T0 < T1, got {value!r}")
    return float(value[0]), float(value[1])


def sidecar_path(out: Path, inputs: list[str]) -> Path:
    """Where the float image goes: ``OUT.npz`` beside the PNG, unless that is one of the
    inputs (``reconstruct rec.npz --out rec.png``), then ``OUT.reconstruction.npz``."""
    npz = out.with_suffix(".npz")
    if any(same_file(npz, i) for i in inputs):
        npz = out.with_suffix(".reconstruction.npz")
    return npz


def encode_png(path: Path, rho: np.ndarray, linear: bool) -> None:
    """16-bit gray PNG of reflectance, encoded as the print values that `evgrasp emulate`
    reads back as ``rho`` (:func:`evgrasp.core.surface.print_values`; linear if asked)."""
    from evgrasp.core.surface import print_values

    v = print_values(rho, linear=linear)
    img = np.round(v * 65535).astype(np.uint16)
    with atomic_path(path, ".png") as tmp:
        if not cv2.imwrite(str(tmp), img):
            raise OSError(f"cannot write {path}")


def _counts_of(path: str, preset) -> tuple[np.ndarray, float]:
    from evgrasp.perception.events.accumulate import count_frames
    from evgrasp.perception.events.io import read_events

    ev, _ = read_events(path, width=preset.width, height=preset.height)
    if len(ev) < 2:
        raise UsageError(f"{path}: too few events for a flat field")
    return count_frames(ev, (preset.height, preset.width)), (
        int(ev["t"][-1]) - int(ev["t"][0]) + 1
    ) * 1e-6


def cmd_reconstruct(args: argparse.Namespace) -> dict:
    from evgrasp.perception.events import get_preset

    preset = get_preset(args.preset)
    if args.sim:
        return run_sim(args, preset)
    if not args.recording or not args.out:
        raise UsageError("give a RECORDING and --out IMAGE.png (or --sim)")
    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise UsageError(f"--out must end in .png, got {args.out!r}")
    if args.lux is not None and len(_floats(args.lux, "--lux")) != 1:
        raise UsageError(f"--lux takes one illuminance for a recording, got {args.lux!r}")
    return run_file(args, preset, out)


def run_file(args: argparse.Namespace, preset, out: Path) -> dict:
    from evgrasp.perception.events.io import read_events
    from evgrasp.perception.reconstruct.reconstruction import flat_field_gain, reconstruct

    lux = None if args.lux is None else _floats(args.lux, "--lux")[0]
    inputs = [f for f in (args.recording, args.flat_dark, args.flat_bright) if f]
    npz = sidecar_path(out, inputs)
    refuse_overwrite([out, npz], inputs)
    span = _window(args.window)
    t0 = time.perf_counter()
    events, info = read_events(args.recording, width=preset.width, height=preset.height)
    if not info.geometry_inferred and (info.width, info.height) != (preset.width, preset.height):
        raise UsageError(
            f"{args.recording} is {info.width}x{info.height}; preset "
            f"{preset.name!r} is {preset.width}x{preset.height} (--preset)"
        )
    window = None
    if span is not None:
        a, b = span
        first = int(events["t"][0]) if len(events) else 0
        window = (first + int(a * 1e6), first + int(b * 1e6))
    gain = None
    if args.flat_dark or args.flat_bright:
        flats = [_counts_of(f, preset) for f in (args.flat_dark, args.flat_bright) if f]
        gain = flat_field_gain(flats)
    rec = reconstruct(events, preset, lux=lux, window=window, gain=gain)
    encode_png(out, rec.reflectance, args.linear)
    if npz != out.with_suffix(".npz"):
        log(f"reconstruct: {out.with_suffix('.npz')} is the input: float image in {npz}")
    with atomic_path(npz, ".npz") as tmp, open(tmp, "wb") as f:
        np.savez_compressed(
            f,
            reflectance=rec.reflectance,
            sigma=rec.sigma,
            scale_px=rec.scale_px,
            motion=rec.motion.mask,
        )
    for w in rec.warnings:
        log(f"reconstruct: warning: {w}")
    result = {
        "recording": str(args.recording),
        "out": str(out),
        "npz": str(npz),
        "encoding": "linear" if args.linear else "srgb",
        "preset": preset.name,
        "lux": rec.lux,
        "lux_estimated": rec.lux_estimated,
        # Without --lux: what the estimate rests on and how sure it is (found, bounds, reason).
        "light": rec.light.as_dict() if rec.light is not None else None,
        "duration_s": rec.duration_s,
        "events": rec.events,
        "events_in_file": len(events),
        "hot_pixels": rec.hot_pixels,
        "dark_branch_pixels": rec.dark_branch_pixels,
        "flat_field": gain is not None,
        "moving_fraction": rec.motion.moving_fraction,
        "flicker": rec.motion.flicker,
        "static": not rec.motion.warning(),
        "warnings": rec.warnings,
        "wall_s": time.perf_counter() - t0,
    }
    if not args.json:
        est = ""
        if rec.light is not None and rec.light.found:
            lo, hi = rec.light.lux_low, rec.light.lux_high
            est = f" (estimated, {lo:.0f}..{hi:.0f}: {rec.light.reason})"
        elif rec.light is not None:
            est = f" (a guess: {rec.light.reason}; pass --lux)"
        print(f"{out} ({rec.duration_s:.2f} s of events, {rec.lux:.0f} lux{est})")
    return result


def run_sim(args: argparse.Namespace, preset) -> dict:
    from evgrasp.perception.events import EventEmulator
    from evgrasp.perception.events.cli import load_surface_png
    from evgrasp.perception.reconstruct import baselines
    from evgrasp.perception.reconstruct.metrics import affine_fit, scores
    from evgrasp.perception.reconstruct.reconstruction import flat_field_gain, reconstruct_counts

    if not args.images:
        raise UsageError("--sim needs --images DIR (PNG files)")
    images = sorted(Path(args.images).glob("*.png"))
    if not images:
        raise UsageError(f"{args.images}: no PNG images")
    if args.out and same_file(args.out, args.images):
        # Its grids would join the pictures (and be read as pictures by the next run).
        raise UsageError(f"--out {args.out} is the --images folder: give another folder")
    durations = _floats(args.durations, "--durations")
    luxes = _floats(args.lux or "30,300", "--lux")
    out_dir = Path(args.out) if args.out else None
    rows = []
    with Progress(len(images) * len(luxes), "reconstruct", enabled=not args.quiet) as bar:
        for k, path in enumerate(images):
            truth = load_surface_png(str(path), preset.width, preset.height, args.linear)
            if truth.ndim == 3:
                truth = truth.mean(axis=2)
            for lux in luxes:
                em = EventEmulator(preset, scene_lux=lux, seed=args.seed + k, distortion=False)
                flats = []
                for level in (0.1, 0.8):  # the calibration's two uniform references
                    flat = np.full_like(truth, level)
                    em.reset(flat)
                    flats.append((em.accumulate_static(flat, 20.0), 20.0))
                gain = flat_field_gain(flats)
                em.reset(truth)
                elapsed, counts = 0.0, np.zeros((2, *truth.shape), np.int64)
                for d in sorted(durations):  # one recording, read at growing windows
                    counts += em.accumulate_static(truth, d - elapsed)
                    elapsed = d
                    t0 = time.perf_counter()
                    ours = reconstruct_counts(counts, d, preset, lux=lux)
                    wall = time.perf_counter() - t0
                    flat = reconstruct_counts(counts, d, preset, lux=lux, gain=gain)
                    acc = baselines.best_blur(baselines.accumulation(counts), truth)
                    inv = baselines.best_blur(
                        baselines.curve_inversion(counts, d, preset, lux), truth
                    )
                    rows.append(
                        {
                            "image": path.name,
                            "lux": lux,
                            "duration_s": d,
                            "estimator": scores(ours.reflectance, truth),
                            "estimator_flat": scores(flat.reflectance, truth),
                            "accumulation": {**acc[2], "blur_px": acc[1]},
                            "curve_inversion": {**inv[2], "blur_px": inv[1]},
                            "estimator_wall_s": wall,
                        }
                    )
                    if out_dir is not None and lux == luxes[0] and d == max(durations):
                        shown = [affine_fit(x, truth) for x in (acc[0], ours.reflectance)]
                        grid = np.concatenate([truth, *shown], axis=1)
                        write_png(
                            out_dir / f"grid_{path.stem}.png",
                            np.round(np.clip(grid, 0, 1) * 255).astype(np.uint8),
                        )
                bar.update(1)
    summary = _summary(rows, luxes, durations)
    if out_dir is not None:
        _plot(summary, luxes, durations, out_dir / "psnr_vs_time.png")
    result = {
        "preset": preset.name,
        "images": len(images),
        "lux": luxes,
        "durations_s": durations,
        "summary": summary,
        "rows": rows,
    }
    if not args.json:
        for key, s in summary.items():
            print(
                f"{key}: estimator {s['estimator']['psnr_db']:.2f} dB, accumulation "
                f"{s['accumulation']['psnr_db']:.2f}, curve inversion "
                f"{s['curve_inversion']['psnr_db']:.2f}, with flat field "
                f"{s['estimator_flat']['psnr_db']:.2f}"
            )
    return result


def _summary(rows: list[dict], luxes, durations) -> dict:
    """Mean PSNR / SSIM per (lux, duration) and method."""
    out = {}
    for lux in luxes:
        for d in durations:
            sel = [r for r in rows if r["lux"] == lux and r["duration_s"] == d]
            out[f"{lux:g}lux_{d:g}s"] = {
                m: {k: float(np.mean([r[m][k] for r in sel])) for k in ("psnr_db", "ssim")}
                for m in METHODS
            }
    return out


def _plot(summary: dict, luxes, durations, path: Path) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        log("reconstruct: no plot (pip install 'evgrasp[plots]')")
        return
    fig, axes = plt.subplots(1, len(luxes), figsize=(5 * len(luxes), 4), squeeze=False)
    for ax, lux in zip(axes[0], luxes, strict=True):
        for m in METHODS:
            ys = [summary[f"{lux:g}lux_{d:g}s"][m]["psnr_db"] for d in durations]
            ax.plot(durations, ys, marker="o", label=m.replace("_", " "))
        ax.set_xscale("log")
        ax.set_xlabel("accumulation time [s]")
        ax.set_ylabel("PSNR [dB]")
        ax.set_title(f"{lux:g} lux")
        ax.grid(alpha=0.3)
    axes[0][0].legend()
    fig.tight_layout()
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
