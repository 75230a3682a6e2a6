"""MJCF assets shipped with evgrasp (package data). Use :func:`asset_path` to locate them."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def asset_path(*parts: str) -> Path:
    """Absolute path of a file under ``assets/``, e.g. ``asset_path("ur5e", "scene.xml")``.

    Resolved from the installed package (wheel or editable), never from the working directory.
    """
    path = Path(str(resources.files(__name__).joinpath(*parts)))
    if not path.exists():
        raise FileNotFoundError(f"evgrasp asset not found: {'/'.join(parts)} (looked in {path})")
    return path
