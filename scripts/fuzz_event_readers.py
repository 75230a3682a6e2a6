"""Fuzz evgrasp's event readers with damaged files of every format, and count the outcomes.

Each case writes a valid recording (400 events), damages it (bit flips, byte overwrites, cuts,
insertions, deletions; half of the cases aim at the first 128 bytes, where headers live), reads
it with a 10 s alarm, and sorts the outcome into: clean read, read with a warning, EventError,
any other exception (a bug), hang, crash (the worker process died), and *silent shift* (read
without a warning, but its time span grew by more than the damage can explain). Seeded:
case i of format f depends only on (seed, f, i).

    python scripts/fuzz_event_readers.py --files 10000 --seed 0
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import signal
import sys
import tempfile
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

FORMATS = {
    "evt2": ".raw",
    "evt3": ".raw",
    "dat": ".dat",
    "npz": ".npz",
    "hdf5": ".h5",
    "aedat4": ".aedat4",
    "rosbag1": ".bag",
    "mcap": "",
    "sqlite3": "",
}
"""Case name -> file suffix; ``rosbag1`` / ``mcap`` / ``sqlite3`` are ROS bags (ROS 2 ones are
folders: their storage file is damaged)."""


def _write(path: Path, ev, case: str) -> Path:
    """A valid recording of ``case``; returns the file to damage."""
    from evgrasp.perception.events.io import write_events

    if case in ("rosbag1", "mcap", "sqlite3"):
        write_events(path, ev, 640, 480, format="rosbag",
                     storage="sqlite3" if case == "sqlite3" else "mcap")  # fmt: skip
        return path if path.is_file() else next(f for f in path.iterdir() if f.suffix != ".yaml")
    return write_events(path, ev, 640, 480, format=case)


def damage(raw: bytearray, rng: np.random.Generator) -> tuple[bytearray, int]:
    n = int(rng.integers(1, 5))
    for _ in range(n):
        if not raw:
            break
        head = rng.random() < 0.5
        i = int(rng.integers(0, min(len(raw), 128) if head else len(raw)))
        kind = rng.integers(0, 5)
        if kind == 0:
            raw[i] ^= 1 << int(rng.integers(0, 8))
        elif kind == 1:
            raw[i] = int(rng.integers(0, 256))
        elif kind == 2:
            del raw[i:]
        elif kind == 3:
            raw[i:i] = bytes(rng.integers(0, 256, int(rng.integers(1, 9)), dtype=np.uint8))
        else:
            del raw[i : i + int(rng.integers(1, 9))]
    return raw or bytearray(b"%"), n


def _alarm(*_):
    raise TimeoutError


def run_format(args: tuple[str, int, int, str]) -> dict:
    import shutil

    from evgrasp.perception.events import EventError
    from evgrasp.perception.events.io import EventFileWarning, read_events
    from evgrasp.perception.events.time_jumps import MAX_STEP_US
    from evgrasp.perception.events.types import make_events

    fmt, files, seed, folder = args
    signal.signal(signal.SIGALRM, _alarm)
    counts: Counter[str] = Counter()
    generic: Counter[str] = Counter()
    examples: dict[str, list[int]] = {}
    slowest = 0.0
    fmt_index = list(FORMATS).index(fmt)
    for i in range(files):
        rng = np.random.default_rng([seed, fmt_index, i])
        t = np.sort(rng.integers(1_000_000, 3_000_000, 400))
        ev = make_events(t, rng.integers(0, 640, 400), rng.integers(0, 480, 400),
                         rng.integers(0, 2, 400))  # fmt: skip
        path = Path(folder) / f"case_{fmt}{FORMATS[fmt]}"
        shutil.rmtree(path, ignore_errors=True)
        target = _write(path, ev, fmt)
        raw, n_damage = damage(bytearray(target.read_bytes()), rng)
        target.write_bytes(bytes(raw))
        t0 = time.perf_counter()
        signal.alarm(10)
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", EventFileWarning)
                back, _ = read_events(path)
            warned = any(issubclass(w.category, EventFileWarning) for w in caught)
            if warned:
                counts["warning"] += 1
            elif fmt in ("evt2", "evt3", "dat") and len(back):
                step = MAX_STEP_US if fmt != "dat" else 1 << 28
                allowed = n_damage * step + 4096
                # The span, not the origin: a damaged first time word moves the origin
                # undetectably, but a false wrap or jump stretches the span.
                ok = int(back["t"][-1] - back["t"][0]) <= int(t[-1] - t[0]) + allowed
                counts["clean" if ok else "silent_shift"] += 1
                if not ok:
                    examples.setdefault("silent_shift", []).append(i)
            else:
                counts["clean"] += 1
        except EventError:
            counts["event_error"] += 1
        except TimeoutError:
            counts["hang"] += 1
            examples.setdefault("hang", []).append(i)
        except Exception as exc:
            counts["generic_exception"] += 1
            generic[f"{type(exc).__name__}: {str(exc)[:80]}"] += 1
            examples.setdefault("generic_exception", []).append(i)
        finally:
            signal.alarm(0)
        slowest = max(slowest, time.perf_counter() - t0)
    return {"format": fmt, **counts, "slowest_s": round(slowest, 3),
            "generic": dict(generic.most_common(5)),
            "examples": {k: v[:5] for k, v in examples.items()}}  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", type=int, default=1000, help="damaged files per format")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for fmt in FORMATS:
            folder = Path(tmp) / fmt
            folder.mkdir()
            # One process per format: a crash (signal) is counted, not fatal to the run.
            with multiprocessing.get_context("spawn").Pool(1) as pool:
                job = pool.apply_async(run_format, ((fmt, args.files, args.seed, str(folder)),))
                try:
                    res = job.get(timeout=3600)
                except Exception as exc:
                    res = {"format": fmt, "crash": 1, "error": repr(exc)}
            print(json.dumps(res), file=sys.stderr)
            results.append(res)
    total = Counter()
    for r in results:
        total.update({k: v for k, v in r.items() if isinstance(v, int)})
    print(json.dumps({"files_per_format": args.files, "seed": args.seed, "total": total,
                      "formats": results}))  # fmt: skip
    bad = total["generic_exception"] + total["hang"] + total["crash"] + total["silent_shift"]
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
