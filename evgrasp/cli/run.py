"""``evgrasp run --config FILE [--execute] [--yes]``: the grasp on the configured robot.

A dry run by default; exit codes in :mod:`evgrasp.jobs.run`.
"""

from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser("run", help="run the grasp policy on the configured robot (dry run default)")
    p.add_argument("--config", required=True, help="TOML configuration (see evgrasp.config)")
    p.add_argument("--execute", action="store_true", help="actually move the arm")
    p.add_argument("--yes", action="store_true", help="do not ask for confirmation")
    p.add_argument("--video", help="MP4: external view | event frame with the detection | depth")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict:
    from evgrasp.jobs.run import cmd_run

    return cmd_run(args)
