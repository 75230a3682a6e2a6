"""``evgrasp bench TARGET``: benchmarks whose numbers go into closing notes (not timed tests).

One module per target; :func:`cmd_bench` dispatches. Each target returns one JSON object;
ratios are measured in the same run.
"""

from __future__ import annotations

import argparse
import importlib
import json

TARGETS = ("emulator", "io", "env", "dataset", "reconstruct", "demo", "sensor", "video")
"""Each target ``T`` is :func:`evgrasp.bench.T.bench_T`."""


def cmd_bench(args: argparse.Namespace) -> dict:
    """Run the benchmark ``args.target`` and return its numbers."""
    module = importlib.import_module(f"evgrasp.bench.{args.target}")
    result = getattr(module, f"bench_{args.target}")(args)
    if not args.json:
        print(json.dumps(result, indent=2))
    return result
