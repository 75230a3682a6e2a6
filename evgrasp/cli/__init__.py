"""The ``evgrasp`` command line: one module per command (its arguments and a thin ``run``).

Every command that produces numbers accepts ``--json``.

Errors in user input print one line ``evgrasp: error: ...`` to stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

import evgrasp
from evgrasp.core.errors import EvgraspError
from evgrasp.core.files import log, print_json

COMMANDS: tuple[str, ...] = (
    "demo",
    "render",
    "view",
    "emulate",
    "events",
    "experiment",
    "calibrate",
    "detect",
    "reconstruct",
    "sensor",
    "run",
    "ursim",
    "dataset",
    "evaluate",
    "bench",
)
"""Command modules of this package, in ``--help`` order; each imports only argparse when
registering, so ``evgrasp --help`` loads no MuJoCo, mink or OpenCV."""


class _Version(argparse.Action):
    """``--version``: ``evgrasp X.Y.Z`` and a newline on stdout, then exit 0 (printed here,
    not by argparse's ``version`` action, so the line ending never depends on its formatter)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, **kwargs) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        print(f"evgrasp {evgrasp.__version__}", flush=True)
        parser.exit(0)


def build_parser() -> argparse.ArgumentParser:
    import importlib

    parser = argparse.ArgumentParser(
        prog="evgrasp",
        description="Event-camera static perception and transparent-object grasping with a UR5e.",
    )
    parser.add_argument("--version", action=_Version, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one ``evgrasp: warning: ...`` line on stderr (no source excerpt)."""
    sys.stderr.write(f"evgrasp: warning: {message}\n")


def main(argv: Sequence[str] | None = None) -> int:
    import warnings

    warnings.showwarning = _show_warning
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], dict | None] = args.func
    try:
        result = func(args)
    except KeyboardInterrupt:
        log("evgrasp: interrupted")
        return 130
    except (EvgraspError, OSError) as exc:
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        sys.stderr.write(f"evgrasp: error: {message}\n")
        return 2
    code = 0
    if isinstance(result, int):  # a command that only has an exit status
        code, result = result, None
    if getattr(args, "json", False) and result is not None:
        print_json(result)
    if isinstance(result, dict):
        code = int(result.get("exit_code", 0))
    return code
