"""Argument types of the command line: counts, durations and windows checked at parse time.

Each is an ``argparse`` ``type=``: a bad value is refused by the parser (exit 2, one line
naming the option and the value) before anything runs or is written.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def count(minimum: int = 1) -> Callable[[str], int]:
    """A whole number >= ``minimum`` (trials, episodes, samples, workers, sizes)."""

    def parse(text: str) -> int:
        value = _integer(text)
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    parse.__name__ = f"count>={minimum}"
    return parse


def positive(text: str) -> float:
    """A finite number > 0 (durations in [s], lengths in [m], illuminances in [lux])."""
    value = _number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def non_negative(text: str) -> float:
    """A finite number >= 0."""
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def time_us(text: str) -> int:
    """A time in [us], a whole number >= 0."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 [us], got {value}")
    return value


def seed(text: str) -> int:
    """A random seed, 0..2**32-1."""
    value = _integer(text)
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"seed must be in 0..2**32-1, got {value}")
    return value


def positive_list(text: str) -> list[float]:
    """Comma-separated numbers > 0 (``--durations 0.5,2,10``, ``--lux 30,300``)."""
    parts = [p for p in text.split(",") if p.strip()]
    if not parts:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}")
    return [positive(p.strip()) for p in parts]


def window(text: str) -> tuple[float, float]:
    """``T0:T1`` in [s] with ``0 <= T0 < T1``."""
    parts = text.split(":")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected T0:T1 in seconds, got {text!r}")
    a, b = (_number(p) for p in parts)
    if not 0 <= a < b:
        raise argparse.ArgumentTypeError(f"needs 0 <= T0 < T1, got {text!r}")
    return a, b


WINDOW_OPTIONS = frozenset({"--window"})
"""Options whose value may start with '-' (``--window -1:1``): argparse would read that as an
option, so :func:`join_dash_values` passes it as ``--window=-1:1``."""


def join_dash_values(argv: list[str]) -> list[str]:
    """``[..., "--window", "-1:1", ...]`` -> ``[..., "--window=-1:1", ...]``, so that the type
    sees the value (and refuses it with its own message) instead of argparse's "expected one
    argument"."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if tok in WINDOW_OPTIONS and nxt is not None and nxt.startswith("-") and ":" in nxt:
            out.append(f"{tok}={nxt}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out
