"""``evgrasp reconstruct REC --video OUT.mp4 --fps F [--lux L] [--static-window T0:T1]``, its
evaluation ``--sim-video``, and light-level planning ``--sim --lux-sweep``.

A recording: the static part (``--static-window`` in [s] after the first event, or found by
:class:`~evgrasp.perception.reconstruct.video.ActivityProfile`) gives the initial frame through
the static estimator; the events after it are integrated into a video at ``--fps`` by
:class:`~evgrasp.perception.reconstruct.video.VideoFilter`. Writes ``OUT.mp4`` (8-bit print
values, as ``reconstruct`` writes PNGs) and ``OUT.npz`` with ``frames`` (float32, (N, H, W),
linear reflectance on the static frame's scale), ``t_s`` (N,) [s after the first event],
``static_window_s`` (2,) and ``from_static``. Two passes over the file (the profile, then the
frames): memory is one chunk, the profile and one frame, plus the frames' spool on disk.

``--sim-video``: each picture of ``--images`` held still ``--static-s`` seconds, then moved
(``--motion pan``: ``--speed`` px/s to the right; ``zoom``: ``--zoom-rate`` per second about the
centre) for ``--motion-s`` seconds, emulated at 50 fps without lens distortion; the video is
scored per frame against the truth (PSNR / SSIM after one affine fit per frame) with the
baselines of :mod:`evgrasp.perception.reconstruct.video`, and a plot of PSNR against time.

``--lux-sweep``: each picture held still ``--durations`` seconds at every illuminance of the
sweep; the static estimator's PSNR / SSIM against illuminance and the best level (the variable
aperture of the thesis's chapter 7: less light, more static events).
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
import zipfile
from pathlib import Path

import cv2
import numpy as np

from evgrasp.core.errors import UsageError
from evgrasp.core.files import atomic_path, log
from evgrasp.core.progress import Progress

SIM_EMULATE_FPS = 50.0
"""Frame rate of the emulated scene in ``--sim-video`` [1/s]."""
VIDEO_METHODS = ("ours", "complementary_flat", "direct_flat", "static_held")
"""What ``--sim-video`` scores (see :mod:`evgrasp.perception.reconstruct.video`)."""


def _positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise UsageError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise UsageError(f"{name} must be positive, got {value!r}")
    return v


def _one_lux(value) -> float | None:
    """``--lux`` for the video modes: one illuminance (the parser gives a list, as ``--sim``
    takes several)."""
    if value is None:
        return None
    values = list(value) if isinstance(value, list | tuple) else str(value).split(",")
    if len(values) != 1:
        raise UsageError(f"--lux takes one illuminance with --video / --sim-video, got {values}")
    return _positive(values[0], "--lux")


def _window(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(":"))
    except ValueError:
        raise UsageError(f"--static-window must be T0:T1 in seconds, got {text!r}") from None
    if not 0 <= a < b:
        raise UsageError(f"--static-window needs 0 <= T0 < T1, got {text!r}")
    return a, b


# ----------------------------------------------------------------------------- outputs
class FrameSink:
    """Writes the video's frames as they come: an MP4 of print values and the NPZ's
    ``frames`` spooled to disk; both appear (renamed into place) only on :meth:`close`."""

    def __init__(self, mp4: Path, fps: float, shape: tuple[int, int]) -> None:
        self.mp4, self.npz = mp4, mp4.with_suffix(".npz")
        self.shape = shape
        mp4.parent.mkdir(parents=True, exist_ok=True)
        self._dir = tempfile.TemporaryDirectory(dir=mp4.parent)
        self._tmp_mp4 = Path(self._dir.name) / "video.mp4"
        fourcc = cv2.VideoWriter_fourcc(*"mp4v")
        size = (shape[1], shape[0])
        self._writer = cv2.VideoWriter(str(self._tmp_mp4), fourcc, float(fps), size)
        if not self._writer.isOpened():
            self._dir.cleanup()
            raise OSError(f"cannot write an MP4 video at {mp4}")
        self._spool = open(Path(self._dir.name) / "frames", "wb")  # noqa: SIM115
        self.times: list[float] = []

    def add(self, t_s: float, frame: np.ndarray) -> None:
        from evgrasp.core.surface import print_values

        f = frame.astype(np.float32)
        self._spool.write(np.ascontiguousarray(f).tobytes())
        self.times.append(float(t_s))
        v = np.round(print_values(np.clip(f, 0, None)) * 255).astype(np.uint8)
        self._writer.write(cv2.cvtColor(v, cv2.COLOR_GRAY2BGR))

    def close(self, extra: dict[str, np.ndarray]) -> None:
        self._writer.release()
        self._spool.close()
        try:
            with atomic_path(self.npz, ".npz") as tmp, zipfile.ZipFile(tmp, "w") as zf:
                n = len(self.times)
                with zf.open("frames.npy", "w", force_zip64=True) as fh:
                    header = {"descr": "<f4", "fortran_order": False, "shape": (n, *self.shape)}
                    np.lib.format.write_array_header_1_0(fh, header)
                    with open(self._spool.name, "rb") as src:
                        while block := src.read(1 << 24):
                            fh.write(block)
                arrays = {"t_s": np.asarray(self.times, np.float64), **extra}
                for key, arr in arrays.items():
                    with zf.open(f"{key}.npy", "w") as fh:
                        np.lib.format.write_array(fh, np.asarray(arr))
            with atomic_path(self.mp4, ".mp4") as tmp:
                Path(self._tmp_mp4).replace(tmp)
        except BaseException:
            self.npz.unlink(missing_ok=True)
            raise
        finally:
            self._dir.cleanup()

    def abort(self) -> None:
        self._writer.release()
        self._spool.close()
        self._dir.cleanup()


# --------------------------------------------------------------------------- recording
def _open(path: str):
    """(first chunk iterator factory, info) of a recording whose file states its geometry."""
    from evgrasp.perception.events.io import iter_events

    info_list: list = []
    it = iter_events(path, info_out=info_list)
    first = next(it, None)
    info = info_list[0]
    if info.geometry_inferred:
        raise UsageError(
            f"{path}: the file does not say its geometry (give it one with `evgrasp events "
            "convert IN OUT.npz --width W --height H`)"
        )
    if first is None or not len(first):
        raise UsageError(f"{path}: no events")
    return info, int(first["t"][0])


def run_recording(args: argparse.Namespace, preset) -> dict:
    from evgrasp.perception.events.io import iter_events
    from evgrasp.perception.reconstruct.video import (
        ActivityProfile,
        FrameBinner,
        VideoFilter,
        static_start,
    )

    out = Path(args.video)
    if out.suffix.lower() != ".mp4":
        raise UsageError(f"--video must end in .mp4, got {args.video!r}")
    if args.fps is None:
        raise UsageError("--video needs --fps F (frames per second of the video)")
    fps = _positive(args.fps, "--fps")
    lux = _one_lux(args.lux)
    t_wall = time.perf_counter()
    info, t_first = _open(args.recording)
    shape = (info.height, info.width)
    if (info.width, info.height) != (preset.width, preset.height):
        raise UsageError(
            f"{args.recording} is {info.width}x{info.height}; preset {preset.name!r} is "
            f"{preset.width}x{preset.height} (--preset)"
        )
    if args.static_window:
        a, b = _window(args.static_window)
        window: tuple[float, float] | None = (a, b)
        detected = False
    else:
        profile = ActivityProfile(shape, t_first)
        for ev in iter_events(args.recording):
            profile.add(ev)
        end = profile.static_end_s()
        window = None if end is None else (0.0, end)
        detected = True
    warnings: list[str] = []
    if window is None:
        warnings.append("no static part found: the video starts flat (no initial frame)")
        log(f"reconstruct: warning: {warnings[-1]}")
    a_us = t_first + round((window or (0.0, 0.0))[0] * 1e6)
    b_us = t_first + round((window or (0.0, 0.0))[1] * 1e6)
    counts = np.zeros((2, shape[0] * shape[1]), np.int64) if window else None
    sink = FrameSink(out, fps, shape)
    filt = binner = None
    start = None
    n_events = 0
    t_last = t_first
    try:
        for ev in iter_events(args.recording):
            n_events += len(ev)
            t_last = int(ev["t"][-1])
            if counts is not None and filt is None:
                sel = ev[(ev["t"] >= a_us) & (ev["t"] < b_us)]
                idx = sel["y"].astype(np.int64) * shape[1] + sel["x"]
                on = sel["p"] == 1
                counts[0] += np.bincount(idx[on], minlength=counts.shape[1])
                counts[1] += np.bincount(idx[~on], minlength=counts.shape[1])
                if t_last < b_us:
                    continue
            if filt is None:
                c = None if counts is None else counts.reshape(2, *shape)
                if c is not None and not c.any():
                    raise UsageError(f"{args.recording}: no events in the static window")
                start = static_start(c, (b_us - a_us) / 1e6, preset, lux)
                filt = VideoFilter(start, preset)
                binner = FrameBinner(shape, b_us, fps)
                sink.add((b_us - t_first) / 1e6, filt.frame)
            for t_us, n_on, n_off in binner.add(ev):
                filt.advance(n_on, n_off, 1.0 / fps)
                sink.add((t_us - t_first) / 1e6, filt.frame)
        if filt is None:
            raise UsageError(
                f"{args.recording}: the recording ends inside the static window; nothing to film"
            )
        for t_us, n_on, n_off in binner.close():
            filt.advance(n_on, n_off, 1.0 / fps)
            sink.add((t_us - t_first) / 1e6, filt.frame)
        win = np.array([(a_us - t_first) / 1e6, (b_us - t_first) / 1e6])
        n_frames = len(sink.times)
        sink.close({"static_window_s": win, "from_static": np.array(start.from_static)})
    except BaseException:
        sink.abort()
        raise
    warnings += start.warnings
    result = {
        "recording": str(args.recording),
        "out": str(out),
        "npz": str(out.with_suffix(".npz")),
        "preset": preset.name,
        "fps": fps,
        "frames": n_frames,
        "events": n_events,
        "duration_s": (t_last - t_first) / 1e6,
        "static_window_s": [float(win[0]), float(win[1])] if window else None,
        "static_window_detected": detected and window is not None,
        "from_static": start.from_static,
        "lux": start.lux,
        "lux_estimated": lux is None and start.from_static,
        "warnings": warnings,
        "wall_s": time.perf_counter() - t_wall,
    }
    if not args.json:
        where = f"static frame from {win[0]:.2f}-{win[1]:.2f} s" if window else "flat start"
        print(f"{out}: {n_frames} frames at {fps:g} fps ({where})")
    return result


# --------------------------------------------------------------------------- simulation
def _load_pictures(folder: str, linear: bool) -> list[tuple[str, np.ndarray]]:
    """(name, reflectance at its own size, gray float32) of the PNG / JPEG prints of a folder."""
    from evgrasp.perception.events.video import FRAME_SUFFIXES, PrintFrames, _to_unit

    if not folder:
        raise UsageError("--sim-video / --lux-sweep need --images DIR (PNG / JPEG pictures)")
    p = Path(folder)
    files = []
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.suffix.lower() in FRAME_SUFFIXES)
    if not files:
        raise UsageError(f"{folder}: no PNG / JPEG pictures")
    out = []
    for f in files:
        img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise UsageError(f"{f}: not a readable image file")
        v = _to_unit(img, f)
        if v.ndim == 3:
            v = v.mean(axis=2)
        h, w = v.shape
        out.append((f.name, PrintFrames(w, h, linear)(v)))
    return out


class MovingPicture:
    """A picture seen by the sensor while it moves: ``frame(t)`` (H, W) reflectance at
    motion time ``t`` [s] (0 = the motion's start; negative = still).

    ``pan``: the view slides ``speed`` [px/s] to the right over the picture (scaled to cover
    the sensor plus the path); ``zoom``: the view's scale grows by ``zoom_rate`` per second
    about the centre. Sampled by bilinear interpolation of the picture, supersampled 2x and
    area-averaged (a pixel integrates its area)."""

    def __init__(
        self,
        picture: np.ndarray,
        shape: tuple[int, int],
        motion: str,
        duration_s: float,
        speed: float,
        zoom_rate: float,
    ) -> None:
        h, w = shape
        self.shape, self.motion = shape, motion
        self.speed, self.zoom_rate = speed, zoom_rate
        travel = speed * duration_s if motion == "pan" else 0.0
        ss = 2
        # Scale the picture (aspect kept) to cover the supersampled view plus the path.
        need_w, need_h = ss * (w + travel + 2), ss * (h + 2)
        k = max(need_w / picture.shape[1], need_h / picture.shape[0])
        size = (math.ceil(picture.shape[1] * k), math.ceil(picture.shape[0] * k))
        interp = cv2.INTER_AREA if k < 1 else cv2.INTER_CUBIC
        self.big = np.clip(cv2.resize(picture, size, interpolation=interp), 1e-4, None)
        self.ss = ss
        bh, bw = self.big.shape
        self.x0 = (bw - ss * (w + travel)) / 2.0  # left edge of the view at t = 0
        self.y0 = (bh - ss * h) / 2.0

    def frame(self, t: float) -> np.ndarray:
        h, w = self.shape
        ss = self.ss
        t = max(t, 0.0)
        if self.motion == "pan":
            scale, dx = 1.0, ss * self.speed * t
        else:
            scale, dx = 1.0 + self.zoom_rate * t, 0.0
        # Output pixel (u, v) of the supersampled view <- big-image point.
        cx, cy = self.x0 + ss * w / 2.0, self.y0 + ss * h / 2.0
        # Pixel centres: src = centre + (dst + 0.5 - half) / scale - 0.5 (+ the pan).
        m = np.array(
            [[1 / scale, 0, cx + dx + (0.5 - ss * w / 2.0) / scale - 0.5],
             [0, 1 / scale, cy + (0.5 - ss * h / 2.0) / scale - 0.5]]
        )  # fmt: skip
        view = cv2.warpAffine(
            self.big, m, (ss * w, ss * h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_REFLECT,
        )  # fmt: skip
        return cv2.resize(view, (w, h), interpolation=cv2.INTER_AREA)


def simulate_video(
    picture: np.ndarray,
    preset,
    *,
    lux: float,
    static_s: float,
    motion_s: float,
    motion: str,
    speed: float,
    zoom_rate: float,
    fps: float,
    seed: int,
) -> dict:
    """One picture: emulate still + moving, reconstruct with every method, score per frame.

    Returns per-method PSNR / SSIM arrays over the video's frames after the motion's start
    (frame times ``t_s`` [s after the motion's start]) and the frames for a figure."""
    from evgrasp.perception.events.emulator import EventEmulator
    from evgrasp.perception.events.video import emulate_frames
    from evgrasp.perception.reconstruct.metrics import affine_fit, scores
    from evgrasp.perception.reconstruct.video import (
        CF_ALPHA,
        ComplementaryFilter,
        FrameBinner,
        VideoFilter,
        static_start,
    )

    shape = (preset.height, preset.width)
    scene = MovingPicture(picture, shape, motion, motion_s, speed, zoom_rate)
    em = EventEmulator(preset, scene_lux=lux, seed=seed, distortion=False)
    n_move = round(motion_s * SIM_EMULATE_FPS)
    frames = (scene.frame(k / SIM_EMULATE_FPS) for k in range(n_move + 1))
    t0_us = round(static_s * 1e6)
    counts = np.zeros((2, shape[0] * shape[1]), np.int64)
    filters: dict | None = None
    binner = FrameBinner(shape, t0_us, fps)
    rows: dict[str, list] = {m: [] for m in VIDEO_METHODS}
    times: list[float] = []
    shown: list[tuple[float, np.ndarray, np.ndarray]] = []
    wall = {"emulate": 0.0, "filter": 0.0}

    def score(t_us: int) -> None:
        t = (t_us - t0_us) / 1e6
        truth = scene.frame(t)
        times.append(t)
        for m, f in filters.items():
            rows[m].append(scores(f.frame, truth))
        if len(times) in (1, int(fps * motion_s / 2), int(fps * motion_s)):
            shown.append((t, truth, affine_fit(filters["ours"].frame, truth)))

    tick = time.perf_counter()
    for ev in emulate_frames(em, frames, SIM_EMULATE_FPS, static_s=static_s):
        wall["emulate"] += time.perf_counter() - tick
        tick = time.perf_counter()
        if filters is None:
            sel = ev[ev["t"] < t0_us]
            idx = sel["y"].astype(np.int64) * shape[1] + sel["x"]
            on = sel["p"] == 1
            counts[0] += np.bincount(idx[on], minlength=counts.shape[1])
            counts[1] += np.bincount(idx[~on], minlength=counts.shape[1])
            if em.t * 1e6 < t0_us - 1:
                wall["filter"] += time.perf_counter() - tick
                tick = time.perf_counter()
                continue
            start = static_start(counts.reshape(2, *shape), static_s, preset, lux)
            filters = {
                "ours": VideoFilter(start, preset),
                "complementary_flat": ComplementaryFilter(shape, preset, CF_ALPHA),
                "direct_flat": ComplementaryFilter(shape, preset, 0.0),
                "static_held": _Held(start.reflectance),
            }
        for t_us, n_on, n_off in binner.add(ev):
            for f in filters.values():
                f.advance(n_on, n_off, 1.0 / fps)
            score(t_us)
        wall["filter"] += time.perf_counter() - tick
        tick = time.perf_counter()
    for t_us, n_on, n_off in binner.close():
        if (t_us - t0_us) / 1e6 > motion_s + 1e-6:
            break
        for f in filters.values():
            f.advance(n_on, n_off, 1.0 / fps)
        score(t_us)
    return {
        "t_s": np.array(times),
        "psnr": {m: np.array([r["psnr_db"] for r in rows[m]]) for m in VIDEO_METHODS},
        "ssim": {m: np.array([r["ssim"] for r in rows[m]]) for m in VIDEO_METHODS},
        "static_frame": start.reflectance,
        "static_truth": scene.frame(0.0),
        "shown": shown,
        "wall": wall,
    }


class _Held:
    """Baseline: the static frame held still (no events integrated)."""

    def __init__(self, frame: np.ndarray) -> None:
        self.frame = frame

    def advance(self, n_on, n_off, dt) -> None:
        pass


def run_sim_video(args: argparse.Namespace, preset) -> dict:
    pictures = _load_pictures(args.images, args.linear)
    lux = 30.0 if args.lux is None else _one_lux(args.lux)
    fps = 25.0 if args.fps is None else _positive(args.fps, "--fps")
    motions = [m.strip() for m in args.motion.split(",") if m.strip()]
    if not motions or any(m not in ("pan", "zoom") for m in motions):
        raise UsageError(f"--motion must be pan and / or zoom, got {args.motion!r}")
    static_s = _positive(args.static_s, "--static-s")
    motion_s = _positive(args.motion_s, "--motion-s")
    out_dir = Path(args.out) if args.out else None
    rows, curves = [], {}
    with Progress(len(pictures) * len(motions), "sim-video", enabled=not args.quiet) as bar:
        for k, (name, pic) in enumerate(pictures):
            for motion in motions:
                r = simulate_video(
                    pic, preset, lux=lux, static_s=static_s, motion_s=motion_s,
                    motion=motion, speed=args.speed, zoom_rate=args.zoom_rate, fps=fps,
                    seed=args.seed + k,
                )  # fmt: skip
                row = {"image": name, "motion": motion, "frames": len(r["t_s"])}
                for m in VIDEO_METHODS:
                    row[m] = {
                        "psnr_db": float(np.mean(r["psnr"][m])),
                        "ssim": float(np.mean(r["ssim"][m])),
                    }
                row["gain_over_complementary_db"] = (
                    row["ours"]["psnr_db"] - row["complementary_flat"]["psnr_db"]
                )
                row["gain_over_static_db"] = row["ours"]["psnr_db"] - row["static_held"]["psnr_db"]
                row["wall_s"] = r["wall"]
                rows.append(row)
                curves.setdefault(motion, []).append(r)
                if out_dir is not None and k == 0:
                    _figure(r, out_dir / f"frames_{motion}.png")
                bar.update(1)
    summary = {}
    for motion in motions:
        sel = [r for r in rows if r["motion"] == motion]
        s = {m: {q: float(np.mean([r[m][q] for r in sel])) for q in ("psnr_db", "ssim")}
             for m in VIDEO_METHODS}  # fmt: skip
        s["gain_over_complementary_db"] = s["ours"]["psnr_db"] - s["complementary_flat"]["psnr_db"]
        s["gain_over_static_db"] = s["ours"]["psnr_db"] - s["static_held"]["psnr_db"]
        summary[motion] = s
    if out_dir is not None:
        _plot_video(curves, out_dir / "psnr_vs_time.png")
    result = {
        "preset": preset.name,
        "images": len(pictures),
        "lux": lux,
        "fps": fps,
        "emulate_fps": SIM_EMULATE_FPS,
        "static_s": static_s,
        "motion_s": motion_s,
        "speed_px_s": args.speed,
        "zoom_rate_per_s": args.zoom_rate,
        "summary": summary,
        "rows": rows,
    }
    if not args.json:
        for motion, s in summary.items():
            print(
                f"{motion}: ours {s['ours']['psnr_db']:.2f} dB, complementary (flat) "
                f"{s['complementary_flat']['psnr_db']:.2f}, direct (flat) "
                f"{s['direct_flat']['psnr_db']:.2f}, static held {s['static_held']['psnr_db']:.2f}"
            )
    return result


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        log("reconstruct: no plot (pip install 'evgrasp[plots]')")
        return None
    return plt


def _plot_video(curves: dict, path: Path) -> None:
    plt = _pyplot()
    if plt is None:
        return
    fig, axes = plt.subplots(1, len(curves), figsize=(5 * len(curves), 3.6), squeeze=False)
    for ax, (motion, runs) in zip(axes[0], curves.items(), strict=True):
        n = min(len(r["t_s"]) for r in runs)
        t = runs[0]["t_s"][:n]
        for m in VIDEO_METHODS:
            ax.plot(t, np.mean([r["psnr"][m][:n] for r in runs], axis=0), label=m.replace("_", " "))
        ax.set_xlabel("time after the motion's start [s]")
        ax.set_ylabel("PSNR [dB]")
        ax.set_title(f"{motion}, mean of {len(runs)} pictures")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)


def _figure(r: dict, path: Path) -> None:
    """Static frame, then video frames (top), beside the truth (bottom), 8-bit gray."""
    from evgrasp.core.files import write_png
    from evgrasp.perception.reconstruct.metrics import affine_fit

    top = [affine_fit(r["static_frame"], r["static_truth"])] + [s[2] for s in r["shown"]]
    bottom = [r["static_truth"]] + [s[1] for s in r["shown"]]
    grid = np.concatenate([np.concatenate(top, axis=1), np.concatenate(bottom, axis=1)], axis=0)
    write_png(path, np.round(np.clip(grid, 0, 1) * 255).astype(np.uint8))


# ----------------------------------------------------------------------- light planning
def run_lux_sweep(args: argparse.Namespace, preset) -> dict:
    """PSNR / SSIM of the static estimator against illuminance at fixed time budgets."""
    from evgrasp.jobs.reconstruct import _floats
    from evgrasp.perception.events.emulator import EventEmulator
    from evgrasp.perception.reconstruct.metrics import scores
    from evgrasp.perception.reconstruct.reconstruction import reconstruct_counts

    luxes = _floats(args.lux_sweep, "--lux-sweep")
    durations = _floats(args.durations, "--durations")
    pictures = _load_pictures(args.images, args.linear)
    w, h = preset.width, preset.height
    rows = []
    with Progress(len(pictures) * len(luxes), "lux-sweep", enabled=not args.quiet) as bar:
        for k, (name, pic) in enumerate(pictures):
            truth = cv2.resize(pic, (w, h), interpolation=cv2.INTER_AREA)
            for lux in luxes:
                em = EventEmulator(preset, scene_lux=lux, seed=args.seed + k, distortion=False)
                em.reset(truth)
                elapsed, counts = 0.0, np.zeros((2, h, w), np.int64)
                for d in sorted(durations):
                    counts += em.accumulate_static(truth, d - elapsed)
                    elapsed = d
                    rec = reconstruct_counts(counts, d, preset, lux=lux)
                    rows.append({"image": name, "lux": lux, "duration_s": d,
                                 **scores(rec.reflectance, truth)})  # fmt: skip
                bar.update(1)
    curves = {}
    for d in durations:
        pts = []
        for lux in luxes:
            sel = [r for r in rows if r["lux"] == lux and r["duration_s"] == d]
            pts.append({"lux": lux, "psnr_db": float(np.mean([r["psnr_db"] for r in sel])),
                        "ssim": float(np.mean([r["ssim"] for r in sel]))})  # fmt: skip
        best = max(pts, key=lambda p: p["psnr_db"])
        curves[f"{d:g}s"] = {"points": pts, "best_lux": best["lux"],
                             "best_psnr_db": best["psnr_db"]}  # fmt: skip
    if args.out:
        _plot_sweep(curves, preset.name, Path(args.out) / f"psnr_vs_lux_{preset.name}.png")
    result = {"preset": preset.name, "images": len(pictures), "lux_sweep": luxes,
              "durations_s": durations, "curves": curves, "rows": rows}  # fmt: skip
    if not args.json:
        for key, c in curves.items():
            line = ", ".join(f"{p['lux']:g} lux {p['psnr_db']:.2f} dB" for p in c["points"])
            print(f"{key}: {line}; best {c['best_lux']:g} lux")
    return result


def _plot_sweep(curves: dict, preset_name: str, path: Path) -> None:
    plt = _pyplot()
    if plt is None:
        return
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for key, c in curves.items():
        ax.plot([p["lux"] for p in c["points"]], [p["psnr_db"] for p in c["points"]],
                marker="o", label=key)  # fmt: skip
    ax.set_xscale("log")
    ax.set_xlabel("scene illuminance [lux]")
    ax.set_ylabel("PSNR [dB]")
    ax.set_title(f"static frame vs light, {preset_name}")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)
