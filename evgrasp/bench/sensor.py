"""``evgrasp bench sensor``: ``evgrasp sensor fit`` on two 60 s VGA white-card recordings.

The recordings (0.7 and 300 lux at the sensor, ``evk1-vga``, EVT 2.0 RAW, about 30 M events
together) are emulated into a temporary folder first; the fit then runs as the command a user
types, in a fresh interpreter, and its wall time and peak memory (``ru_maxrss`` of the child)
are reported.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from evgrasp.core.files import log

LEVELS_LUX = (0.7, 300.0)
"""White-card illuminance at the sensor [lux] of the two recordings."""


def bench_sensor(args: argparse.Namespace) -> dict:
    from evgrasp.perception.events import EventEmulator, get_preset
    from evgrasp.perception.events.io import write_events

    preset = get_preset("evk1-vga")
    seconds = float(args.sensor_seconds)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        specs, events = [], 0
        for k, lux in enumerate(LEVELS_LUX):
            em = EventEmulator(preset.with_(sensor_seed=7), seed=k, distortion=False,
                               scene_lux=lux / preset.optics.sensor_fraction)  # fmt: skip
            white = np.ones(em.shape, np.float32)
            em.reset(white)
            path = d / f"card_{lux:g}lux.raw"
            log(f"bench sensor: emulating {seconds:g} s at {lux:g} lux")
            n = [0]

            def counted(chunks, n=n):
                for ev in chunks:
                    n[0] += len(ev)
                    yield ev

            write_events(path, counted(em.static(white, seconds)), preset.width, preset.height)
            events += n[0]
            specs.append(f"{path}:{lux}")
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "evgrasp.cli", "sensor", "fit", *specs, "--sensor-lux",
             "--out", str(d / "fitted.toml"), "--quiet", "--json"],
            capture_output=True, text=True, cwd=d,
        )  # fmt: skip
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"sensor fit failed: {proc.stderr.strip()}")
        fit = json.loads(proc.stdout.strip().splitlines()[-1])
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return {
        "recordings": len(specs),
        "seconds_each": seconds,
        "events": int(events),
        "fit_wall_s": wall,
        "fit_peak_rss_mb": peak_mb,
        "events_per_s": events / wall,
        "fitted": fit["fitted"],
        "held": fit["held"],
        "targets": {"wall_s": 60.0, "rss_mb": 1024.0},
    }
