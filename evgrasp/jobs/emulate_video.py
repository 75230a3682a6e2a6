"""``evgrasp emulate VIDEO --fps F [--static S] --lux L [--preset P] --out FILE``.

VIDEO is a video file (MP4 / AVI / ..., OpenCV) or a folder of PNG / JPEG frames in name order
(``--fps`` required; for a file it overrides the container's rate). The frames are prints as
for ``emulate IMAGE`` (``--linear`` as there); see :mod:`evgrasp.perception.events.video`.
The output format follows ``--out``'s extension (every writer of ``evgrasp events``), written
as the events come (memory flat in the clip's length) and renamed into place when complete.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from evgrasp.core.errors import UsageError
from evgrasp.core.files import log


def output_format(path: str) -> str:
    """The writer ``--out`` selects (its extension), or a one-line error."""
    from evgrasp.perception.events import io

    p = Path(path)
    fmt = io._format_from_path(p) or ("evt2" if p.suffix.lower() == ".raw" else None)
    if fmt not in io.FORMATS:
        raise UsageError(
            f"--out {path!r}: cannot tell the event format from its extension "
            "(.npz, .h5, .raw, .dat, .aedat4, .bag, ...)"
        )
    return fmt


def cmd_emulate_video(args: argparse.Namespace) -> dict:
    from evgrasp.core.progress import Progress
    from evgrasp.perception.events.emulator import EventEmulator
    from evgrasp.perception.events.io import write_events
    from evgrasp.perception.events.preset_file import get_preset
    from evgrasp.perception.events.video import (
        PrintFrames,
        VideoStats,
        emulate_frames,
        open_video,
        prefetched,
    )

    if args.duration is not None:
        raise UsageError("--duration is for a picture; a video lasts its frames (--static S)")
    if not np.isfinite(args.lux) or args.lux <= 0:
        raise UsageError(f"--lux must be positive, got {args.lux}")
    static_s = float(args.static or 0.0)
    if not np.isfinite(static_s) or static_s < 0:
        raise UsageError(f"--static must be >= 0 seconds, got {args.static}")
    fmt = output_format(args.out)
    preset = get_preset(args.preset)
    src = open_video(args.video_path, args.fps)
    to_print = PrintFrames(preset.width, preset.height, args.linear)
    if (src.width, src.height) != (preset.width, preset.height):
        log(
            f"emulate: resizing {src.width}x{src.height} frames to the sensor's "
            f"{preset.width}x{preset.height}"
        )
    em = EventEmulator(preset, scene_lux=args.lux, seed=args.seed)
    stats = VideoStats()
    counted = {"n": 0, "on": 0}
    total_s = static_s + src.duration_s
    t_wall = time.perf_counter()
    # (wall [s], emulated [s]) where the first moving frame's interval ends ("first": numba
    # loads its kernels before, ~0.5 s once per process) and at the last chunk ("last"): the
    # rate between them is the sustained one.
    steady: dict[str, tuple[float, float]] = {}
    t_steady = static_s + 1.0 / src.fps - 1e-9

    def chunks():
        with Progress(total_s, "emulate", unit="s", enabled=not args.quiet) as bar:

            def on_time(t: float) -> None:
                bar.update(t - bar.done)
                if t >= t_steady:
                    steady["last"] = (time.perf_counter(), t)
                    steady.setdefault("first", steady["last"])

            # Decoded a frame ahead on a thread (imread releases the GIL).
            frames = prefetched(to_print(f) for f in src.raw_frames())
            for ev in emulate_frames(
                em,
                frames,
                src.fps,
                static_s=static_s,
                fraction=args.substep_fraction,
                rule=getattr(args, "substep_rule", "deviation"),
                stats=stats,
                on_time=on_time,
                checked=True,  # PrintFrames: table values, finite and >= 0
            ):
                counted["n"] += len(ev)
                counted["on"] += int(np.count_nonzero(ev["p"]))
                yield ev

    out = write_events(args.out, chunks(), preset.width, preset.height, format=fmt)
    wall = time.perf_counter() - t_wall
    n = counted["n"]
    duration = stats.duration_s
    pixels = preset.width * preset.height
    moving = max(stats.frames - 1 - stats.still_frames, 0)
    result = {
        "video": str(args.video_path),
        "frames": stats.frames,
        "fps": src.fps,
        "static_s": static_s,
        "duration_s": duration,
        "events": n,
        "format": fmt,
        "width": preset.width,
        "height": preset.height,
        "rate_hz_per_pixel": n / (pixels * duration) if duration > 0 else 0.0,
        "on_fraction": counted["on"] / n if n else 0.0,
        "substeps": stats.substeps,
        "max_substeps_per_frame": stats.max_substeps,
        "substep_pixel_fraction": stats.substep_pixels / (pixels * moving) if moving else 0.0,
        "still_frames": stats.still_frames,
        "substep_fraction": args.substep_fraction,
        "substep_rule": getattr(args, "substep_rule", "deviation"),
        "lux": float(args.lux),
        "linear": bool(args.linear),
        "preset": preset.name,
        "seed": args.seed,
        "wall_s": wall,
        "events_per_s": n / wall if wall > 0 else 0.0,
        "real_time_factor": duration / wall if wall > 0 else 0.0,
        "steady_real_time_factor": _steady_factor(
            [steady["first"], steady["last"]] if steady else []
        ),
        "out": str(out),
    }
    if not args.json:
        print(
            f"{n} events over {duration:.2f} s ({stats.frames} frames, "
            f"{result['real_time_factor']:.2f}x real time) -> {out}"
        )
    return result


def _steady_factor(marks: list[tuple[float, float]]) -> float | None:
    """Emulated seconds per wall second after the first moving frame (its kernels loaded),
    from the (wall, emulated) marks there and at the last chunk; None over less than 1 s."""
    if len(marks) < 2 or marks[1][1] - marks[0][1] < 1.0:
        return None
    return (marks[1][1] - marks[0][1]) / max(marks[1][0] - marks[0][0], 1e-9)
