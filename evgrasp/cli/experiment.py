"""``evgrasp experiment``: the thesis's static-response experiments."""

from __future__ import annotations

import argparse

from evgrasp.cli import types as t


def register(sub) -> None:
    p = sub.add_parser("experiment", help="reproduce the thesis's static-response experiments")
    p.add_argument("which", choices=["sensitivity", "color", "reflectance", "accumulation", "all"])
    p.add_argument("--out", required=True, help="output folder for PNG, CSV, JSON, report")
    p.add_argument("--seed", type=t.seed, default=0)
    p.add_argument("--trials", type=t.count(), default=4)
    p.add_argument("--preset", default="evk1-vga", help="sensor preset name or preset .toml")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace):
    from evgrasp.jobs.experiments import cmd_experiment

    return cmd_experiment(args)
