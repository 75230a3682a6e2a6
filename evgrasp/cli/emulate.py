"""``evgrasp emulate IMAGE --duration S --lux L --out F.npz``: events of a static print."""

from __future__ import annotations

import argparse

from evgrasp.cli import types as t


def register(sub) -> None:
    p = sub.add_parser("emulate", help="emulate a static printed surface (PNG) for some seconds")
    p.add_argument("image", help="PNG of the print (sRGB; colour PNGs per channel)")
    p.add_argument(
        "--linear",
        action="store_true",
        help="the picture's values are linear reflectance (renders), not sRGB print values",
    )
    p.add_argument("--duration", type=t.positive, required=True, help="seconds")
    p.add_argument("--lux", type=t.positive, required=True, help="illuminance on the surface [lux]")
    p.add_argument("--preset", default="evk1-vga")
    p.add_argument("--seed", type=t.seed, default=0)
    p.add_argument("--out", required=True, help="output .npz")
    p.add_argument("--json", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict:
    from evgrasp.perception.events.cli import cmd_emulate

    return cmd_emulate(args)
