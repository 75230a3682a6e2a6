"""The thesis's static-response experiments, reproduced in MuJoCo through the event emulator.

One "thesis lab" preset for all four: the scene's own lights (``scene.xml``: key light 0.7,
fill 0.15) at :data:`~evgrasp.perception.events.presets.THESIS_LAB_LUX` and the ``evk1-vga``
sensor, lens distortion on. Nothing is tuned per experiment.

1. ``sensitivity`` (thesis figs 6, 8-10): gray patches on white paper; static sensitivity
   ``S_s`` per patch, with the thesis's theory ``S_s = a ln(1 + 1/sqrt(b R)) + c`` fitted
   (``N = b R`` photo-electrons per integration time for reflectance R, ``dN = sqrt(N)``;
   ``a = 1 / (theta A dt)``; ``c`` the leak background, which the thesis's formula omits).
2. ``color`` (fig 11): papers printed with one channel at 255.
3. ``reflectance`` (fig 12): black plate, scotch tape, transparent bag.
4. ``accumulation`` (fig 16): transparent cube on the black sponge, binary frames over growing
   windows; contrast = fraction of sponge pixels that fired minus that of cube pixels.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import mujoco
import numpy as np

from evgrasp.core.errors import UsageError
from evgrasp.core.files import atomic_path, log, to_json, write_png
from evgrasp.envs import experiment_scenes as xs
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.envs.scene import PARK_Q, arm_qpos_indices
from evgrasp.perception.events import EventEmulator, static_sensitivity
from evgrasp.perception.events.accumulate import binary_frame

GRAY_LEVELS = (0, 30, 60, 90, 120, 150, 180, 210)
WINDOWS_S = (0.5, 1.0, 2.0, 10.0, 20.0, 40.0)
COLOURS = ("red", "green", "blue")
EXCLUDE_TOP = 0.01
"""S_s leaves out each region's busiest 1 % of pixels (hot and large-dark-leak pixels)."""


@dataclass
class ExperimentResult:
    """Table (for ``--json``), figures written, and claims checked against the thesis."""

    name: str
    table: dict
    files: list[str] = field(default_factory=list)
    checks: dict[str, bool] = field(default_factory=dict)


def _render(model: mujoco.MjModel, park: bool = False) -> tuple[mujoco.MjData, np.ndarray]:
    data = mujoco.MjData(model)
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, data, 0)
    if park:
        data.qpos[arm_qpos_indices(model)] = PARK_Q
    mujoco.mj_forward(model, data)
    r = SceneRenderer(model)
    try:
        return data, r.radiance(data)
    finally:
        r.close()


def _project_rect(em: EventEmulator, model, data, rect, shrink: float = 0.2, z: float = 0.001):
    """Mask of a world rectangle (x0, y0, x1, y1) on the table, as the distorted sensor sees it."""
    from evgrasp.envs.cameras import camera_pose_world

    x0, y0, x1, y1 = rect
    dx, dy = (x1 - x0) * shrink / 2, (y1 - y0) * shrink / 2
    corners = np.array([[x0 + dx, y0 + dy, z], [x1 - dx, y0 + dy, z], [x1 - dx, y1 - dy, z],
                        [x0 + dx, y1 - dy, z]])  # fmt: skip
    T = np.linalg.inv(camera_pose_world(model, data, "event_camera"))
    rvec, _ = cv2.Rodrigues(T[:3, :3])
    p = em.preset
    uv, _ = cv2.projectPoints(corners, rvec, T[:3, 3], p.camera.K, p.camera.dist)
    mask = np.zeros((p.height, p.width), np.uint8)
    cv2.fillConvexPoly(mask, np.round(uv.reshape(-1, 2)).astype(np.int32), 1)
    return mask.astype(bool)


def _sheet_rect(model, rect):
    c = model.body("overhead_mount").pos
    x0, y0, x1, y1 = rect
    return (c[0] + x0, c[1] + y0, c[0] + x1, c[1] + y1)


