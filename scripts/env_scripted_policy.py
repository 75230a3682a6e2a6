"""The scripted grasp policy driven through the Gymnasium API; reports the success rate.

    python scripts/env_scripted_policy.py --episodes 5 [--seed 0] [--video episode.mp4] [--json]

The policy sees only observations (event window, depth, proprioception); native 640x480
events are needed by the detector, depth is observed at 424x240.
"""

from __future__ import annotations

import argparse
import sys
import time

import gymnasium as gym

import evgrasp
from evgrasp.core.files import print_json
from evgrasp.core.progress import Progress
from evgrasp.envs.env_policy import ScriptedEnvPolicy, run_env_episode

gym.register_envs(evgrasp)  # registered by the import; this marks it used


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--video", help="MP4 of the first episode (external view)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    env = gym.make(
        "evgrasp/TransparentCubeGrasp-v0",
        obs_mode="events",
        event_size=(640, 480),
        depth_size=(424, 240),
        render_mode="rgb_array" if args.video else None,
    )
    policy = ScriptedEnvPolicy(env)
    results, frames = [], []
    t0 = time.perf_counter()
    with Progress(args.episodes, "episodes") as bar:
        for k in range(args.episodes):
            keep = frames if args.video and k == 0 else None
            results.append(run_env_episode(env, policy, args.seed + k, keep))
            bar.update(1)
    env.close()
    if args.video:
        from evgrasp.jobs.demo import write_video

        write_video(args.video, frames)
    n_ok = sum(r["success"] for r in results)
    out = {"episodes": len(results), "successes": n_ok, "success_rate": n_ok / len(results),
           "failures": [r for r in results if not r["success"]],
           "wall_seconds": time.perf_counter() - t0}  # fmt: skip
    if args.json:
        print_json(out)
    else:
        print(f"{n_ok}/{len(results)} episodes succeeded in {out['wall_seconds']:.0f} s")
        for r in out["failures"]:
            print(f"  seed {r['seed']}: {r['phase']} {r['reason']}", file=sys.stdout)


if __name__ == "__main__":
    main()
