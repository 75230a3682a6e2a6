"""The object options shared by ``demo`` and ``detect --sim``."""

from __future__ import annotations

import argparse

from evgrasp.cli import types as t


def add_object_options(p: argparse.ArgumentParser, where: str = "") -> None:
    """``--object``, ``--object-size`` and ``--unknown``; ``where`` ends the ``--object``
    help (e.g. " (--sim)")."""
    p.add_argument("--object", default="cube",
                   help=f"cube, cylinder, prism, glass, random or unknown{where}")  # fmt: skip
    p.add_argument(
        "--object-size",
        type=t.positive,
        nargs=2,
        metavar=("WIDTH", "HEIGHT"),
        help="fixed object size [m] (default: drawn from the kind's range)",
    )
    p.add_argument(
        "--unknown",
        action="store_true",
        help="perceive the object without its kind or size (two views)",
    )
