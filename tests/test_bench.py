"""Every ``evgrasp bench`` target runs, at a small size, and ends with its JSON object.

The numbers themselves are for closing notes (full size, by hand); here each target must run
through and report what it measures (``bench emulator`` crashed on a renamed sensor field and
no test ran it).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

SMALL = {
    "emulator": (["--repeat", "1", "--frames", "3", "--skip-memory", "--reference-seconds", "0.02"],
                 ["static_20s_vga_s", "static_speedup_vs_reference", "signal_over_render"]),
    "io": (["--repeat", "1", "--io-events", "20000", "--large-events", "0", "--sample", "none.raw"],
           ["synthetic_evt2"]),
    "env": (["--repeat", "1", "--steps", "20", "--event-steps", "4", "--vector-envs", "2"],
            ["state_ee_steps_per_s", "state_joint_steps_per_s", "events_batched_speedup_2_workers",
             "events_batched_ceiling_2_workers", "events_160x120_moving_vs_bare"]),
    "dataset": (["--samples", "2", "--episodes", "0"],
                ["local_1_samples_per_s", "local_2_samples_per_s", "scaling_2_workers"]),
    "reconstruct": (["--repeat", "1", "--reconstruct-seconds", "0.3"],
                    ["evk1-vga", "prophesee-hd"]),
    "demo": (["--demo-episodes", "1", "--repeat", "1"],
             ["no_video_x_real_time", "video_x_real_time"]),
    "sensor": (["--sensor-seconds", "6"], ["fit_wall_s", "fitted", "events"]),
    "video": (["--frames", "2"], ["runs", "peak_growth_mb"]),
}  # fmt: skip


def test_every_target_has_a_smoke_test() -> None:
    from evgrasp.bench import TARGETS

    assert set(SMALL) == set(TARGETS)


@pytest.mark.parametrize("target", sorted(SMALL))
def test_bench_target_runs_small(tmp_path, target) -> None:
    args, keys = SMALL[target]
    proc = subprocess.run(
        [sys.executable, "-m", "evgrasp.cli", "bench", target, *args, "--json"],
        capture_output=True, text=True, timeout=600, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in keys:
        assert key in result, (key, sorted(result))
