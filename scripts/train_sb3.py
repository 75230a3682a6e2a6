"""Train a Stable-Baselines3 agent on ``evgrasp/TransparentCubeGrasp-v0``.

Needs the ``rl`` extra (``pip install "evgrasp[rl]"``). Examples::

    python scripts/train_sb3.py --mode state --steps 200000 --envs 2
    python scripts/train_sb3.py --mode events --steps 2048

``--mode state`` observes proprioception + the true cube pose (an MLP policy);
``--mode events`` observes the event window and the depth image through
:class:`evgrasp.envs.wrappers.ImageObservation` (SB3 picks its NatureCNN for both images).

Writes into ``--out`` (default ``evgrasp_out/sb3_<mode>_<algo>_s<seed>``): ``model.zip`` (the
trained agent; written to a temp file, then renamed), ``progress.csv`` (SB3's log per rollout:
``rollout/ep_rew_mean``, ``rollout/success_rate`` = evgrasp's ``is_success`` over the last 100
episodes, ``time/total_timesteps``), ``episodes.csv`` (one line per finished episode: env steps
so far, return, length, success) and, when tensorboard is installed, a TensorBoard log in
``tb/``. The log goes to stderr; the last line of stdout is one JSON object with the run's
numbers (steps per second, final success rate and return, evaluation).
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import json
import os
import sys
import time
from pathlib import Path

ALGOS = ("ppo", "sac")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--mode", choices=("state", "events"), default="state")
    p.add_argument("--algo", choices=ALGOS, default="ppo")
    p.add_argument("--steps", type=int, default=200_000, help="environment steps in all")
    p.add_argument("--envs", type=int, default=1, help="parallel environments (subprocesses)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-steps", type=int, default=None,
                   help="PPO rollout length per env (default 2048 state, 256 events)")  # fmt: skip
    p.add_argument("--eval-episodes", type=int, default=None,
                   help="evaluation episodes (default 10 state, 0 events)")  # fmt: skip
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--json", action="store_true", help="(the JSON line is always printed)")
    args = p.parse_args(argv)
    for name in ("steps", "envs", "torch_threads"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be at least 1")
    if args.n_steps is not None and args.n_steps < 2:
        p.error("--n-steps must be at least 2")
    if args.eval_episodes is None:
        args.eval_episodes = 10 if args.mode == "state" else 0
    elif args.eval_episodes < 0:
        p.error("--eval-episodes must be >= 0")
    return args


def make_env(mode: str, n_envs: int, seed: int):
    """SB3 VecEnv of ``n_envs`` Monitor-wrapped evgrasp envs (subprocesses when > 1)."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from evgrasp.envs.registration import ENV_ID
    from evgrasp.envs.wrappers import ImageObservation

    # "evgrasp:<id>": Gymnasium imports evgrasp (which registers the id) in each subprocess too.
    return make_vec_env(
        f"evgrasp:{ENV_ID}",
        n_envs=n_envs,
        seed=seed,
        env_kwargs={"obs_mode": mode},
        wrapper_class=ImageObservation if mode == "events" else None,
        vec_env_cls=SubprocVecEnv if n_envs > 1 else DummyVecEnv,
    )


