"""``evgrasp bench reconstruct``: seconds to reconstruct a 10 s static recording (events in,
image out: counting, motion check, estimator), VGA (``evk1-vga``) and HD (``prophesee-hd``);
``--reconstruct-seconds`` sets the recording's length."""

from __future__ import annotations

import argparse
import time

import numpy as np

from evgrasp.core.files import log


def _card(h: int, w: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    y, x = np.mgrid[0:h, 0:w] / np.array([h, w])[:, None, None]
    img = 0.08 + 0.8 * x
    for _ in range(12):
        cy, cx, r = rng.uniform(0.1, 0.9, 3) * [1, 1, 0.15]
        img[(y - cy) ** 2 + ((x - cx) * w / h) ** 2 < r * r] = rng.uniform(0.05, 0.95)
    return img.astype(np.float32)


def bench_reconstruct(args: argparse.Namespace) -> dict:
    from evgrasp.perception.events import EventEmulator, get_preset
    from evgrasp.perception.reconstruct.reconstruction import reconstruct

    out: dict = {}
    for name, lux in (("evk1-vga", 30.0), ("prophesee-hd", 30.0)):
        preset = get_preset(name)
        card = _card(preset.height, preset.width)
        em = EventEmulator(preset, scene_lux=lux, seed=0)
        em.reset(card)
        events = np.concatenate(list(em.static(card, args.reconstruct_seconds)))
        reconstruct(events[:100_000], preset, lux=lux)  # warm caches
        best = float("inf")
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            reconstruct(events, preset, lux=lux)
            best = min(best, time.perf_counter() - t0)
        out[name] = {"events": len(events), "seconds": best, "lux": lux}
        log(f"bench reconstruct: {name}: {len(events)} events in {best:.2f} s")
    return out
