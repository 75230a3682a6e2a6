"""``evgrasp bench demo``: the README's main job, with and without ``--video``, as speed
relative to real time (simulated seconds per wall second), in one run (best of ``--repeat``
rounds)."""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from evgrasp.core.files import log


def bench_demo(args: argparse.Namespace) -> dict:
    """Each of ``--repeat`` rounds runs the demo without and with video (interleaved, so that
    both see the machine's state alike); the best round of each counts (the machine is shared:
    its speed varies by up to 2x between runs of the same job here), every round is listed."""
    from evgrasp.jobs.demo import cmd_demo

    out: dict = {"episodes": args.demo_episodes, "repeat": args.repeat}
    names = ("no_video", "video")
    runs: dict[str, list[float]] = {name: [] for name in names}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            for name in names:
                video = None if name == "no_video" else str(Path(tmp) / "demo.mp4")
                demo = argparse.Namespace(episodes=args.demo_episodes, seed=0, accumulate=2.0,
                                          video=video, video_episodes=args.demo_episodes,
                                          oracle=False, quiet=True, json=True)  # fmt: skip
                r = cmd_demo(demo)
                runs[name].append(r["sim_seconds"] / r["wall_seconds"])
                out[f"{name}_successes"] = min(out.get(f"{name}_successes", r["successes"]),
                                               r["successes"])  # fmt: skip
                log(f"bench demo: {name}: {runs[name][-1]:.1f}x real time")
    for name in names:
        out[f"{name}_x_real_time"] = max(runs[name])
        out[f"{name}_x_real_time_runs"] = runs[name]
    return out
