"""``evgrasp view``: MuJoCo's viewer on the randomized scene (needs a display)."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    from evgrasp.jobs.view import OBJECT_KINDS

    p = sub.add_parser("view", help="MuJoCo's viewer on the randomized scene (needs a display)")
    p.add_argument("--object", choices=OBJECT_KINDS, default=OBJECT_KINDS[0],
                   help="the object on the sponge")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="scene seed (as ursim / run use it)")
    p.add_argument("--window", type=float, default=2.0,
                   help="event accumulation shown in the corner [s] (0: none)")  # fmt: skip
    p.add_argument("--duration", type=float, default=0.0,
                   help="close after this many simulated seconds (0: stay open)")  # fmt: skip
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from evgrasp.jobs.view import cmd_view

    cmd_view(args)
