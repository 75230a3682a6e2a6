"""``evgrasp demo``: the scripted grasp demo (randomized episodes in MuJoCo)."""

from __future__ import annotations

import argparse

from evgrasp.cli import types as t
from evgrasp.cli.object_options import add_object_options


def register(sub) -> None:
    p = sub.add_parser("demo", help="the scripted grasp demo (randomized episodes in MuJoCo)")
    p.add_argument("--episodes", type=t.count(), default=3)
    p.add_argument("--seed", type=t.seed, default=0)
    p.add_argument("--preset", default="evk1-vga", help="sensor preset name or preset .toml")
    p.add_argument("--accumulate", type=t.positive, default=2.0, help="static window [s]")
    add_object_options(p)
    p.add_argument("--video", help="MP4: external view | event frame with the detection | depth")
    p.add_argument("--video-episodes", type=t.count(0), help="episodes in the video (default: all)")
    p.add_argument("--oracle", action="store_true", help="use the true cube pose (debugging)")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace):
    from evgrasp.jobs.demo import cmd_demo

    return cmd_demo(args)
