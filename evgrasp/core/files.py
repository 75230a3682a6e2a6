"""Small file helpers shared by the CLI and the subpackages: atomic writes and JSON output."""

from __future__ import annotations

import contextlib
import json
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block succeeds.

    Nothing is left behind on failure, and readers never see a half-written file.
    """
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{final.name}.", suffix=suffix or final.suffix, dir=final.parent
    )
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600 files; give the result the usual permissions (0666 & ~umask).
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, 0o666 & ~umask)
        os.replace(tmp_path, final)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def write_png(path: str | os.PathLike, image: np.ndarray) -> Path:
    """Write an RGB (H, W, 3) or gray (H, W) uint8 image as PNG, atomically."""
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"image must be uint8, got {img.dtype}")
    if img.ndim == 3:
        img = img[..., ::-1]  # OpenCV writes BGR
    with atomic_path(path, ".png") as tmp:
        if not cv2.imwrite(str(tmp), img):
            raise OSError(f"could not write PNG {path}")
    return Path(path)


def to_json(obj, **kw) -> str:
    """``json.dumps`` that understands numpy scalars and arrays and paths."""
    return json.dumps(obj, default=_default, **kw)


def _default(obj):
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def print_json(obj: dict) -> None:
    """Print one JSON object on one line to stdout (the CLI's ``--json`` contract)."""
    sys.stdout.write(json.dumps(obj, default=_default) + "\n")
    sys.stdout.flush()


def log(message: str) -> None:
    """Progress and log lines go to stderr, never stdout."""
    sys.stderr.write(message + "\n")
    sys.stderr.flush()
