"""``evgrasp reconstruct``: an intensity image from a static recording (or ``--sim``)."""

from __future__ import annotations

import argparse

from evgrasp.cli import reconstruct_video
from evgrasp.cli import types as t


def register(sub) -> None:
    p = sub.add_parser("reconstruct", help="reflectance image from a static event recording")
    p.add_argument("recording", nargs="?", help="any format `evgrasp events` reads")
    p.add_argument("--out", help="output PNG (recording) or folder for plots and grids (--sim)")
    p.add_argument("--preset", default="evk1-vga")
    p.add_argument(
        "--lux",
        type=t.positive_list,
        help="scene illuminance [lux] (recording: estimated if omitted; "
        "--sim: comma-separated, default 30,300)",
    )
    p.add_argument(
        "--window", type=t.window, help="T0:T1 in [s] after the first event (default: all)"
    )
    p.add_argument("--flat-dark", help="uniform dark flat-field recording of the same camera")
    p.add_argument("--flat-bright", help="uniform bright flat-field recording")
    p.add_argument(
        "--linear",
        action="store_true",
        help="write (and, with --sim, read) linear reflectance PNGs instead of sRGB print values",
    )
    p.add_argument("--sim", action="store_true", help="evaluate on emulated pictures")
    p.add_argument("--images", help="--sim: folder of PNG pictures (sRGB prints)")
    p.add_argument(
        "--durations", type=t.positive_list, default="0.5,2,10,40", help="--sim: windows [s]"
    )
    p.add_argument("--seed", type=t.seed, default=0)
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--json", action="store_true")
    reconstruct_video.add_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict:
    from evgrasp.jobs.reconstruct import cmd_reconstruct

    video = reconstruct_video.dispatch(args)
    if video is not None:
        return video
    return cmd_reconstruct(args)
