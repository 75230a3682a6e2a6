"""A random agent in ``evgrasp/TransparentCubeGrasp-v0``; saves the last event frame as PNG.

python scripts/env_random_agent.py --steps 100 --out random_agent.png
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import evgrasp
from evgrasp.core.files import write_png
from evgrasp.perception.events.accumulate import binary_frame

gym.register_envs(evgrasp)  # registered by the import; this marks it used


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="random_agent.png")
    args = ap.parse_args()
    env = gym.make("evgrasp/TransparentCubeGrasp-v0", obs_mode="events")
    env.action_space.seed(args.seed)
    obs, info = env.reset(seed=args.seed)
    total = 0.0
    for _ in range(args.steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        total += reward
        if terminated or truncated:
            obs, info = env.reset()
    env.close()
    write_png(args.out, binary_frame(obs["events"].astype(np.int32)))
    print(f"{args.steps} steps, return {total:.1f}, last phase {info['contact_phase']!r}, "
          f"{int(obs['events'].sum())} events in the window -> {args.out}")  # fmt: skip


if __name__ == "__main__":
    main()
