"""``evgrasp bench emulator|io|env|dataset|reconstruct|demo|sensor|video``: benchmarks, as JSON."""

from __future__ import annotations

import argparse

from evgrasp.cli import types as t


def register(sub) -> None:
    p = sub.add_parser("bench", help="run a benchmark and report its numbers")
    p.add_argument(
        "target",
        choices=["emulator", "env", "io", "dataset", "reconstruct", "demo", "sensor", "video"],
    )
    p.add_argument("--repeat", type=t.count(), default=3)
    p.add_argument("--frames", type=t.count(2), default=40)
    p.add_argument("--steps", type=t.count(), default=2000, help="state-mode steps (env)")
    p.add_argument("--event-steps", type=t.count(), default=50, help="events-mode steps (env)")
    p.add_argument("--vector-envs", type=t.count(2), default=None,
                   help="env: one batched vector size, not 8 and 16 (quick)")  # fmt: skip
    p.add_argument("--skip-memory", action="store_true")
    p.add_argument(
        "--run60-sensor-lux", type=t.positive, default=0.2, help="uniform field of the 60 s run"
    )
    p.add_argument("--io-events", type=t.count(), default=20_000_000, help="synthetic events (io)")
    p.add_argument("--large-events", type=t.count(0), default=1_000_000_000,
                   help="events of the streamed large file (io; 0 skips it)")  # fmt: skip
    p.add_argument("--samples", type=t.count(), default=96, help="dataset samples (dataset)")
    p.add_argument("--demo-episodes", type=t.count(), default=3, help="demo episodes (demo)")
    p.add_argument("--episodes", type=t.count(0), default=200,
                   help="evaluate episodes with 2 workers (dataset; 0 skips)")  # fmt: skip
    p.add_argument("--sample", default="../shared/data/evt2_sample.raw", help="EVT2 file (io)")
    p.add_argument("--sensor-seconds", type=t.positive, default=60.0,
                   help="length of each white-card recording (sensor)")  # fmt: skip
    p.add_argument("--reference-seconds", type=t.positive, default=2.0,
                   help="simulated time of the reference path on its crop (emulator)")  # fmt: skip
    p.add_argument("--reconstruct-seconds", type=t.positive, default=10.0,
                   help="length of the reconstructed recordings (reconstruct)")  # fmt: skip
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict:
    from evgrasp.bench import cmd_bench

    return cmd_bench(args)