def episode_logger(path: Path):
    """SB3 callback appending one CSV line per finished episode (a log, flushed per line)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeLog(BaseCallback):
        count = 0

        def _on_training_start(self) -> None:
            self._file = open(path, "w", newline="")  # noqa: SIM115  (closed at training end)
            self._csv = csv.writer(self._file)
            self._csv.writerow(["timesteps", "return", "length", "success"])

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", ()):
                ep = info.get("episode")
                if ep is not None:
                    row = [self.num_timesteps, f"{ep['r']:.4f}", ep["l"],
                           int(bool(info.get("is_success", False)))]  # fmt: skip
                    self._csv.writerow(row)
                    self._file.flush()
                    self.count += 1
            return True

        def _on_training_end(self) -> None:
            self._file.close()

    return EpisodeLog()


def build_model(args: argparse.Namespace, env, logger):
    from stable_baselines3 import PPO, SAC

    # MLP policies run faster on the CPU; the CNN may use a GPU when there is one.
    device = "cpu" if args.mode == "state" else "auto"
    if args.algo == "sac":
        model = SAC("MultiInputPolicy", env, seed=args.seed, device=device, verbose=0,
                    buffer_size=min(args.steps, 1_000_000))  # fmt: skip
    else:
        n_steps = args.n_steps or (2048 if args.mode == "state" else 256)
        batch = min(256, n_steps * args.envs)
        model = PPO("MultiInputPolicy", env, n_steps=n_steps, batch_size=batch, seed=args.seed,
                    device=device, verbose=0)  # fmt: skip
    model.set_logger(logger)
    return model


def evaluate(model, mode: str, episodes: int, seed: int) -> dict[str, float] | None:
    """Deterministic policy on fresh seeds: success rate and mean return."""
    if episodes == 0:
        return None
    env = make_env(mode, 1, seed + 10_000)
    successes, returns = 0, []
    for _ in range(episodes):
        obs, done, ret, info = env.reset(), False, 0.0, {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, dones, infos = env.step(action)
            ret, done, info = ret + float(reward[0]), bool(dones[0]), infos[0]
        successes += bool(info.get("is_success", False))
        returns.append(ret)
    env.close()
    return {"episodes": episodes, "success_rate": successes / episodes,
            "mean_return": sum(returns) / episodes}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if importlib.util.find_spec("stable_baselines3") is None:
        print('error: stable-baselines3 is missing: pip install "evgrasp[rl]"', file=sys.stderr)
        return 2
    import torch
    from stable_baselines3.common.logger import CSVOutputFormat, HumanOutputFormat, Logger

    torch.set_num_threads(args.torch_threads)
    out = args.out or Path("evgrasp_out") / f"sb3_{args.mode}_{args.algo}_s{args.seed}"
    out.mkdir(parents=True, exist_ok=True)
    formats = [HumanOutputFormat(sys.stderr), CSVOutputFormat(str(out / "progress.csv"))]
    if importlib.util.find_spec("tensorboard") is not None:
        from stable_baselines3.common.logger import TensorBoardOutputFormat

        formats.append(TensorBoardOutputFormat(str(out / "tb")))
    else:
        print("tensorboard is not installed: no TensorBoard log", file=sys.stderr)
    env = make_env(args.mode, args.envs, args.seed)
    model = build_model(args, env, Logger(str(out), formats))
    extractors = getattr(model.policy.features_extractor, "extractors", {})
    nets = {k: type(v).__name__ for k, v in extractors.items()}
    print(f"features extractors: {nets}", file=sys.stderr)
    t0 = time.perf_counter()
    episodes = episode_logger(out / "episodes.csv")
    model.learn(args.steps, callback=episodes)
    wall = time.perf_counter() - t0
    tmp = out / "model.tmp.zip"
    model.save(tmp)
    os.replace(tmp, out / "model.zip")
    env.close()
    ev = evaluate(model, args.mode, args.eval_episodes, args.seed)
    successes = list(model.ep_success_buffer or [])
    rewards = [e["r"] for e in (model.ep_info_buffer or [])]
    result = {
        "mode": args.mode, "algo": args.algo, "steps": int(model.num_timesteps),
        "envs": args.envs, "seed": args.seed, "wall_s": round(wall, 1),
        "steps_per_s": round(model.num_timesteps / wall, 2),
        "features_extractors": nets,
        "success_rate_last100": sum(successes) / len(successes) if successes else None,
        "ep_return_mean_last100": sum(rewards) / len(rewards) if rewards else None,
        "episodes": episodes.count, "evaluation": ev, "model": str(out / "model.zip"),
    }  # fmt: skip
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
