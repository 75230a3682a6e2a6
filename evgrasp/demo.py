"""``evgrasp demo``: randomized grasp episodes with the scripted policy, in MuJoCo.

Per episode: a randomized scene (as in ``evgrasp detect``), the MuJoCo robot / event / depth
implementations of the policy interfaces, the mink IK controller, and the scripted policy.
Success = the cube is lifted >= 0.1 m above the sponge and held for 1 s. ``--oracle`` gives the
policy the true cube pose (debugging only).
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from evgrasp.controllers.ik_controller import IKController
from evgrasp.core.errors import UsageError
from evgrasp.core.files import log
from evgrasp.core.progress import Progress
from evgrasp.envs.episode import World, run_episode


def write_video(path: str, frames: list[np.ndarray], fps: int = 25) -> None:
    from evgrasp.core.files import atomic_path

    if not frames:
        return
    h, w = frames[0].shape[:2]
    with atomic_path(path, ".mp4") as tmp:
        vw = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
        if not vw.isOpened():
            raise OSError(f"cannot open a video writer for {path}")
        for f in frames:
            vw.write(f[..., ::-1])
        vw.release()


def cmd_demo(args: argparse.Namespace) -> dict:
    if args.episodes < 1:
        raise UsageError(f"--episodes must be >= 1, got {args.episodes}")
    ik = IKController()
    world = World()
    results, frames = [], []
    t0 = time.perf_counter()
    with Progress(args.episodes, "demo", enabled=not args.quiet) as bar:
        for k in range(args.episodes):
            r = run_episode(args.seed + k, args.oracle, args.accumulate, ik, world=world,
                            record=bool(args.video) and k < args.video_episodes)  # fmt: skip
            frames += r.pop("_frames", [])
            results.append(r)
            bar.update(1)
    world.close()
    if args.video:
        write_video(args.video, frames)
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
    if args.video:
        out["video"] = args.video
    if not args.json:
        print(f"{succ}/{len(results)} grasps succeeded; {out['collisions']} collisions; "
              f"sim {out['sim_seconds']:.0f} s in {out['wall_seconds']:.0f} s wall")  # fmt: skip
        for f in out["failures"]:
            print(f"  seed {f['seed']}: {f['phase']}: {f['reason']}")
    log(f"demo: {out['sim_seconds'] / max(out['wall_seconds'], 1e-9):.1f}x real time")
    return out
