"""``evgrasp bench dataset``: dataset samples per second with 1 and 2 local workers and with
Ray, and ``evaluate`` episodes per second; all in one run, on the same spec.

Each configuration generates the same ``--samples`` samples (shards of 4, 2 s recordings) into a
fresh temporary folder, so worker start-up is included, as a user would see it. Ray runs on a
local instance started before the clock (as a cluster would be; its start-up is reported as
``ray_init_s``) with as many CPUs as workers; its overhead is against the local pool with the
same number of workers.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from evgrasp.core.files import log
from evgrasp.datasets.generate import generate
from evgrasp.datasets.sample import SampleConfig
from evgrasp.datasets.shards import DatasetSpec


def bench_dataset(args: argparse.Namespace) -> dict:
    spec = DatasetSpec(args.samples, 4, SampleConfig(seed=0, duration=2.0))
    out: dict = {"samples": args.samples, "duration_s": 2.0}
    runs = [("local", 1), ("local", 2)]
    try:
        import ray

        runs.append(("ray", 2))
    except ImportError:
        log("bench dataset: Ray not installed (pip install 'evgrasp[ray]'): skipped")
    with tempfile.TemporaryDirectory() as tmp:
        for executor, workers in runs:
            if executor == "ray":  # a running instance, as on a cluster (start-up reported)
                import ray

                from evgrasp.core.workers import worker_env

                t0 = time.perf_counter()
                with worker_env():
                    ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
                out["ray_init_s"] = time.perf_counter() - t0
            r = generate(
                Path(tmp) / f"{executor}{workers}",
                spec,
                executor=executor,
                workers=workers,
                quiet=True,
            )
            if executor == "ray":
                ray.shutdown()
            key = f"{executor}_{workers}"
            out[f"{key}_samples_per_s"] = args.samples / r["wall_s"]
            log(f"bench dataset: {key}: {out[f'{key}_samples_per_s']:.2f} samples/s")
    out["scaling_2_workers"] = out["local_2_samples_per_s"] / out["local_1_samples_per_s"]
    if "ray_2_samples_per_s" in out:
        out["ray_overhead_vs_local"] = out["local_2_samples_per_s"] / out["ray_2_samples_per_s"] - 1
    out["samples_per_core_second"] = out["local_1_samples_per_s"]
    if args.episodes:
        from evgrasp.jobs.evaluate import evaluate

        ev = evaluate(args.episodes, 0, workers=2, quiet=True)
        out.update(
            evaluate_episodes=ev["episodes"],
            evaluate_success_rate=ev["success_rate"],
            evaluate_ci95=ev["ci95"],
            evaluate_episodes_per_s=ev["episodes_per_s"],
        )
        log(f"bench dataset: evaluate {ev['successes']}/{ev['episodes']} with 2 workers")
    return out
