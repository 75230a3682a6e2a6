"""``evgrasp render``: PNGs from both wrist cameras, depth and an external view."""

from __future__ import annotations

import argparse

from evgrasp.cli import types as t


def register(sub) -> None:
    p = sub.add_parser("render", help="render the scene from both cameras and write PNGs")
    p.add_argument("--out", default="evgrasp_render", help="output folder")
    p.add_argument("--mount", choices=["wrist", "overhead"], default="wrist")
    p.add_argument("--seed", type=t.seed, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace):
    from pathlib import Path

    from evgrasp.envs.render_job import render_views
    from evgrasp.envs.scene import SceneOptions

    options = SceneOptions(camera_mount=args.mount)
    options.validate()
    result = render_views(Path(args.out), options, seed=args.seed)
    if not args.json:
        for name, path in result["files"].items():
            print(f"{name}: {path}")
    return result
