"""``evgrasp demo``: randomized grasp episodes with the scripted policy, in MuJoCo.

Per episode: a randomized scene (as in ``evgrasp detect``), the MuJoCo robot / event / depth
implementations of the policy interfaces, the mink IK controller, and the scripted policy.
Success = the cube is lifted >= 0.1 m above the sponge and held for 1 s. ``--oracle`` gives the
policy the true cube pose (debugging only).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from evgrasp.controllers.ik_controller import IKController
from evgrasp.core.errors import UsageError
from evgrasp.core.files import log
from evgrasp.core.progress import Progress
from evgrasp.envs.episode import World, run_episode
from evgrasp.envs.video import EpisodeVideo


def cmd_demo(args: argparse.Namespace) -> dict:
    if args.episodes < 1:
        raise UsageError(f"--episodes must be >= 1, got {args.episodes}")
    if not args.accumulate > 0:
        raise UsageError(f"--accumulate must be positive, got {args.accumulate}")
    if args.video and not str(args.video).lower().endswith(".mp4"):
        raise UsageError(f"--video must be an .mp4 file (MP4 is written), got {args.video!r}")
    from evgrasp.perception.events import get_preset

    preset = get_preset(getattr(args, "preset", "evk1-vga"))
    from evgrasp.envs.objects import check_object_option, object_size

    kind = getattr(args, "object", "cube")
    check_object_option(kind)
    unknown = getattr(args, "unknown", False) or kind == "unknown"
    kind = "random" if kind == "unknown" else kind
    size = object_size(kind, getattr(args, "object_size", None))
    if args.video and kind != "cube":
        raise UsageError("--video draws the cube only; leave it out with --object")
    ik = IKController()
    world = World()
    video = EpisodeVideo(args.video, world.model) if args.video else None
    results = []
    t0 = time.perf_counter()
    try:
        with Progress(args.episodes, "demo", enabled=not args.quiet) as bar:
            for k in range(args.episodes):
                seed = args.seed + k
                label = f"episode {k + 1}/{args.episodes}   seed {seed}"
                v = video if args.video_episodes is None or k < args.video_episodes else None
                r = run_episode(seed, args.oracle, args.accumulate, ik, world=world, video=v,
                                label=label, preset=preset, object=kind, unknown=unknown,
                                size=size)  # fmt: skip
                results.append(r)
                bar.update(1)
    finally:
        if video is not None:
            video.close()
        world.close()
    succ = sum(r["success"] for r in results)
    out = {
        "episodes": len(results),
        "successes": succ,
        "success_rate": succ / len(results),
        "failures": [
            {"seed": r["seed"], "phase": r["phase"], "reason": r["reason"]}
            for r in results
            if not r["success"]
        ],
        "sim_seconds": float(sum(r["sim_seconds"] for r in results)),
        "wall_seconds": float(time.perf_counter() - t0),
        "collisions": int(sum(r["collisions"] for r in results)),
        "tracking_rms_mm": float(np.mean([r["tracking_rms_mm"] for r in results])),
        "max_joint_step_rad": float(max(r["max_joint_step_rad"] for r in results)),
        "ik_solve_ms_median": float(np.median(ik.solve_times) * 1e3) if ik.solve_times else None,
        "oracle": bool(args.oracle),
    }
    if kind != "cube" or unknown:
        out["object"] = "unknown" if unknown and kind == "random" else kind
        out["unknown"] = unknown
        out["per_kind"] = _per_kind(results)
    if args.video:
        out["video"] = args.video
    if not args.json:
        print(f"{succ}/{len(results)} grasps succeeded; {out['collisions']} collisions; "
              f"sim {out['sim_seconds']:.0f} s in {out['wall_seconds']:.0f} s wall")  # fmt: skip
        for f in out["failures"]:
            print(f"  seed {f['seed']}: {f['phase']}: {f['reason']}")
    if not args.quiet:
        log(f"demo: {out['sim_seconds'] / max(out['wall_seconds'], 1e-9):.1f}x real time")
    return out


def _per_kind(results: list[dict]) -> dict:
    """Episodes, successes and success rate per object kind."""
    out: dict[str, dict] = {}
    for r in results:
        k = out.setdefault(r["object"], {"episodes": 0, "successes": 0})
        k["episodes"] += 1
        k["successes"] += int(r["success"])
    for k in out.values():
        k["success_rate"] = k["successes"] / k["episodes"]
    return dict(sorted(out.items()))
