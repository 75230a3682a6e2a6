"""Sliding-window event counts: what an environment observes of an event stream.

Each environment step adds the events of one step; the window keeps the last ``window_s``
seconds (whole steps) and returns ON/OFF counts, optionally sum-pooled to a smaller image
(binning adds the events of ``f x f`` sensor pixels, as a binned readout would).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from evgrasp.envs.errors import SceneError


def pool_factor(native: tuple[int, int], size: tuple[int, int]) -> int:
    """Integer binning factor from ``native`` to ``size``, both (W, H). Raises SceneError."""
    (wn, hn), (w, h) = native, size
    if w <= 0 or h <= 0 or wn % w or hn % h or wn // w != hn // h:
        raise SceneError(
            f"event_size={tuple(size)} must divide the sensor's {wn}x{hn} by one integer factor "
            f"(e.g. {(wn // 4, hn // 4)})"
        )
    return wn // w


class EventWindow:
    """ON/OFF counts over the last ``window_s`` seconds of added event chunks.

    Args:
        shape: Sensor shape (H, W).
        window_s: Window length in [s].
        factor: Sum-pooling factor of :meth:`counts` (1 = native resolution).
    """

    def __init__(self, shape: tuple[int, int], window_s: float, factor: int = 1) -> None:
        self.shape, self.window_s, self.factor = shape, float(window_s), int(factor)
        self._chunks: deque[tuple[float, np.ndarray, bool]] = deque()
        self._sum = np.zeros(2 * shape[0] * shape[1], dtype=np.int64)
        h, w = shape[0] // self.factor, shape[1] // self.factor
        self._binned = np.zeros((2, h, w), dtype=np.int64)
        self._native_events = 0  # events held at native resolution (0: skip pooling them)

    def clear(self) -> None:
        self._chunks.clear()
        self._sum[:] = 0
        self._binned[:] = 0
        self._native_events = 0

    def add(self, events: np.ndarray, t_end: float) -> None:
        """Add the events of the step ending at ``t_end`` [s]; drop steps older than the window."""
        h, w = self.shape
        # Channel 0 = ON (p == 1), 1 = OFF, as EventEmulator.accumulate_static returns them.
        flat = (1 - events["p"].astype(np.int64)) * (h * w) + events["y"].astype(np.int64) * w
        flat += events["x"]
        np.add.at(self._sum, flat, 1)
        self._native_events += flat.size
        self._push(t_end, flat, False)

    def add_binned(self, counts: np.ndarray, t_end: float) -> None:
        """Add a step's ON / OFF counts already at the pooled size, shape (2, H / f, W / f)."""
        self._binned += counts
        self._push(t_end, counts, True)

    def _push(self, t_end: float, data: np.ndarray, binned: bool) -> None:
        self._chunks.append((t_end, data, binned))
        # Keep the steps ending within (t_end - window, t_end]; the 1e-9 absorbs float sums.
        while self._chunks and self._chunks[0][0] <= t_end - self.window_s + 1e-9:
            _, old, was_binned = self._chunks.popleft()
            if was_binned:
                self._binned -= old
            else:
                np.subtract.at(self._sum, old, 1)
                self._native_events -= old.size

    def counts(self) -> np.ndarray:
        """ON and OFF counts, shape (2, H / factor, W / factor), uint16 (saturating)."""
        h, w = self.shape
        if self._native_events == 0:  # only binned steps in the window (a still arm)
            c = self._binned
        else:
            c = self._sum.reshape(2, h, w)
            if self.factor > 1:
                f = self.factor
                c = c.reshape(2, h // f, f, w // f, f).sum(axis=(2, 4))
            c = c + self._binned
        return np.minimum(c, np.iinfo(np.uint16).max).astype(np.uint16)
