"""``evgrasp bench video``: ``emulate VIDEO`` speed and memory on a VGA pan.

A procedural picture (smooth blobs with sharp edges, sRGB values) panned at 30 px/s, written
as PNG frames at 50 fps (outside the timing); ``emulate`` converts ``--frames`` frames, then
three and nine times as many, through the CLI's job (decoding, sub-steps, EVT 2.0 writer). The
numbers: events per second, the clip's emulated seconds per wall second (the real-time
factor; ``steady_``: after the first moving frame, whose step loads numba's kernels), and the
peak memory after each clip (flat in the clip's length when the last adds
nothing to the one before).
"""

from __future__ import annotations

import argparse
import resource
import tempfile
from pathlib import Path

import cv2
import numpy as np


def _picture(seed: int = 0, h: int = 600, w: int = 800) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = sum(cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), s) * s
              for s in (3.0, 12.0))  # fmt: skip
    img = (img - img.mean()) / img.std()
    return (1.0 / (1.0 + np.exp(-2.0 * img))).astype(np.float32)


def _clip(folder: Path, n: int, fps: float = 50.0, speed: float = 30.0) -> None:
    from evgrasp.jobs.reconstruct_video import MovingPicture

    folder.mkdir(parents=True, exist_ok=True)
    scene = MovingPicture(_picture(), (480, 640), "pan", n / fps, speed, 0.0)
    for k in range(n):
        f = np.clip(scene.frame(k / fps), 0, 1)
        cv2.imwrite(str(folder / f"{k:05d}.png"), np.round(f * 255).astype(np.uint8))


def bench_video(args: argparse.Namespace) -> dict:
    from evgrasp.jobs.emulate_video import cmd_emulate_video

    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in (args.frames, 3 * args.frames, 9 * args.frames):
            folder = Path(tmp) / f"clip{n}"
            _clip(folder, n + 1)
            ns = argparse.Namespace(
                video_path=str(folder), fps=50.0, static=0.0, lux=30.0, preset="evk1-vga",
                seed=0, linear=False, substep_fraction=0.5, duration=None, quiet=True,
                json=True, out=str(Path(tmp) / f"clip{n}.raw"),
            )  # fmt: skip
            r = cmd_emulate_video(ns)
            peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            runs.append({
                "frames": r["frames"], "duration_s": r["duration_s"], "events": r["events"],
                "wall_s": r["wall_s"], "events_per_s": r["events_per_s"],
                "real_time_factor": r["real_time_factor"],
                "steady_real_time_factor": r["steady_real_time_factor"], "substeps": r["substeps"],
                "peak_rss_mb": peak_mb,
            })  # fmt: skip
    return {
        "width": 640, "height": 480, "fps": 50.0, "pan_px_s": 30.0, "runs": runs,
        # The first clip also holds the compiled kernels and the largest buffers' first growth:
        # flat memory shows between the 3x and the 9x clip.
        "peak_growth_mb": runs[2]["peak_rss_mb"] - runs[1]["peak_rss_mb"],
    }  # fmt: skip
