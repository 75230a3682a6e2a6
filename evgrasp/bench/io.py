"""``evgrasp bench io``: event-file decode throughput against every installed peer reader.

Per format (EVT 2.0, EVT 3.0; synthetic events written by
:func:`~evgrasp.perception.events.io.write_events`, and the real sample when present):

* ``stream``: events per second when iterating over chunks and dropping them (evgrasp
  :func:`iter_events`, faery's stream), what a pipeline over a large file does;
* ``full``: one array of all events (evgrasp :func:`read_events`, faery ``to_array()``,
  expelliarmus ``Wizard.read()``);
* ``mismatched``: events a peer decodes differently from evgrasp (same order compared);
* a large file (``--large-events``, default 1 G events) streamed in a child process, whose
  peak RSS is reported (bounded memory).

Best of ``--repeat`` runs, after one warm-up that fills the page cache. Ratios are measured
in the same run.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from evgrasp.core.files import log
from evgrasp.perception.events.io import iter_events, read_events, write_events
from evgrasp.perception.events.types import make_events

_WIDTH, _HEIGHT = 640, 480


def _best(fn: Callable[[], object], repeat: int) -> float:
    fn()  # warm-up: page cache, compiled kernels
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _synthetic(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return make_events(np.sort(rng.integers(0, 3 * n, n)), rng.integers(0, _WIDTH, n),
                       rng.integers(0, _HEIGHT, n), rng.integers(0, 2, n))  # fmt: skip


def _peers(fmt: str, path: Path) -> dict[str, dict[str, Callable[[], np.ndarray | int]]]:
    """Installed peer readers: name -> {"stream": fn -> count, "full": fn -> array}."""
    peers: dict = {}
    try:
        import faery

        def stream() -> int:
            s = faery.events_stream_from_file(path, dimensions_fallback=(_WIDTH, _HEIGHT))
            return sum(len(c) for c in s)

        def full() -> np.ndarray:
            s = faery.events_stream_from_file(path, dimensions_fallback=(_WIDTH, _HEIGHT))
            return s.to_array()

        peers["faery"] = {"stream": stream, "full": full}
    except ImportError:
        pass
    try:
        from expelliarmus import Wizard

        peers["expelliarmus"] = {"full": lambda: Wizard(encoding=fmt, fpath=str(path)).read()}
    except ImportError:
        pass
    return peers


def _mismatched(ours: np.ndarray, theirs: np.ndarray) -> int:
    """Events that differ in (t, x, y, p), compared in order; a length difference counts."""
    n = min(len(ours), len(theirs))
    diff = np.zeros(n, dtype=bool)
    for a, b in (("t", "t"), ("x", "x"), ("y", "y"), ("p", theirs.dtype.names[3])):
        diff |= ours[a][:n].astype(np.int64) != theirs[b][:n].astype(np.int64)
    return int(np.count_nonzero(diff)) + abs(len(ours) - len(theirs))


def _measure(name: str, fmt: str, path: Path, repeat: int) -> dict:
    ours, _ = read_events(path)
    n = len(ours)
    out: dict = {"events": n}
    out["evgrasp_stream_mev_s"] = n / _best(lambda: sum(map(len, iter_events(path))), repeat) / 1e6
    out["evgrasp_full_mev_s"] = n / _best(lambda: read_events(path), repeat) / 1e6
    for peer, fns in _peers(fmt, path).items():
        for mode, fn in fns.items():
            out[f"{peer}_{mode}_mev_s"] = n / _best(fn, repeat) / 1e6
            ours_rate = out[f"evgrasp_{mode}_mev_s"]
            out[f"ratio_{mode}_vs_{peer}"] = ours_rate / out[f"{peer}_{mode}_mev_s"]
        out[f"{peer}_mismatched_events"] = _mismatched(ours, fns["full"]())
    log("bench io: " + name + ": " + ", ".join(
        f"{k} {v:.1f}" for k, v in out.items() if k.endswith("mev_s")))  # fmt: skip
    return out


def _write_large(path: Path, fmt: str, n_events: int, block: int = 4_000_000) -> None:
    """A file of ``n_events`` synthetic events, written as a stream of blocks."""

    def blocks():
        done, k = 0, 0
        base = _synthetic(block, seed=1)
        span = int(base["t"][-1]) + 1
        while done < n_events:
            ev = base[: min(block, n_events - done)].copy()
            ev["t"] += k * span
            yield ev
            done, k = done + len(ev), k + 1

    write_events(path, blocks(), _WIDTH, _HEIGHT, format=fmt)


def _stream_rss(path: Path) -> tuple[int, float, float]:
    """(events, wall [s], peak RSS [MB]) of streaming ``path`` in a fresh interpreter.

    The peak is the child's own ``VmHWM`` (``ru_maxrss`` would include the parent's pages
    copied at fork)."""
    code = (
        "import sys; from evgrasp.perception.events.io import iter_events\n"
        "n = sum(len(c) for c in iter_events(sys.argv[1]))\n"
        "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')]\n"
        "print(n, int(hwm[0].split()[1]) if hwm else -1)"
    )
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode:
        raise RuntimeError(f"streaming {path} failed: {done.stderr.strip()[-300:]}")
    n, hwm_kb = (int(v) for v in done.stdout.split())
    return n, wall, hwm_kb / 1024


def bench_io(args: argparse.Namespace) -> dict:
    """The numbers described in the module docstring, as one dict."""
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        ev = _synthetic(args.io_events)
        files = {}
        for fmt in ("evt2", "evt3"):
            files[fmt] = write_events(Path(tmp) / f"{fmt}.raw", ev, _WIDTH, _HEIGHT, format=fmt)
        del ev
        for fmt, path in files.items():
            out[f"synthetic_{fmt}"] = _measure(f"synthetic {fmt}", fmt, path, args.repeat)
            path.unlink()
        sample = Path(args.sample)
        if sample.exists():
            out["sample_evt2"] = _measure("sample evt2", "evt2", sample, args.repeat)
        if args.large_events > 0:
            for fmt in ("evt2", "evt3"):
                path = Path(tmp) / f"large_{fmt}.raw"
                t0 = time.perf_counter()
                _write_large(path, fmt, args.large_events)
                written = time.perf_counter() - t0
                n, wall, rss = _stream_rss(path)
                out[f"large_{fmt}"] = {
                    "events": n, "file_mb": path.stat().st_size / 2**20, "write_s": written,
                    "stream_s": wall, "stream_mev_s": n / wall / 1e6, "peak_rss_mb": rss,
                }  # fmt: skip
                log(f"bench io: large {fmt}: {n} events streamed in {wall:.1f} s, "
                    f"peak RSS {rss:.0f} MB")  # fmt: skip
                path.unlink()
    return out
