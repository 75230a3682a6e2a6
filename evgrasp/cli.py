"""The ``evgrasp`` command line. Every command that produces numbers accepts ``--json``.

Errors in user input print one line ``evgrasp: error: ...`` to stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import evgrasp
from evgrasp.core.errors import EvgraspError
from evgrasp.core.files import log, print_json


def _cmd_render(args: argparse.Namespace) -> dict:
    from evgrasp.envs.render_job import render_views
    from evgrasp.envs.scene import SceneOptions

    options = SceneOptions(camera_mount=args.mount)
    options.validate()
    result = render_views(Path(args.out), options, seed=args.seed)
    if not args.json:
        for name, path in result["files"].items():
            print(f"{name}: {path}")
    return result


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="evgrasp", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"evgrasp {evgrasp.__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("render", help="render the scene from both cameras and write PNGs")
    p.add_argument("--out", default="evgrasp_render", help="output folder")
    p.add_argument("--mount", choices=["wrist", "overhead"], default="wrist")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser("experiment", help="reproduce the thesis's static-response experiments")
    p.add_argument("which", choices=["sensitivity", "color", "reflectance", "accumulation", "all"])
    p.add_argument("--out", required=True, help="output folder for PNG, CSV, JSON, report")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--trials", type=int, default=4)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_lazy("evgrasp.experiments", "cmd_experiment"))

    p = sub.add_parser(
        "detect", help="transparent-cube detection (simulated trials or a recording)"
    )
    p.add_argument("--sim", action="store_true", help="randomized simulated trials")
    p.add_argument("--recording", help="an event file of a static scene (writes an annotated PNG)")
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--empty-trials", type=int, default=20, help="scenes without a cube")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--accumulate", type=float, help="window [s] (default 2 s)")
    p.add_argument("--calib", help="OpenCV calibration YAML (intrinsics) instead of ground truth")
    p.add_argument("--save-images", help="folder for annotated PNGs of every trial")
    p.add_argument("--out", help="annotated PNG for --recording (default detection.png)")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_lazy("evgrasp.detect_job", "cmd_detect"))

    p = sub.add_parser("demo", help="the scripted grasp demo (randomized episodes in MuJoCo)")
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--accumulate", type=float, default=2.0, help="static window [s]")
    p.add_argument("--video", help="MP4 of the first episodes (external view + event inset)")
    p.add_argument("--video-episodes", type=int, default=1)
    p.add_argument("--oracle", action="store_true", help="use the true cube pose (debugging)")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_lazy("evgrasp.demo", "cmd_demo"))

    _register_optional_commands(sub)
    return parser


def _lazy(module: str, name: str) -> Callable[[argparse.Namespace], dict]:
    """A command function imported only when the command runs (keeps ``--help`` fast)."""

    def run(args: argparse.Namespace) -> dict:
        import importlib

        return getattr(importlib.import_module(module), name)(args)

    return run


def _register_optional_commands(sub) -> None:
    """Commands defined by the subpackages (imported lazily so ``--help`` stays fast)."""
    import importlib

    for module in _COMMAND_MODULES:
        importlib.import_module(module).register(sub)


_COMMAND_MODULES: tuple[str, ...] = (
    "evgrasp.perception.events.cli",
    "evgrasp.bench",
    "evgrasp.calibrate_cli",
    "evgrasp.ursim_cli",
    "evgrasp.run_job",
)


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


if __name__ == "__main__":
    raise SystemExit(main())