def _s_s(counts: np.ndarray, mask: np.ndarray, duration: float) -> float:
    """S_s per pixel [events / (px s)] over ``mask``, without the busiest :data:`EXCLUDE_TOP`."""
    return static_sensitivity(counts, mask, duration, exclude_top=EXCLUDE_TOP).per_pixel


def _counts(radiance: np.ndarray, duration: float, seed: int, preset) -> np.ndarray:
    em = EventEmulator(preset, seed=seed)
    em.reset(radiance)
    return em.accumulate_static(radiance, duration)


def fit_thesis_curve(
    reflectance: np.ndarray, s_s: np.ndarray, exponent: float | None = 0.5
) -> dict:
    """Fit ``S = a ln(1 + (b R)^-k) + c`` with ``a, b > 0`` and ``c >= 0``.

    ``k = 1/2`` is the thesis's ``dN = sqrt(N)``; ``exponent=None`` also fits ``k``. Grid over
    ``b`` (and ``k``), least squares for ``(a, c)``.
    """
    best = None
    exponents = [exponent] if exponent is not None else np.linspace(0.25, 2.0, 36)
    for k in exponents:
        for b in np.geomspace(1e-4, 1e9, 300):
            basis = np.log1p((b * reflectance) ** -k)
            A = np.stack([basis, np.ones_like(basis)], axis=1)
            (a, c), *_ = np.linalg.lstsq(A, s_s, rcond=None)
            if c < 0:  # background cannot be negative: refit through zero
                a, c = float(basis @ s_s / (basis @ basis)), 0.0
            if a <= 0:
                continue
            err = float(np.sum((a * basis + c - s_s) ** 2))
            if best is None or err < best[0]:
                best = (err, float(a), float(b), float(c), float(k))
    if best is None:
        return {"a": math.nan, "b": math.nan, "c": math.nan, "k": math.nan, "rmse": math.nan}
    err, a, b, c, k = best
    # For N >> 1 only a * b^-k is identifiable (ln(1 + x) ~ x): report it too.
    return {
        "a": a,
        "b": b,
        "c": c,
        "k": k,
        "amplitude": a * b**-k,
        "rmse": math.sqrt(err / len(s_s)),
    }


