"""``evgrasp bench demo``: the README's main job, with and without ``--video``, as speed
relative to real time (simulated seconds per wall second), in one run."""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from evgrasp.core.files import log


def bench_demo(args: argparse.Namespace) -> dict:
    from evgrasp.jobs.demo import cmd_demo

    out: dict = {"episodes": args.demo_episodes}
    with tempfile.TemporaryDirectory() as tmp:
        for name, video in (("no_video", None), ("video", str(Path(tmp) / "demo.mp4"))):
            demo = argparse.Namespace(episodes=args.demo_episodes, seed=0, accumulate=2.0,
                                      video=video, video_episodes=args.demo_episodes,
                                      oracle=False, quiet=True, json=True)  # fmt: skip
            r = cmd_demo(demo)
            out[f"{name}_x_real_time"] = r["sim_seconds"] / r["wall_seconds"]
            out[f"{name}_successes"] = r["successes"]
            log(f"bench demo: {name}: {out[f'{name}_x_real_time']:.1f}x real time")
    return out
