"""``evgrasp evaluate``: success rate of the scripted grasp over many randomized episodes."""

from __future__ import annotations

import argparse

from evgrasp.cli import types as t
from evgrasp.cli.dataset import _executor_args


def register(sub) -> None:
    p = sub.add_parser("evaluate", help="the scripted grasp (with perception) over N episodes")
    p.add_argument("--episodes", type=t.count(), default=100)
    p.add_argument("--seed", type=t.seed, default=0)
    p.add_argument("--accumulate", type=t.positive, default=2.0, help="static window [s]")
    p.add_argument("--preset", default="evk1-vga", help="sensor preset name or preset .toml")
    p.add_argument("--object", default="cube",
                   help="cube, cylinder, prism, glass, random or unknown")  # fmt: skip
    _executor_args(p)
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict:
    from evgrasp.jobs.evaluate import evaluate

    out = evaluate(
        args.episodes,
        args.seed,
        window=args.accumulate,
        executor=args.executor,
        workers=args.workers,
        ray_address=args.ray_address,
        quiet=args.quiet,
        preset=args.preset,
        object=args.object,
    )
    if not args.json:
        lo, hi = out["ci95"]
        print(
            f"{out['successes']}/{out['episodes']} grasps succeeded "
            f"({100 * out['success_rate']:.1f} %, 95 % interval {100 * lo:.1f}-{100 * hi:.1f} %)"
        )
        for f in out["failed_seeds"]:
            print(f"  seed {f['seed']}: {f['phase']}: {f['reason']}  ({f['replay']})")
    return out
