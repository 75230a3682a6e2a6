"""Uniform-field recordings built from a real sensor's measured per-pixel interval histograms.

python scripts/gen3_noise_recordings.py DATA_DIR OUT_DIR [--size 160x120] [--seconds 20,40]
    [--seed 0]

``DATA_DIR`` holds ``noise_{pos,neg}_{0.1lux,3klux}.npy`` (see ``../shared/README.md``): per
measured pixel, float64 shape (H, W, 72), the cumulative count of its inter-event
*frequencies* [Hz] below each edge of :data:`FREQ_EDGES` ``[i + 1]`` (index 70 the total,
index 71 unused). Read so, bin ``i`` holds the intervals of frequency in
``[FREQ_EDGES[i], FREQ_EDGES[i + 1])``; its medians read at bin centres are the published
6.0 ON / 4.5 OFF Hz at 0.1 lux.

A recording: every sensor pixel draws one measured pixel (seeded; the same measured pixel for
ON and OFF and at every light level, so a measured pixel's persistence across levels is kept)
and emits, per polarity, a stationary renewal process whose intervals are drawn from that
pixel's histogram (bin by its count, frequency log-uniform inside the bin, interval = 1 /
frequency). The first event falls at a uniform point of a length-biased first interval (the
stationary start). A measured pixel with no interval of a polarity emits none. The events are
written as EVT 3.0 files that ``evgrasp sensor fit`` / ``check`` read, with their sensor-plane
illuminance in the name.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

FREQ_EDGES = np.array([m * 10.0**e for e in range(-3, 5) for m in range(1, 10)])
"""The 72 frequency edges of the measured histograms [Hz]: 1..9 x 10^d, d = -3..4."""
LEVELS = {"0.1lux": 0.1, "3klux": 3000.0}
"""Measured levels: file tag -> illuminance at the sensor plane [lux]."""


def load_histograms(folder: str | Path, tag: str) -> tuple[np.ndarray, np.ndarray]:
    """ON and OFF interval histograms of one level: counts per frequency bin, each (N, 71)
    for the N measured pixels (row-major)."""
    out = []
    for pol in ("pos", "neg"):
        cum = np.load(Path(folder) / f"noise_{pol}_{tag}.npy")
        cum = cum.reshape(-1, cum.shape[-1])[:, :71]
        hist = np.diff(cum, axis=1, prepend=0.0)
        out.append(np.rint(np.maximum(hist, 0.0)))
    return out[0], out[1]


def pixel_map(n_measured: int, shape: tuple[int, int], seed: int) -> np.ndarray:
    """Measured pixel drawn by each sensor pixel, shape (H, W) (seeded, level-independent)."""
    return np.random.default_rng([seed, 28]).integers(0, n_measured, shape)


def _renewal(hist: np.ndarray, seconds: float, rng: np.random.Generator):
    """Event times [s] and pixel indices of one renewal process per row of ``hist`` (counts
    per frequency bin, (M, 71)) over ``[0, seconds)``."""
    total = hist.sum(axis=1)
    live = np.flatnonzero(total > 0)
    if live.size == 0:
        return np.zeros(0), np.zeros(0, np.int64)
    lo, hi = np.log(FREQ_EDGES[:-1]), np.log(FREQ_EDGES[1:])
    cdf = np.cumsum(hist[live], axis=1) / total[live, None]

    def draw(rows: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        c = cdf[rows] if weights is None else weights[rows]
        k = np.minimum((c < rng.random(len(rows))[:, None]).sum(axis=1), hist.shape[1] - 1)
        return np.exp(-(lo[k] + rng.random(len(rows)) * (hi[k] - lo[k])))  # interval [s]

    # Stationary start: a length-biased first interval (bin weight ~ count x mean interval).
    mean_iv = (np.exp(-lo) - np.exp(-hi)) / (hi - lo)
    lb = np.cumsum(hist[live] * mean_iv, axis=1)
    lb /= lb[:, -1:]
    rows = np.arange(live.size)
    t = rng.random(live.size) * draw(rows, lb)
    times, pix = [], []
    while rows.size:
        inside = t < seconds
        rows, t = rows[inside], t[inside]
        times.append(t)
        pix.append(live[rows])
        t = t + draw(rows)
    return np.concatenate(times), np.concatenate(pix)


def uniform_field(folder: str | Path, tag: str, shape: tuple[int, int], seconds: float,
                  seed: int = 0) -> np.ndarray:  # fmt: skip
    """Events (``EVENT_DTYPE``, time-sorted, t in [us]) of an (H, W) sensor looking at the
    uniform field of level ``tag`` for ``seconds`` [s]."""
    from evgrasp.perception.events.types import make_events

    on, off = load_histograms(folder, tag)
    idx = pixel_map(on.shape[0], shape, seed).ravel()
    rng = np.random.default_rng([seed, 1 + list(LEVELS).index(tag)])
    parts = []
    for pol, hist in ((True, on), (False, off)):
        t, pix = _renewal(hist[idx], seconds, rng)
        parts.append((t, pix, np.full(t.size, pol)))
    t, pix, p = (np.concatenate(c) for c in zip(*parts, strict=True))
    order = np.argsort(t, kind="stable")
    w = shape[1]
    us = np.floor(t[order] * 1e6).astype(np.int64)
    return make_events(us, pix[order] % w, pix[order] // w, p[order])


def write_recordings(
    folder: str | Path,
    out: str | Path,
    shape: tuple[int, int],
    seconds: dict[str, float],
    seed: int = 0,
) -> dict[str, tuple[Path, float]]:
    """Write one EVT 3.0 recording per level; tag -> (path, sensor lux)."""
    from evgrasp.perception.events.io import write_events

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    for tag, lux in LEVELS.items():
        ev = uniform_field(folder, tag, shape, seconds[tag], seed)
        path = out / f"gen3_{tag}.raw"
        write_events(path, [ev], shape[1], shape[0], format="evt3")
        files[tag] = (path, lux)
    return files


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data")
    ap.add_argument("out")
    ap.add_argument("--size", default="160x120")
    ap.add_argument("--seconds", default="20,40", help="durations at 0.1 and 3000 lux [s]")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.lower().split("x"))
    secs = dict(zip(LEVELS, (float(v) for v in args.seconds.split(",")), strict=True))
    for tag, (path, lux) in write_recordings(args.data, args.out, (h, w), secs, args.seed).items():
        print(f"{path}:{lux:g}  ({tag})")


if __name__ == "__main__":
    main()
