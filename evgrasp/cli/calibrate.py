"""``evgrasp calibrate``: static event-camera calibration (simulated or recordings) and hand-eye."""

from __future__ import annotations

from evgrasp.cli import types as t


def register(sub) -> None:
    p = sub.add_parser("calibrate", help="static event-camera calibration (and hand-eye)")
    p.add_argument("--sim", action="store_true", help="simulated captures with ground truth")
    p.add_argument("--hand-eye", action="store_true", help="eye-in-hand camera-to-flange")
    p.add_argument("--recordings", nargs="+", help="event files (or folders), one per pose")
    p.add_argument(
        "--flat-dark",
        help="flat field: a recording of a uniform black surface "
        "(the board's ink), with --flat-bright",
    )
    p.add_argument(
        "--flat-bright",
        help="flat field: a recording of a uniform white surface (the board's paper)",
    )
    p.add_argument(
        "--flat-seconds",
        type=t.positive,
        default=120.0,  # evgrasp.jobs.calibration.FLAT_SECONDS
        help="--sim: accumulation of each flat-field capture [s]",
    )
    p.add_argument("--no-flat", action="store_true", help="--sim: calibrate without a flat field")
    p.add_argument("--poses", type=t.count(), help="simulated poses (50 intrinsic, 12 hand-eye)")
    p.add_argument("--seed", type=t.seed, default=0)
    p.add_argument("--preset", default="evk1-vga", help="sensor preset name or preset .toml")
    p.add_argument("--accumulate", type=t.positive, default=20.0, help="seconds per view")
    p.add_argument("--via-files", help="write simulated views as RAW here, calibrate from them")
    p.add_argument("--squares-x", type=t.count(3), default=9)
    p.add_argument("--squares-y", type=t.count(3), default=7)
    p.add_argument("--square-size", type=t.positive, default=0.075, help="[m]")
    p.add_argument("--out", help="OpenCV YAML (a ROS camera_info YAML is written beside it)")
    p.add_argument("--images", help="write each view's event frame with its corners as PNG here")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args):
    from evgrasp.jobs.calibrate import cmd_calibrate

    return cmd_calibrate(args)
