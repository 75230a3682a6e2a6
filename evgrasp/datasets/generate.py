"""``evgrasp dataset generate`` and ``--verify``: make the missing shards, check the made ones."""

from __future__ import annotations

import time
from pathlib import Path

from evgrasp.core.errors import UsageError
from evgrasp.core.progress import Progress
from evgrasp.datasets.executors import run_tasks
from evgrasp.datasets.shards import (
    DatasetSpec,
    complete_shards,
    make_shard,
    open_for_writing,
    read_manifest,
    sha256,
    shard_name,
    write_manifest,
)


def generate(
    folder: Path,
    spec: DatasetSpec,
    *,
    executor: str = "local",
    workers: int = 1,
    ray_address: str | None = None,
    quiet: bool = False,
) -> dict:
    """Make every shard of ``spec`` not yet complete in ``folder``; returns a summary."""
    if spec.samples < 1 or spec.shard_size < 1:
        raise UsageError("--samples and --shard-size must be >= 1")
    if not spec.sample.duration > 0:
        raise UsageError(f"--duration must be positive, got {spec.sample.duration}")
    manifest = open_for_writing(folder, spec)
    done = complete_shards(folder, manifest)
    todo = [j for j in range(spec.shards) if j not in done]
    t0 = time.perf_counter()
    made = []
    with Progress(len(todo), "dataset", "shards", enabled=not quiet) as bar:

        def on_done(entry: dict) -> None:
            manifest["shards"][str(entry["shard"])] = entry
            write_manifest(folder, manifest)
            made.append(entry)
            bar.update(1)

        run_tasks(
            make_shard,
            [(str(folder), spec, j) for j in todo],
            executor=executor,
            workers=workers,
            ray_address=ray_address,
            on_done=on_done,
        )
    wall = time.perf_counter() - t0
    samples_made = sum(e["count"] for e in made)
    return {
        "out": str(folder),
        "samples": spec.samples,
        "shards": spec.shards,
        "shards_skipped": len(done),
        "shards_made": len(made),
        "samples_made": samples_made,
        "wall_s": wall,
        "samples_per_s": samples_made / wall if wall > 0 and made else 0.0,
        "executor": executor,
        "workers": workers,
    }


def repair(folder: Path) -> dict:
    """:func:`verify`, then forget damaged shards (file and manifest entry) so that
    :func:`generate` redoes them. A folder without a dataset yet: nothing to check."""
    if read_manifest(folder) is None:
        return {
            "out": str(folder),
            "shards": 0,
            "ok": 0,
            "missing": [],
            "damaged": [],
            "complete": False,
        }
    result = verify(folder)
    if result["damaged"]:
        manifest = read_manifest(folder)
        for j in result["damaged"]:
            manifest["shards"].pop(str(j), None)
            (folder / shard_name(j)).unlink(missing_ok=True)
        write_manifest(folder, manifest)
    return result


def verify(folder: Path) -> dict:
    """Re-check every listed shard's SHA-256; list missing and damaged shards."""
    manifest = read_manifest(folder)
    if manifest is None:
        raise UsageError(f"{folder}: no dataset here (no manifest.json)")
    spec = manifest["spec"]
    n_shards = -(-spec["samples"] // spec["shard_size"])
    missing, damaged, ok = [], [], 0
    for j in range(n_shards):
        entry = manifest["shards"].get(str(j))
        path = folder / shard_name(j)
        if entry is None or not path.exists():
            missing.append(j)
        elif sha256(path) != entry["sha256"]:
            damaged.append(j)
        else:
            ok += 1
    return {
        "out": str(folder),
        "shards": n_shards,
        "ok": ok,
        "missing": missing,
        "damaged": damaged,
        "complete": not missing and not damaged,
    }
