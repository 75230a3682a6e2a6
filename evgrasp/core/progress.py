"""A minimal progress bar on stderr (stdout stays clean for ``--json``)."""

from __future__ import annotations

import sys
import time


class Progress:
    """``with Progress(total, "emulate") as bar: bar.update(n)``; silent when ``enabled`` is False.

    On a terminal it redraws one line; otherwise it prints at most one line per 10 %.
    """

    def __init__(self, total: float, label: str, unit: str = "", enabled: bool = True) -> None:
        self.total = max(float(total), 1e-12)
        self.label = label
        self.unit = unit
        self.enabled = enabled
        self.done = 0.0
        self._tty = sys.stderr.isatty()
        self._last_decile = -1
        self._t0 = time.perf_counter()

    def __enter__(self) -> Progress:
        return self

    def update(self, amount: float) -> None:
        self.done = min(self.done + amount, self.total)
        if not self.enabled:
            return
        frac = self.done / self.total
        if self._tty:
            bar = "#" * int(30 * frac)
            sys.stderr.write(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%")
            sys.stderr.flush()
        elif int(frac * 10) > self._last_decile:
            self._last_decile = int(frac * 10)
            sys.stderr.write(f"{self.label}: {100 * frac:.0f}%\n")

    def __exit__(self, *exc) -> None:
        if self.enabled and self._tty:
            elapsed = time.perf_counter() - self._t0
            sys.stderr.write(f"\r{self.label} done in {elapsed:.1f} s{' ' * 30}\n")
            sys.stderr.flush()
