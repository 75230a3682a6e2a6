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


class ArgumentRefused(Exception):
    """A command-line argument the parser refused (the message names it)."""


class Parser(argparse.ArgumentParser):
    """``argparse`` whose errors are one line (and a JSON object with ``--json``), not a usage
    block: :func:`main` reports them like every other refusal."""

    def error(self, message: str):  # type: ignore[override]
        raise ArgumentRefused(f"{self.prog}: {message}")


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

    parser = Parser(
        prog="evgrasp",
        description="Event-camera static perception and transparent-object grasping with a UR5e.",
    )
    parser.add_argument("--version", action=_Version, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one ``evgrasp: warning: ...`` line on stderr (no source excerpt)."""
    sys.stderr.write(f"evgrasp: warning: {message}\n")


def _refusal(message: str, code: int, outcome: str, wants_json: bool) -> int:
    """One ``evgrasp: error:`` line on stderr; with ``--json`` also the outcome as the last
    stdout line (scripts that parse it get an object for every outcome)."""
    sys.stderr.write(f"evgrasp: error: {message}\n")
    if wants_json:
        print_json({"outcome": outcome, "exit_code": code, "error": message})
    return code


def _first_line(exc: BaseException) -> str:
    return str(exc).splitlines()[0] if str(exc).strip() else type(exc).__name__


def main(argv: Sequence[str] | None = None) -> int:
    import warnings

    from evgrasp.cli.types import join_dash_values

    warnings.showwarning = _show_warning
    argv = join_dash_values(list(sys.argv[1:] if argv is None else argv))
    # Before parsing, --json is only known from the words: a refused argument still owes it.
    wants_json = "--json" in argv
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        check = getattr(args, "check", None)
        if check is not None:
            check(args)  # cross-argument rules, still before anything runs
    except ArgumentRefused as exc:
        return _refusal(str(exc), 2, "refused", wants_json)
    wants_json = bool(getattr(args, "json", False))
    func: Callable[[argparse.Namespace], dict | None] = args.func
    from evgrasp.perception.events.accel import lean_numba

    lean_numba()  # a command's start-up: numba without SciPy's linear algebra
    try:
        result = func(args)
    except KeyboardInterrupt:
        log("evgrasp: interrupted")
        if wants_json:
            print_json({"outcome": "interrupted", "exit_code": 130})
        return 130
    except (EvgraspError, OSError) as exc:
        return _refusal(_first_line(exc), 2, "refused", wants_json)
    except Exception as exc:
        # A bug: the traceback goes to stderr, and --json still ends with an object.
        import traceback

        traceback.print_exc()
        message = f"internal error: {type(exc).__name__}: {_first_line(exc)}"
        return _refusal(message, 1, "error", wants_json)
    code = 0
    if isinstance(result, int):  # a command that only has an exit status
        code, result = result, None
    if wants_json and result is not None:
        print_json(result)
    if isinstance(result, dict):
        code = int(result.get("exit_code", 0))
    return code
