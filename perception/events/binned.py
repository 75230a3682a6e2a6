"""Binned counts of a still scene, step by step, without per-pixel events.

For binned outputs (an environment's pooled event image) a still scene need not be emulated
pixel by pixel. Each pixel's events split, by renewal theory (:func:`~.pixel.
expected_static_rates`), into noise events (memoryless: a bin's noise counts are Poisson at
the sum of its pixels' rates) and leak events, which are nearly periodic: a pixel fires every
``1 / leak_eff`` seconds from a random phase. Drawing leak events as Poisson too would make a
bin's counts over a window about twice as variable as the emulator's (the leak-dominated
pixels fire like clockwork), so each pixel keeps its next leak time and the bins add up the
pixels whose time has come.
"""

from __future__ import annotations

import numpy as np

from evgrasp.perception.events.pixel import SensorInstance, static_event_split


class BinnedStill:
    """ON / OFF counts per ``factor`` x ``factor`` bin of a still scene, per time step.

    ``rates``: the mean ON / OFF rates [Hz] per bin (noise plus leak), shape (2, H / f, W / f).

    Args:
        lam: Photocurrent [e-/s], shape (H, W).
        sensor: The sensor instance (mismatch, hot pixels).
        pixel: Its pixel parameters (the renewal split needs them).
        factor: Bin size [px]; H and W must be multiples of it.
        t0: Start time [s].
        rng: Noise source (next-leak phases and Poisson draws).
    """

    def __init__(self, lam: np.ndarray, sensor: SensorInstance, pixel, factor: int,
                 t0: float, rng: np.random.Generator) -> None:  # fmt: skip
        lam = lam.astype(np.float64)
        h, w = lam.shape
        f = int(factor)
        self.factor, self.rng, self.t = f, rng, float(t0)
        self.shape = (h // f, w // f)
        noise_on, noise_off, leak = static_event_split(lam, sensor, pixel)
        bins = lambda a: a.reshape(h // f, f, w // f, f).sum(axis=(1, 3))  # noqa: E731
        self.noise = np.stack([bins(noise_on), bins(noise_off)])  # [Hz] per bin
        self.rates = self.noise + np.stack([bins(leak), np.zeros(self.shape)])
        flat = leak.ravel()
        self._idx = np.flatnonzero(flat > 0)
        self._period = 1.0 / flat[self._idx]
        # Steady state: each leak clock at a uniformly random phase of its period.
        self._next = self.t + rng.random(self._idx.size) * self._period
        ys, xs = np.divmod(self._idx, w)
        self._bin = (ys // f) * (w // f) + xs // f

    def step(self, t_end: float) -> np.ndarray:
        """Counts of (now, ``t_end``], shape (2, H / f, W / f), int64."""
        dt = max(float(t_end) - self.t, 0.0)
        out = self.rng.poisson(self.noise * dt).astype(np.int64)
        due = np.flatnonzero(self._next <= t_end)
        if due.size:
            k = np.floor((t_end - self._next[due]) / self._period[due]).astype(np.int64) + 1
            self._next[due] += k * self._period[due]
            n_bins = self.shape[0] * self.shape[1]
            out[0] += (
                np.bincount(self._bin[due], weights=k, minlength=n_bins)
                .astype(np.int64)
                .reshape(self.shape)
            )
        self.t = float(t_end)
        return out
