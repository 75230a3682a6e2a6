"""``evgrasp events info|convert|accumulate``: RAW (EVT 2/3), DAT, HDF5, NPZ, AEDAT 4, ROS bags."""

from __future__ import annotations

import argparse

from evgrasp.cli import types as t

FORMATS = ["evt2", "evt3", "dat", "hdf5", "npz", "aedat4", "rosbag"]


def register(sub) -> None:
    p = sub.add_parser("events", help="inspect, convert and accumulate event files")
    ev = p.add_subparsers(dest="events_command", required=True)

    def common(q) -> None:
        q.add_argument("--width", type=t.count(), help="sensor width if the header lacks it")
        q.add_argument("--height", type=t.count(), help="sensor height if the header lacks it")
        q.add_argument(
            "--strict",
            action="store_true",
            help="time jumps that are not plausible counter wraps are errors, not warnings",
        )
        q.add_argument("--topic", help="AEDAT 4 stream or ROS bag topic (default: the first)")
        q.add_argument("--json", action="store_true")

    q = ev.add_parser("info", help="format, geometry, count, time span, ON fraction, rate")
    q.add_argument("file")
    q.add_argument("--format", choices=FORMATS)
    common(q)
    q.set_defaults(func=_lazy("cmd_events_info"))

    q = ev.add_parser("convert", help="convert between any two formats (see 'info')")
    q.add_argument("input")
    q.add_argument("output")
    q.add_argument("--in-format", choices=FORMATS)
    q.add_argument("--out-format", choices=FORMATS)
    q.add_argument("--compression", choices=["lz4", "zstd", "none"], default="lz4",
                   help="AEDAT 4 output packets")  # fmt: skip
    q.add_argument("--message", choices=["dvs", "prophesee", "evt3", "mono"], default="dvs",
                   help="ROS bag output: dvs_msgs / prophesee_event_msgs EventArray, or "
                   "event_camera_msgs EventPacket with evt3 or mono payloads")  # fmt: skip
    q.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap",
                   help="ROS 2 bag output storage (a .bag output is ROS 1)")  # fmt: skip
    q.add_argument("--out-topic", default="/events", help="ROS bag output topic")
    common(q)
    q.set_defaults(func=_lazy("cmd_events_convert"))

    q = ev.add_parser("accumulate", help="accumulate [t0, t1) into a PNG (frame generator)")
    q.add_argument("file")
    q.add_argument("--t0", type=t.time_us, help="start in [us] (inclusive)")
    q.add_argument("--t1", type=t.time_us, help="end in [us] (exclusive)")
    q.add_argument("--out", required=True, help="output PNG")
    q.add_argument("--mode", choices=["binary", "counts"], default="binary")
    q.add_argument("--format", choices=FORMATS)
    common(q)
    q.set_defaults(func=_lazy("cmd_events_accumulate"))


def _lazy(name: str):
    """The command function of :mod:`evgrasp.perception.events.cli`, imported when it runs."""

    def run(args: argparse.Namespace) -> dict:
        from evgrasp.perception.events import cli

        return getattr(cli, name)(args)

    return run
