"""Reading a dataset: ``evgrasp.datasets.open(DIR)``, lazily, one shard file open at a time."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from evgrasp.core.errors import UsageError
from evgrasp.datasets.shards import read_manifest, shard_name


class Dataset:
    """The complete samples of a dataset folder, by index (a ``Sequence`` of dicts).

    ``ds[i]`` is a dict with ``events`` (structured array, t in [us]), ``depth`` (H, W) [m],
    ``mask`` (480, 640) uint8, ``rgb`` (H, W, 3) when the dataset has it, and ``labels`` (dict);
    it reads only sample ``i`` from its shard. Iteration goes shard by shard. Indices of
    shards not yet generated raise ``IndexError`` naming the missing shard.
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        manifest = read_manifest(self.folder)
        if manifest is None:
            raise UsageError(f"{self.folder}: no dataset here (no manifest.json)")
        self.manifest = manifest
        self.spec = manifest["spec"]
        self._open: tuple[int, object] | None = None

    def __len__(self) -> int:
        return int(self.spec["samples"])

    @property
    def complete(self) -> bool:
        n_shards = -(-len(self) // self.spec["shard_size"])
        return all(str(j) in self.manifest["shards"] for j in range(n_shards))

    def __getitem__(self, i: int) -> dict:
        if not -len(self) <= i < len(self):
            raise IndexError(f"sample {i} of a dataset of {len(self)}")
        i %= len(self)
        j = i // self.spec["shard_size"]
        if str(j) not in self.manifest["shards"]:
            raise IndexError(f"sample {i} is in shard {j}, not generated yet")
        g = self._shard(j)[f"sample_{i:07d}"]
        out = {k: np.asarray(g[k]) for k in g}
        out["labels"] = json.loads(g.attrs["labels"])
        return out

    def __iter__(self) -> Iterator[dict]:
        for i in range(len(self)):
            yield self[i]

    def _shard(self, j: int):
        import h5py

        if self._open is None or self._open[0] != j:
            self.close()
            self._open = (j, h5py.File(self.folder / shard_name(j), "r"))
        return self._open[1]

    def close(self) -> None:
        if self._open is not None:
            self._open[1].close()
            self._open = None

    def __enter__(self) -> Dataset:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def info(folder: str | Path) -> dict:
    """Summary of a dataset folder: spec, versions, shards complete, events, bytes."""
    ds = Dataset(folder)
    shards = ds.manifest["shards"].values()
    n_shards = -(-len(ds) // ds.spec["shard_size"])
    return {
        "out": str(ds.folder),
        "schema": ds.manifest["schema"],
        **ds.spec,
        "shards": n_shards,
        "shards_complete": len(ds.manifest["shards"]),
        "samples_complete": sum(e["count"] for e in shards),
        "events": sum(e["events"] for e in shards),
        "bytes": sum(e["bytes"] for e in shards),
        "versions": ds.manifest["versions"],
    }
