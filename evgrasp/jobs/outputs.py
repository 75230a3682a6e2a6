"""Outputs never replace inputs: the check every command runs before it writes anything."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from evgrasp.core.errors import UsageError


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Whether two paths name one file (existing: by inode, so links count; else by name)."""
    pa, pb = Path(a), Path(b)
    if pa.exists() and pb.exists():
        return pa.samefile(pb)
    return pa.resolve() == pb.resolve()


def refuse_overwrite(
    outputs: Iterable[str | os.PathLike | None], inputs: Iterable[str | os.PathLike | None]
) -> None:
    """Raise :class:`UsageError` naming both if an output path is one of the inputs."""
    ins = [i for i in inputs if i]
    for o in outputs:
        if not o:
            continue
        for i in ins:
            if same_file(o, i):
                raise UsageError(f"output {o} would overwrite the input {i}")
