"""``evgrasp dataset generate|info``: labelled static-scene datasets (local pool or Ray)."""

from __future__ import annotations

import argparse

from evgrasp.cli import types as t


def _executor_args(p) -> None:
    p.add_argument(
        "--executor",
        choices=["local", "ray"],
        default="local",
        help="local process pool, or Ray (pip install 'evgrasp[ray]')",
    )
    p.add_argument(
        "--workers",
        type=t.count(),
        default=1,
        help="worker processes (Ray: CPUs of a local instance)",
    )
    p.add_argument("--ray-address", help="an existing Ray cluster (ray start --head ...)")


def register(sub) -> None:
    p = sub.add_parser("dataset", help="generate and inspect labelled static-scene datasets")
    ds = p.add_subparsers(dest="dataset_command", required=True)
    q = ds.add_parser("generate", help="make the missing shards of a dataset (resumable)")
    q.add_argument("--out", required=True, help="dataset folder")
    q.add_argument("--samples", type=t.count(), required=True)
    q.add_argument("--seed", type=t.seed, default=0)
    q.add_argument("--shard-size", type=t.count(), default=16, help="samples per HDF5 shard")
    q.add_argument(
        "--duration", type=t.positive, default=2.0, help="static recording per sample [s]"
    )
    q.add_argument("--preset", default="evk1-vga", help="event sensor preset")
    q.add_argument("--rgb", action="store_true", help="also store the event camera's RGB render")
    q.add_argument("--object", default="cube",
                   help="cube, cylinder, prism, glass or random")  # fmt: skip
    q.add_argument(
        "--verify",
        action="store_true",
        help="re-check the complete shards' checksums first (damaged ones are redone)",
    )
    _executor_args(q)
    q.add_argument("--quiet", action="store_true")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=run_generate)
    q = ds.add_parser("info", help="what a dataset folder holds")
    q.add_argument("folder")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=run_info)


def run_generate(args: argparse.Namespace) -> dict:
    from pathlib import Path

    from evgrasp.datasets.generate import generate, repair
    from evgrasp.datasets.sample import SampleConfig
    from evgrasp.datasets.shards import DatasetSpec
    from evgrasp.envs.objects import check_kind
    from evgrasp.perception.events import get_preset

    get_preset(args.preset)  # an unknown preset is an error before anything is written
    check_kind(args.object)
    config = SampleConfig(args.seed, args.duration, args.preset, args.rgb, args.object)
    spec = DatasetSpec(args.samples, args.shard_size, config)
    folder = Path(args.out)
    checked = repair(folder) if args.verify else None
    out = generate(
        folder,
        spec,
        executor=args.executor,
        workers=args.workers,
        ray_address=args.ray_address,
        quiet=args.quiet,
    )
    if checked is not None:
        out["verified"] = checked
    if not args.json:
        print(
            f"{out['shards_made']} shards made, {out['shards_skipped']} already complete "
            f"-> {out['out']}"
        )
    return out


def run_info(args: argparse.Namespace) -> dict:
    from evgrasp.datasets.reader import info

    out = info(args.folder)
    if not args.json:
        print(
            f"{out['samples_complete']}/{out['samples']} samples in {out['shards_complete']}/"
            f"{out['shards']} shards, {out['events']} events, {out['bytes'] / 2**20:.1f} MiB"
        )
    return out
