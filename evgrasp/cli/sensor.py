"""``evgrasp sensor fit|check``: fit the pixel model to your camera, or check a preset."""

from __future__ import annotations

import argparse

from evgrasp.cli import types as t


def register(sub) -> None:
    p = sub.add_parser(
        "sensor", help="fit the sensor model to your camera's recordings, or check it"
    )
    p.add_argument("action", choices=["fit", "check"])
    p.add_argument("recordings", nargs="+", metavar="REC:LUX",
                   help="static recordings of a uniform white card, and its lux")  # fmt: skip
    p.add_argument("--dark", help="fit: a lens-capped recording of the same camera")
    p.add_argument("--sensor-lux", action="store_true",
                   help="LUX is at the sensor plane, not on the card")  # fmt: skip
    p.add_argument("--card-reflectance", type=t.positive, default=None,
                   help="reflectance of the white card (default: white paper, 0.85)")  # fmt: skip
    p.add_argument("--base-preset", default="evk1-vga",
                   help="fit: preset giving the optics and the held parameters")  # fmt: skip
    p.add_argument("--preset", help="check: the preset (.toml or a built-in name)")
    p.add_argument("--out", help="fit: the preset file to write (.toml)")
    p.add_argument("--report", help="fit: PNG report (default: beside --out)")
    p.add_argument("--seed", type=t.seed, default=0, help="check: seed of the prediction")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict:
    from evgrasp.core.surface import PAPER_WHITE
    from evgrasp.jobs.sensor import cmd_sensor

    if args.card_reflectance is None:
        args.card_reflectance = PAPER_WHITE
    return cmd_sensor(args)
