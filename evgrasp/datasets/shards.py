"""Dataset shards (HDF5) and the manifest that says which are complete.

A dataset folder holds ``manifest.json`` and ``shard_NNNNN.h5``. Shard ``j`` holds samples
``[j K, (j + 1) K)`` (``K`` = shard size), each a group ``sample_IIIIIII`` with datasets
``events`` (compound, :data:`~evgrasp.perception.events.EVENT_DTYPE`), ``depth`` (float32 [m]),
``mask`` (uint8) and optionally ``rgb`` (uint8), chunked and gzip-compressed, and an attribute
``labels`` (JSON). A shard is written to a temporary file and renamed when complete; only the
parent process writes the manifest, after a shard's file is in place, with its SHA-256. A shard
is complete iff the manifest lists it and its file exists: an interrupted run leaves at most a
temporary file, which the next run removes and redoes.

HDF5 files are written without timestamps (``track_times=False``), so the same samples give
the same bytes.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from evgrasp.core.errors import UsageError
from evgrasp.core.files import atomic_path
from evgrasp.datasets.errors import DatasetError
from evgrasp.datasets.sample import SampleConfig, SampleMaker

SCHEMA = "evgrasp-dataset-1"
MANIFEST = "manifest.json"


@dataclass(frozen=True)
class DatasetSpec:
    """Everything that fixes a dataset's content (two runs with equal specs make equal data)."""

    samples: int
    shard_size: int
    sample: SampleConfig

    @property
    def shards(self) -> int:
        return -(-self.samples // self.shard_size)

    def shard_range(self, j: int) -> range:
        return range(j * self.shard_size, min((j + 1) * self.shard_size, self.samples))

    def as_json(self) -> dict:
        sample = asdict(self.sample)
        if sample.get("object") == "cube":  # as before objects existed: old manifests resume
            sample.pop("object")
        return {"samples": self.samples, "shard_size": self.shard_size, **sample}


def shard_name(j: int) -> str:
    return f"shard_{j:05d}.h5"


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def versions() -> dict[str, str]:
    import h5py
    import mujoco

    from evgrasp import __version__

    return {
        "evgrasp": __version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "h5py": h5py.__version__,
    }


# -- manifest --------------------------------------------------------------------------
def read_manifest(folder: Path) -> dict | None:
    path = folder / MANIFEST
    if not path.exists():
        return None
    try:
        manifest = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise UsageError(f"{path}: not a readable dataset manifest ({exc})") from None
    if manifest.get("schema") != SCHEMA:
        raise UsageError(f"{path}: schema {manifest.get('schema')!r}, expected {SCHEMA!r}")
    return manifest


def open_for_writing(folder: Path, spec: DatasetSpec) -> dict:
    """The manifest of ``folder`` for ``spec``: new, or the existing one if it describes the
    same dataset (then its complete shards are kept); anything else there is refused."""
    folder.mkdir(parents=True, exist_ok=True)
    manifest = read_manifest(folder)
    if manifest is None:
        foreign = [p.name for p in folder.iterdir() if not p.name.startswith(".")]
        if foreign:
            raise UsageError(
                f"{folder} is not empty and holds no evgrasp dataset "
                f"({', '.join(sorted(foreign)[:3])}, ...): choose another --out"
            )
        manifest = {
            "schema": SCHEMA,
            "spec": spec.as_json(),
            "sample_rng": "numpy.random.default_rng([seed, index]) for sample index",
            "versions": versions(),
            "shards": {},
        }
        write_manifest(folder, manifest)
        return manifest
    if manifest["spec"] != spec.as_json():
        diff = {
            k: (manifest["spec"].get(k), v)
            for k, v in spec.as_json().items()
            if manifest["spec"].get(k) != v
        }
        raise UsageError(
            f"{folder} holds another dataset (differs in {diff}): never mixed; choose another --out"
        )
    for tmp in folder.glob(".shard_*"):  # left by an interrupted run
        tmp.unlink(missing_ok=True)
    return manifest


def write_manifest(folder: Path, manifest: dict) -> None:
    with atomic_path(folder / MANIFEST) as tmp:
        tmp.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")


def complete_shards(folder: Path, manifest: dict) -> set[int]:
    return {int(j) for j in manifest["shards"] if (folder / shard_name(int(j))).exists()}


# -- shards ----------------------------------------------------------------------------
_MAKERS: dict[tuple, SampleMaker] = {}


def make_shard(folder: str, spec: DatasetSpec, j: int) -> dict:
    """Write shard ``j`` of ``spec`` into ``folder`` (atomically); returns its manifest entry.
    The same function runs in local worker processes and in Ray tasks."""
    import h5py

    key = tuple(asdict(spec.sample).items())
    maker = _MAKERS.get(key) or _MAKERS.setdefault(key, SampleMaker(spec.sample))
    final = Path(folder) / shard_name(j)
    # The shard is built in memory, then written with one plain write: a full or failing disk
    # is then a clean OSError here (HDF5's own buffered writes fail in destructors instead).
    buffer = io.BytesIO()
    events = 0
    with h5py.File(buffer, "w", track_order=False) as f:
        for i in spec.shard_range(j):
            s = maker.make(i)
            g = f.create_group(f"sample_{i:07d}", track_order=False)
            _dataset(g, "events", s.events)
            _dataset(g, "depth", s.depth)
            _dataset(g, "mask", s.mask)
            if s.rgb is not None:
                _dataset(g, "rgb", s.rgb)
            g.attrs["labels"] = json.dumps(s.labels, sort_keys=True)
            events += len(s.events)
    data = buffer.getbuffer()
    fd, tmp_name = tempfile.mkstemp(prefix=".shard_", suffix=".h5", dir=folder)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as out:
            out.write(data)
            out.flush()
            os.fsync(out.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, final)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise DatasetError(f"cannot write shard {j} in {folder}: {exc.strerror or exc}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    digest = hashlib.sha256(data).hexdigest()
    r = spec.shard_range(j)
    return {
        "shard": j,
        "first": r.start,
        "count": len(r),
        "events": events,
        "bytes": len(data),
        "sha256": digest,
    }


def _dataset(group, name: str, array: np.ndarray) -> None:
    chunks = True if array.size else None
    group.create_dataset(
        name,
        data=array,
        chunks=chunks,
        compression="gzip" if array.size else None,
        compression_opts=4 if array.size else None,
        shuffle=bool(array.size),
        track_times=False,
    )
