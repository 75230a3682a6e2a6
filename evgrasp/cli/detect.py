"""``evgrasp detect``: transparent-cube detection (simulated trials or a recording)."""

from __future__ import annotations

import argparse

from evgrasp.cli import types as t
from evgrasp.cli.object_options import add_object_options


def register(sub) -> None:
    p = sub.add_parser(
        "detect", help="transparent-cube detection (simulated trials or a recording)"
    )
    p.add_argument("--sim", action="store_true", help="randomized simulated trials")
    p.add_argument("--recording", help="an event file of a static scene (writes an annotated PNG)")
    p.add_argument("--trials", type=t.count(), default=20)
    p.add_argument("--empty-trials", type=t.count(0), default=20, help="scenes without a cube")
    p.add_argument("--seed", type=t.seed, default=0)
    p.add_argument("--preset", default="evk1-vga", help="sensor preset name or preset .toml")
    p.add_argument("--accumulate", type=t.positive,
                   help="window [s] (default 20 s as the thesis; --recording: all)")  # fmt: skip
    add_object_options(p, " (--sim)")
    p.add_argument("--calib", help="OpenCV calibration YAML (intrinsics) instead of ground truth")
    p.add_argument("--save-images", help="folder for annotated PNGs of every trial")
    p.add_argument("--out", help="annotated PNG for --recording (default detection.png)")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace):
    from evgrasp.jobs.detect import cmd_detect

    return cmd_detect(args)
