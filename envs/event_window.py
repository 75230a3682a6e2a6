"""Sliding-window event counts: what an environment observes of an event stream.

Each environment step adds the events of one step; the window keeps the last ``window_s``
seconds (whole steps) and returns ON/OFF counts, optionally sum-pooled to a smaller image
(binning adds the events of ``f x f`` sensor pixels, as a binned readout would).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from evgrasp.envs.errors import SceneError
from evgrasp.perception.events import accel
from evgrasp.perception.events.signal_kernel import scatter_add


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

    The window keeps its sums at the pooled size only; each step's events are kept as flat
    indices (to be taken out again when the step leaves the window: channel-pixel indices
    scattered through the pooling table by a compiled loop where numba is installed, else
    bin indices), or as the step's counts per bin: a still step's binned counts, and where a
    step has more events than bins (a moving step at a binned size; numpy path: more than half
    the bins, where a ``bincount`` beats ``np.add.at``).

    Args:
        shape: Sensor shape (H, W).
        window_s: Window length in [s].
        factor: Sum-pooling factor of :meth:`counts` (1 = native resolution).
    """

    def __init__(self, shape: tuple[int, int], window_s: float, factor: int = 1) -> None:
        self.shape, self.window_s, self.factor = shape, float(window_s), int(factor)
        self._chunks: deque[tuple[float, np.ndarray, bool]] = deque()
        h, w = shape[0] // self.factor, shape[1] // self.factor
        self._pooled = (h, w)
        self._sum = np.zeros(2 * h * w, dtype=np.int32)  # int32: half the memory traffic
        self._lut: np.ndarray | None = None  # flat channel-pixel index -> flat bin index
        self._compiled = accel.available()  # numba: per-event scatter, no bincount of all bins

    def clear(self) -> None:
        self._chunks.clear()
        self._sum[:] = 0

    def add(self, events: np.ndarray, t_end: float) -> None:
        """Add the events of the step ending at ``t_end`` [s]; drop steps older than the window."""
        h, w = self.shape
        # Channel 0 = ON (p == 1), 1 = OFF, as EventEmulator.accumulate_static returns them.
        flat = (1 - events["p"].astype(np.int64)) * (h * w) + events["y"].astype(np.int64) * w
        flat += events["x"]
        self.add_flat(flat, t_end)

    def add_flat(self, flat: np.ndarray, t_end: float) -> None:
        """Add a step's events given as flat channel-pixel indices ``c * H * W + y * W + x``
        (``c`` = 0 ON, 1 OFF: :meth:`~evgrasp.perception.events.EventEmulator.step_pixels`).
        ``flat`` itself is not kept (a reused buffer may be passed)."""
        if self._compiled:
            flat = np.asarray(flat)
            if flat.size > self._sum.size:
                # More events than bins (a moving step binned 4x4: ~4 events a bin): the
                # step's counts (no larger than its indices), one scatter into a small array;
                # they leave the window in one subtraction instead of a second scatter.
                counts = np.zeros(self._sum.size, np.int32)
                scatter_add(counts, flat, 1, self._table())
                self._sum += counts
                self._push(t_end, counts, True)
                return
            # Kept as the step's flat indices; the pooling table is applied in the scatter.
            flat = flat.astype(np.int32)
            scatter_add(self._sum, flat, 1, self._table())
            self._push(t_end, flat, False)
            return
        bins = self._bins(np.asarray(flat, dtype=np.int64))
        if bins.size * 2 > self._sum.size:
            # Many events (a fast motion: ~10 per pixel and step): keep the step's counts,
            # smaller than its events and taken out in one pass.
            counts = np.bincount(bins, minlength=self._sum.size)
            self._sum += counts
            self._push(t_end, counts.astype(np.int32), True)
        else:
            _scatter(self._sum, bins, 1)
            self._push(t_end, bins.astype(np.int32), False)

    def _bins(self, flat: np.ndarray) -> np.ndarray:
        lut = self._table()
        return flat if lut is None else lut[flat]

    def _table(self) -> np.ndarray | None:
        """Flat channel-pixel index -> flat bin index (None at factor 1)."""
        if self.factor == 1:
            return None
        if self._lut is None:  # one gather per event instead of integer divisions
            h, w = self.shape
            f, (hb, wb) = self.factor, self._pooled
            y, x = np.divmod(np.arange(h * w), w)
            pix = (y // f) * wb + x // f
            self._lut = np.concatenate([pix, pix + hb * wb]).astype(np.int64)
        return self._lut

    def add_binned(self, counts: np.ndarray, t_end: float) -> None:
        """Add a step's ON / OFF counts already at the pooled size, shape (2, H / f, W / f)."""
        self._sum += counts.reshape(-1)
        self._push(t_end, counts.reshape(-1), True)

    def _push(self, t_end: float, data: np.ndarray, binned: bool) -> None:
        self._chunks.append((t_end, data, binned))
        # Keep the steps ending within (t_end - window, t_end]; the 1e-9 absorbs float sums.
        while self._chunks and self._chunks[0][0] <= t_end - self.window_s + 1e-9:
            _, old, was_binned = self._chunks.popleft()
            if was_binned:
                self._sum -= old
            elif self._compiled:
                scatter_add(self._sum, old, -1, self._table())
            else:
                _scatter(self._sum, old, -1)

    def counts(self) -> np.ndarray:
        """ON and OFF counts, shape (2, H / factor, W / factor), uint16 (saturating)."""
        top = np.iinfo(np.uint16).max
        # Fresh: observations are not shared. A plain cast where nothing saturates (a max and
        # a cast vectorise; the clipped cast does not: 0.08 against 0.33 ms at 640 x 480).
        if self._sum.max(initial=0) <= top:
            c = self._sum.astype(np.uint16)
        else:
            c = np.empty(self._sum.size, np.uint16)
            np.minimum(self._sum, top, out=c, casting="unsafe")
        return c.reshape(2, *self._pooled)


def _scatter(total: np.ndarray, idx: np.ndarray, sign: int) -> None:
    """``total[idx] += sign`` for every entry of ``idx`` (repeats count): ``np.add.at`` for a
    few events, ``np.bincount`` when there are many (one pass, no per-element dispatch)."""
    if idx.size == 0:
        return
    if idx.size * 8 < total.size:
        np.add.at(total, idx, sign)
    else:
        counts = np.bincount(idx, minlength=total.size)
        if sign > 0:
            total += counts
        else:
            total -= counts
