"""The video options of ``evgrasp reconstruct`` (``--video``, ``--sim-video``,
``--lux-sweep``): arguments and dispatch, kept beside the command's module."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the video options to the ``reconstruct`` parser."""
    p.add_argument("--video", help="output MP4 of an event video (OUT.npz beside it)")
    p.add_argument("--fps", type=float, help="--video / --sim-video: frames per second")
    p.add_argument("--static-window", help="--video: the static part T0:T1 [s] (default: found)")
    p.add_argument("--sim-video", action="store_true", help="evaluate videos on moved pictures")
    p.add_argument("--motion", default="pan,zoom", help="--sim-video: pan and / or zoom")
    p.add_argument("--static-s", type=float, default=10.0, help="--sim-video: still seconds")
    p.add_argument("--motion-s", type=float, default=3.0, help="--sim-video: moving seconds")
    p.add_argument("--speed", type=float, default=30.0, help="--sim-video: pan speed [px/s]")
    p.add_argument(
        "--zoom-rate", type=float, default=0.05, help="--sim-video: zoom per second (0.05 = 5 %%)"
    )
    p.add_argument("--lux-sweep", help="--sim: illuminances [lux] to plan the light over")


def dispatch(args: argparse.Namespace) -> dict | None:
    """Run the video job the arguments ask for, or None (the plain reconstruction)."""
    if not (args.video or args.sim_video or args.lux_sweep):
        return None
    from evgrasp.core.errors import UsageError
    from evgrasp.jobs import reconstruct_video as job
    from evgrasp.perception.events import get_preset

    preset = get_preset(args.preset)
    if args.sim_video:
        return job.run_sim_video(args, preset)
    if args.lux_sweep:
        if not args.sim:
            raise UsageError("--lux-sweep goes with --sim (and --images DIR)")
        return job.run_lux_sweep(args, preset)
    if not args.recording:
        raise UsageError("--video needs a RECORDING")
    return job.run_recording(args, preset)
