"""``evgrasp emulate IMAGE --duration S --lux L --out F.npz``: events of a static print;
``evgrasp emulate VIDEO --fps F [--static S] --lux L --out FILE``: events of a video."""

from __future__ import annotations

import argparse

from evgrasp.cli import types as t


def register(sub) -> None:
    p = sub.add_parser(
        "emulate", help="emulate a static printed surface (PNG) for some seconds, or a video"
    )
    p.add_argument(
        "image",
        help="PNG of the print (sRGB; colour PNGs per channel), or a VIDEO: an MP4 / AVI file "
        "or a folder of PNG / JPEG frames",
    )
    p.add_argument(
        "--linear",
        action="store_true",
        help="the picture's values are linear reflectance (renders), not sRGB print values",
    )
    p.add_argument("--duration", type=t.positive, help="seconds (a picture; required there)")
    p.add_argument("--fps", type=t.positive, help="video: frame rate (required for a folder)")
    p.add_argument(
        "--static", type=t.non_negative, help="video: seconds the first frame is held still"
    )
    p.add_argument(
        "--substep-fraction",
        type=t.positive,
        default=0.5,
        help="video: bound per sub-step, in thresholds (default 0.5)",
    )
    p.add_argument(
        "--substep-rule",
        choices=["deviation", "change"],
        default="deviation",
        help="video: bound the log path's deviation (default) or its change per sub-step",
    )
    p.add_argument("--lux", type=t.positive, required=True, help="illuminance on the surface [lux]")
    p.add_argument("--preset", default="evk1-vga")
    p.add_argument("--seed", type=t.seed, default=0)
    p.add_argument("--out", required=True, help="output .npz (a video: any `events` format)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict:
    from evgrasp.core.errors import UsageError
    from evgrasp.perception.events.cli import cmd_emulate
    from evgrasp.perception.events.video import is_video_input

    if is_video_input(args.image):
        from evgrasp.jobs.emulate_video import cmd_emulate_video

        args.video_path = args.image
        return cmd_emulate_video(args)
    if args.duration is None:
        raise UsageError("--duration is required for a picture")
    if args.fps is not None or args.static is not None:
        raise UsageError("--fps / --static are for a video (a file or a folder of frames)")
    return cmd_emulate(args)
