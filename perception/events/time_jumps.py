"""Which time steps of a stream are plausible, shared by the RAW and DAT decoders.

Event streams carry time in a counter that wraps (EVT 2.0: 34 bits of us, EVT 3.0: 24 bits, DAT:
32 bits). A decoder that takes every large fall-back for a wrap turns one damaged word (a bit
flip that makes an ADDR_Y word a TIME_HIGH, or a bad DAT record) into a shift of every later
event by a whole counter range (16.8 s for EVT 3.0, 71.6 min for DAT), silently. Here a
fall-back counts as a wrap only when the unwrapped step is small (the counter really went from
near its top to near zero), and any other step larger than :data:`MAX_STEP_US`, forward or
back, is a *time jump*: kept as it is in the file, counted, and reported by the reader with
the byte offset of the first one (an error with ``strict``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_STEP_US = 1 << 22
"""Largest plausible step between consecutive time words (about 4.2 s): sensors emit time words
continuously (EVT 2.0 / 3.0) or noise events at kHz rates (DAT), so a longer silence means
damage."""


@dataclass
class JumpLog:
    """Time jumps a decoder found: how many, and the index of the first (word or record)."""

    count: int = 0
    first_index: int = -1
    first_step_us: int = 0

    def add(self, indices: np.ndarray, steps_us: np.ndarray, base_index: int) -> None:
        """Record jumps at ``indices`` (within a block starting at ``base_index``)."""
        if not indices.size:
            return
        if self.first_index < 0:
            self.first_index = base_index + int(indices[0])
            self.first_step_us = int(steps_us[0])
        self.count += int(indices.size)

    def merge(self, count: int, first_index: int, first_step_us: int) -> None:
        """Add ``count`` jumps found elsewhere (a compiled kernel, a second half-block) whose
        first is at ``first_index`` (absolute) with step ``first_step_us``."""
        if count <= 0:
            return
        if self.first_index < 0:
            self.first_index, self.first_step_us = int(first_index), int(first_step_us)
        self.count += int(count)


def unwrap(
    values: np.ndarray, prev: int, seen: bool, period: int, max_step: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unwrap a wrapping counter with plausibility.

    Args:
        values: Raw counter values in [0, period), int64, in stream order.
        prev: The previous value, already unwrapped (ignored when not ``seen``).
        seen: Whether a value came before this block.
        period: Counter range.
        max_step: Largest plausible step, in counter units.

    Returns:
        (unwrapped values, indices of implausible steps, their steps in counter units).
    """
    if not values.size:
        return values, np.zeros(0, np.int64), np.zeros(0, np.int64)
    before = np.concatenate(([prev % period], values[:-1]))
    step = values - before
    wrap = (step < -(period // 2)) & (step + period <= max_step)
    if not seen:
        wrap[0] = False  # the first value of a stream is the start, not a step
    full = (prev // period) * period + values + np.cumsum(wrap) * period
    steps = np.diff(full, prepend=prev)
    bad = np.abs(steps) > max_step
    if not seen:
        bad[0] = False
    idx = np.flatnonzero(bad)
    return full, idx, steps[idx]


def time_words(
    high: np.ndarray, prev: int | None, max_step: int, force_first: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The time words a writer puts before each event so that no step exceeds ``max_step``.

    Args:
        high: The events' time-word values (unwrapped counter, sorted), int64, shape (N,).
        prev: The value already written (None at a stream's start: the first word sets the
            time, whatever its value).
        max_step: Largest step between consecutive time words, in counter units.
        force_first: Give the first event a word even when its value did not change.

    Returns:
        (words per event (N,), owning event of each word, its index within the owner's words,
        its value): the owner's last word carries the owner's own value; those before it
        step evenly from the previous value.
    """
    n = high.size
    start = high[0] if (prev is None and n) else (prev or 0)
    before = np.concatenate(([start], high[:-1])) if n else high
    dh = high - before
    n_words = np.where(dh > 0, -(-dh // max_step), 0)
    if n and (prev is None or force_first):
        n_words[0] = max(1, int(n_words[0]))
    owner = np.repeat(np.arange(n), n_words)
    k = np.arange(owner.size) - np.repeat(np.cumsum(n_words) - n_words, n_words)
    steps = n_words[owner]
    value = np.where(
        k == steps - 1,
        high[owner],
        before[owner] + (k + 1) * (high[owner] - before[owner]) // np.maximum(steps, 1),
    )
    return n_words, owner, k, value
