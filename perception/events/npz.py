"""evgrasp's NPZ event files: arrays ``t`` (int64 us), ``x``, ``y`` (uint16), ``p`` (uint8) and
scalars ``width``, ``height``. Written by streaming, so files larger than memory are fine."""

from __future__ import annotations

import os
import struct
import tempfile
import zipfile
import zlib
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from evgrasp.core.files import atomic_path
from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.types import EVENT_DTYPE, events_from_columns

COLUMNS = ("t", "x", "y", "p")


def write_npz_stream(
    path: str | os.PathLike, chunks: Iterable[np.ndarray], width: int, height: int
) -> int:
    """Write event chunks (each sorted, in time order) to ``path``. Returns the event count.

    Columns are spooled to temporary files, then stored uncompressed in the archive, so peak
    memory is one chunk. The file appears only when complete.
    """
    with tempfile.TemporaryDirectory(
        dir=Path(path).parent if Path(path).parent.exists() else None
    ) as tmp:
        spools = {c: open(Path(tmp) / c, "wb") for c in COLUMNS}  # noqa: SIM115
        n, last_t = 0, None
        try:
            for ev in chunks:
                if ev.dtype != EVENT_DTYPE:
                    raise EventError(f"events must have dtype {EVENT_DTYPE}, got {ev.dtype}")
                if len(ev) == 0:
                    continue
                if last_t is not None and ev["t"][0] < last_t:
                    raise EventError("event chunks are not in time order")
                last_t = int(ev["t"][-1])
                for c in COLUMNS:
                    spools[c].write(np.ascontiguousarray(ev[c]).tobytes())
                n += len(ev)
        finally:
            for f in spools.values():
                f.close()
        with atomic_path(path, ".npz") as out, zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as zf:
            for c in COLUMNS:
                dtype = EVENT_DTYPE[c]
                with zf.open(f"{c}.npy", "w", force_zip64=True) as fh:
                    header = {
                        "descr": np.lib.format.dtype_to_descr(dtype),
                        "fortran_order": False,
                        "shape": (n,),
                    }
                    np.lib.format.write_array_header_1_0(fh, header)
                    with open(Path(tmp) / c, "rb") as src:
                        while block := src.read(1 << 24):
                            fh.write(block)
            for name, value in (("width", width), ("height", height)):
                with zf.open(f"{name}.npy", "w") as fh:
                    np.lib.format.write_array(fh, np.array(value, dtype=np.int64))
    return n


def read_npz(path: str | os.PathLike) -> tuple[np.ndarray, int, int]:
    """Read an evgrasp NPZ: (events, width, height). Columns are validated
    (:func:`~evgrasp.perception.events.types.events_from_columns`); nothing is unpickled."""
    if not zipfile.is_zipfile(path):
        raise EventError(f"{path}: not an NPZ file (no zip archive)")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [c for c in (*COLUMNS, "width", "height") if c not in z.files]
            if missing:
                raise EventError(f"{path}: not an evgrasp event NPZ (missing {', '.join(missing)})")
            ev = events_from_columns(str(path), {c: z[c] for c in COLUMNS})
            size = [z[k] for k in ("width", "height")]
            if any(v.shape != () or v.dtype.kind not in "iu" for v in size):
                raise EventError(f"{path}: width and height must be integer scalars")
            return ev, int(size[0]), int(size[1])
    except EventError:
        raise
    except ValueError as exc:
        if "pickle" in str(exc):  # object arrays: refused, and no hint to unpickle them
            raise EventError(f"{path}: holds object arrays, not event columns") from None
        raise EventError(f"{path}: not a readable NPZ file ({exc})") from None
    except (
        zipfile.BadZipFile,
        NotImplementedError,  # zipfile: damaged version / compression fields
        OSError,
        EOFError,
        KeyError,
        OverflowError,
        struct.error,
        zlib.error,
    ) as exc:
        raise EventError(f"{path}: not a readable NPZ file ({exc})") from None