def thesis_curve(fit: dict, reflectance: np.ndarray) -> np.ndarray:
    """Evaluate a :func:`fit_thesis_curve` result."""
    return fit["a"] * np.log1p((fit["b"] * reflectance) ** -fit["k"]) + fit["c"]


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman rank correlation (average ranks for ties)."""

    def ranks(v):
        order = np.argsort(v, kind="stable")
        r = np.empty(len(v))
        r[order] = np.arange(len(v))
        for val in np.unique(v):
            sel = v == val
            r[sel] = r[sel].mean()
        return r

    rx, ry = ranks(np.asarray(x, float)), ranks(np.asarray(y, float))
    return float(np.corrcoef(rx, ry)[0, 1])


def _ci95(values: np.ndarray) -> tuple[float, float, float]:
    v = np.asarray(values, float)
    half = 1.96 * v.std(ddof=1) / math.sqrt(len(v)) if len(v) > 1 else 0.0
    return float(v.mean()), float(v.mean() - half), float(v.mean() + half)


def _frame_png(counts: np.ndarray) -> np.ndarray:
    return 255 - binary_frame(counts)  # events black on white, as the thesis prints them


def run_sensitivity(
    out: Path, seed: int, trials: int, duration: float = 10.0, preset="evk1-vga"
) -> ExperimentResult:
    model = xs.gray_patch_scene(list(GRAY_LEVELS))
    data, radiance = _render(model)
    em = EventEmulator(preset, seed=seed)
    rects = xs.patch_layout(len(GRAY_LEVELS))
    masks = [_project_rect(em, model, data, _sheet_rect(model, r)) for r in rects]
    per_trial = []
    for k in range(trials):
        counts = _counts(radiance, duration, seed + k, preset)
        per_trial.append([_s_s(counts, m, duration) for m in masks])
        if k == 0:
            write_png(out / "sensitivity_frame_10s.png", _frame_png(counts))
            short = _counts(radiance, 0.3, seed + 1000, preset)
            write_png(out / "sensitivity_frame_0.3s.png", _frame_png(short))
    s = np.array(per_trial)
    mean = s.mean(axis=0)
    refl = xs.gray_reflectance(np.array(GRAY_LEVELS))
    fit = fit_thesis_curve(refl, mean)
    fit_free = fit_thesis_curve(refl, mean, exponent=None)
    rho = spearman(np.array(GRAY_LEVELS), mean)
    rho_trials = [spearman(np.array(GRAY_LEVELS), row) for row in s]
    ratio = float(mean[0] / mean[-1])
    table = {
        "gray": list(GRAY_LEVELS),
        "reflectance": refl.tolist(),
        "s_s": mean.tolist(),
        "s_s_trials": s.tolist(),
        "s_s_per_um2": (mean / 225.0).tolist(),
        "duration_s": duration,
        "spearman": rho,
        "spearman_trials": rho_trials,
        "darkest_over_lightest": ratio,
        "fit": fit,
        "fit_free_exponent": fit_free,
    }
    files = [str(out / "sensitivity_frame_10s.png"), str(out / "sensitivity_frame_0.3s.png")]
    files.append(_plot_sensitivity(out, table))
    checks = {"spearman<=-0.95": rho <= -0.95, "darkest>=5x_lightest": ratio >= 5.0}
    return ExperimentResult("sensitivity", table, files, checks)


def run_color(
    out: Path, seed: int, trials: int, duration: float = 10.0, preset="evk1-vga"
) -> ExperimentResult:
    em = EventEmulator(preset, seed=seed)
    h, w = em.shape
    centre = np.zeros((h, w), bool)
    centre[h // 2 - 100 : h // 2 + 100, w // 2 - 100 : w // 2 + 100] = True
    values: dict[str, list[float]] = {}
    frames = []
    for c, name in enumerate(COLOURS):
        _, radiance = _render(xs.colour_paper_scene(c))
        values[name] = []
        for k in range(trials):
            counts = _counts(radiance, duration, seed + 10 * k + c, preset)
            values[name].append(_s_s(counts, centre, duration))
            if k == 0:
                frames.append(_frame_png(counts))
    write_png(out / "color_frames.png", np.hstack([cv2.resize(f, (320, 240)) for f in frames]))
    ci = {n: _ci95(v) for n, v in values.items()}
    table = {"s_s": {n: ci[n][0] for n in COLOURS},
             "ci95": {n: [ci[n][1], ci[n][2]] for n in COLOURS},
             "s_s_trials": values, "duration_s": duration}  # fmt: skip
    checks = {
        "blue>green>red": ci["blue"][0] > ci["green"][0] > ci["red"][0],
        "ci95_disjoint": ci["blue"][1] > ci["green"][2] and ci["green"][1] > ci["red"][2],
    }
    files = [str(out / "color_frames.png"), _plot_bars(out, "color", table, COLOURS)]
    return ExperimentResult("color", table, files, checks)


def run_reflectance(
    out: Path, seed: int, trials: int, duration: float = 10.0, preset="evk1-vga"
) -> ExperimentResult:
    model = xs.reflectance_scene()
    data, radiance = _render(model)
    em = EventEmulator(preset, seed=seed)
    c = model.body("overhead_mount").pos
    regions = {
        "plate": (c[0] - 0.19, c[1] - 0.1, c[0] - 0.09, c[1] + 0.1),
        "tape": (c[0] - 0.074, c[1] - 0.1, c[0] - 0.026, c[1] + 0.1),
        "bag": (c[0] + 0.11, c[1] - 0.1, c[0] + 0.2, c[1] + 0.1),
    }
    masks = {n: _project_rect(em, model, data, r, shrink=0.3) for n, r in regions.items()}
    values = {n: [] for n in regions}
    for k in range(trials):
        counts = _counts(radiance, duration, seed + k, preset)
        for n, m in masks.items():
            values[n].append(_s_s(counts, m, duration))
        if k == 0:
            write_png(out / "reflectance_frame.png", _frame_png(counts))
    ci = {n: _ci95(v) for n, v in values.items()}
    plate = ci["plate"][0]
    table = {"s_s": {n: ci[n][0] for n in regions},
             "ci95": {n: [ci[n][1], ci[n][2]] for n in regions},
             "ratio_to_plate": {n: ci[n][0] / plate for n in regions},
             "s_s_trials": values, "duration_s": duration}  # fmt: skip
    checks = {"tape<=0.5x": ci["tape"][0] <= 0.5 * plate, "bag<=0.2x": ci["bag"][0] <= 0.2 * plate}
    files = [str(out / "reflectance_frame.png"),
             _plot_bars(out, "reflectance", table, ("plate", "tape", "bag"))]  # fmt: skip
    return ExperimentResult("reflectance", table, files, checks)


def run_accumulation(out: Path, seed: int, trials: int, windows: tuple[float, ...] = WINDOWS_S,
                     preset="evk1-vga") -> ExperimentResult:  # fmt: skip
    model = xs.cube_scene()
    data, radiance = _render(model, park=True)
    em0 = EventEmulator(preset, seed=seed)
    cube = em0.distort(xs.geom_mask(model, data, "cube", erode=4))
    sponge = em0.distort(xs.geom_mask(model, data, "sponge", erode=6))
    contrast = np.zeros((trials, len(windows)))
    frames = []
    for k in range(trials):
        em = EventEmulator(preset, seed=seed + k)
        em.reset(radiance)
        counts = np.zeros((2, *em.shape), np.int64)
        t = 0.0
        for j, window in enumerate(windows):
            counts += em.accumulate_static(radiance, window - t)
            t = window
            fired = counts.sum(0) > 0
            contrast[k, j] = fired[sponge].mean() - fired[cube].mean()
            if k == 0:
                frames.append(cv2.resize(_frame_png(counts), (320, 240)))
    mean = contrast.mean(axis=0)
    peak = int(np.argmax(mean))
    rows = [np.hstack(frames[i : i + 3]) for i in range(0, len(frames), 3)]
    write_png(out / "accumulation_frames.png", np.vstack(rows))
    table = {"window_s": list(windows), "contrast": mean.tolist(),
             "contrast_trials": contrast.tolist(), "best_window_s": windows[peak]}  # fmt: skip
    checks = {
        "rises_from_first": mean[peak] > mean[0],
        "peak_intermediate": 0 < peak < len(windows) - 1,
        "last_below_peak": mean[-1] < mean[peak],
    }
    if 20.0 in windows and 40.0 in windows:  # the thesis's time scales (Fig. 16)
        c20, c40 = mean[windows.index(20.0)], mean[windows.index(40.0)]
        checks["best_at_10_to_20s"] = windows[peak] in (10.0, 20.0)
        checks["20s>=0.8x_best"] = bool(c20 >= 0.8 * mean[peak])
        checks["40s_below_20s"] = bool(c40 < c20)
    files = [str(out / "accumulation_frames.png"), _plot_accumulation(out, table)]
    return ExperimentResult("accumulation", table, files, checks)


RUNNERS = {"sensitivity": run_sensitivity, "color": run_color,
           "reflectance": run_reflectance, "accumulation": run_accumulation}  # fmt: skip

THESIS_CLAIMS = {
    "sensitivity": "Density falls as gray value rises (darker -> more events) and follows "
    "S_s = (1/theta) ln(1 + dN/N) / (A dt).",
    "color": "Blue paper produced more events than green, green more than red.",
    "reflectance": "Scotch tape leaves an event-poor region; a transparent bag loses events "
    "significantly.",
    "accumulation": "The cube's outline becomes clear against the dense sponge field, but by "
    "40 s many events reappear inside the cube and the contrast weakens.",
}


def run(names: list[str], out: Path, seed: int = 0, trials: int = 4, preset="evk1-vga") -> dict:
    """Run experiments, write figures, ``results.json``/``results.csv`` and (for several) a
    Markdown report. Returns the JSON table."""
    from evgrasp.core.progress import Progress

    if trials < 2:
        raise UsageError(f"--trials must be >= 2 (95 % intervals need two), got {trials}")
    out.mkdir(parents=True, exist_ok=True)
    results = []
    with Progress(len(names), "experiment") as bar:
        for name in names:
            log(f"experiment: {name}")
            results.append(RUNNERS[name](out, seed, trials, preset=preset))
            bar.update(1)
    table = {r.name: r.table for r in results}
    table["checks"] = {r.name: r.checks for r in results}
    with atomic_path(out / "results.json") as tmp:
        tmp.write_text(to_json(table, indent=2))
    _write_csv(out / "results.csv", results)
    if len(results) > 1:
        _write_report(out / "report.md", results)
    table["files"] = [f for r in results for f in r.files]
    return table


def _write_csv(path: Path, results: list[ExperimentResult]) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["experiment", "condition", "value", "unit"])
        for r in results:
            t = r.table
            if r.name == "sensitivity":
                for g, s in zip(t["gray"], t["s_s"], strict=True):
                    w.writerow([r.name, f"gray={g}", f"{s:.6g}", "ev/px/s"])
            elif r.name in ("color", "reflectance"):
                for k, s in t["s_s"].items():
                    w.writerow([r.name, k, f"{s:.6g}", "ev/px/s"])
            else:
                for win, c in zip(t["window_s"], t["contrast"], strict=True):
                    w.writerow([r.name, f"window={win}s", f"{c:.6g}", "fraction"])


def _write_report(path: Path, results: list[ExperimentResult]) -> None:
    lines = ["# evgrasp: thesis static-response experiments in simulation", "",
             "One preset for all: scene lights of scene.xml, thesis-lab illuminance, evk1-vga "
             "sensor (see evgrasp.jobs.experiments).", ""]  # fmt: skip
    for r in results:
        t = r.table
        lines += [f"## {r.name}", "", f"**Thesis:** {THESIS_CLAIMS[r.name]}", ""]
        if r.name == "sensitivity":
            lines.append("| gray | S_s [ev/px/s] |")
            lines.append("|---|---|")
            lines += [f"| {g} | {s:.3f} |" for g, s in zip(t["gray"], t["s_s"], strict=True)]
            f, ff = t["fit"], t["fit_free_exponent"]
            lines += ["", f"Spearman rho = {t['spearman']:.3f}; darkest/lightest = "
                      f"{t['darkest_over_lightest']:.1f}x.",
                      f"Thesis curve a ln(1 + (bR)^-1/2) + c: a b^-1/2 = {f['amplitude']:.3g} "
                      f"ev/px/s (a = {f['a']:.3g}, b = {f['b']:.3g}), c = {f['c']:.3g} ev/px/s, "
                      f"RMSE {f['rmse']:.3g}.",
                      f"Free exponent: k = {ff['k']:.2f}, a = {ff['a']:.3g}, b = {ff['b']:.3g}, "
                      f"c = {ff['c']:.3g}, RMSE {ff['rmse']:.3g} (evgrasp's diffusion model "
                      "falls about as 1/N, the thesis's argument as 1/sqrt(N))."]  # fmt: skip
        elif r.name in ("color", "reflectance"):
            lines.append("| condition | S_s [ev/px/s] | 95 % interval |")
            lines.append("|---|---|---|")
            for k, s in t["s_s"].items():
                lo, hi = t["ci95"][k]
                lines.append(f"| {k} | {s:.3f} | {lo:.3f} - {hi:.3f} |")
        else:
            lines.append("| window [s] | contrast |")
            lines.append("|---|---|")
            lines += [
                f"| {w} | {c:.3f} |" for w, c in zip(t["window_s"], t["contrast"], strict=True)
            ]
        status = ", ".join(f"{k}: {'yes' if v else 'NO'}" for k, v in r.checks.items())
        lines += ["", f"**evgrasp:** {status}", ""]
        lines += [f"![{Path(f).name}]({Path(f).name})" for f in r.files]
        lines.append("")
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines))


def _plt():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise UsageError("plots need matplotlib: pip install 'evgrasp[plots]'") from None
    return plt


def _save(fig, path: Path) -> str:
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    _plt().close(fig)
    return str(path)


def _plot_sensitivity(out: Path, t: dict) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    gray = np.array(t["gray"])
    s = np.array(t["s_s_trials"])
    ax.errorbar(gray, s.mean(0), yerr=s.std(0, ddof=1) if len(s) > 1 else None, fmt="o",
                label="emulated (mean, sd over trials)")  # fmt: skip
    fine = np.linspace(gray.min(), gray.max(), 200)
    refl = xs.gray_reflectance(fine)
    ax.plot(fine, thesis_curve(t["fit"], refl), "-", label="thesis: a ln(1 + 1/sqrt(bR)) + c")
    ff = t["fit_free_exponent"]
    ax.plot(fine, thesis_curve(ff, refl), "--", label=f"free exponent k = {ff['k']:.2f}")
    ax.set_xlabel("printed gray value")
    ax.set_ylabel("S_s [events / px / s]")
    ax.set_title(f"Static sensitivity vs gray ({t['duration_s']:.0f} s)")
    ax.legend()
    return _save(fig, out / "sensitivity_plot.png")


def _plot_bars(out: Path, name: str, t: dict, keys) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.5, 3.5))
    means = [t["s_s"][k] for k in keys]
    err = [[m - t["ci95"][k][0] for m, k in zip(means, keys, strict=True)],
           [t["ci95"][k][1] - m for m, k in zip(means, keys, strict=True)]]  # fmt: skip
    colours = {"red": "tab:red", "green": "tab:green", "blue": "tab:blue"}
    ax.bar(list(keys), means, yerr=err, capsize=6, color=[colours.get(k, "0.4") for k in keys])
    ax.set_ylabel("S_s [events / px / s]")
    ax.set_title(f"{name} (95 % intervals)")
    return _save(fig, out / f"{name}_plot.png")


def _plot_accumulation(out: Path, t: dict) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.semilogx(t["window_s"], t["contrast"], "o-")
    ax.set_xlabel("accumulation window [s]")
    ax.set_ylabel("sponge - cube fired fraction")
    ax.set_title("Cube contrast vs accumulation time")
    return _save(fig, out / "accumulation_plot.png")


def cmd_experiment(args) -> dict:
    """``evgrasp experiment``: one experiment's table at the top level, or all nested."""
    names = list(RUNNERS) if args.which == "all" else [args.which]
    from evgrasp.perception.events import get_preset

    preset = get_preset(getattr(args, "preset", "evk1-vga"))
    table = run(names, Path(args.out), seed=args.seed, trials=args.trials, preset=preset)
    if not args.json:
        for name, checks in table["checks"].items():
            status = ", ".join(f"{k}: {'ok' if v else 'FAILED'}" for k, v in checks.items())
            print(f"{name}: {status}")
        print(f"figures and tables in {args.out}")
    if len(names) == 1:
        one = dict(table[names[0]])
        one["checks"] = table["checks"][names[0]]
        one["files"] = table["files"]
        return one
    return table
