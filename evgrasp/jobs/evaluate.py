"""``evgrasp evaluate``: the scripted grasp (with perception) over many randomized episodes.

Episode ``k`` is ``evgrasp demo --seed S+k --episodes 1`` (same scene, same sensor noise), run in
chunks of :data:`CHUNK` episodes per task on the local pool or Ray
(:mod:`evgrasp.datasets.executors`). Reported: the success rate with its 95 % Wilson score
interval, failures by the phase they ended in, and the failed seeds with the command that
replays each.
"""

from __future__ import annotations

import math
import time
from collections import Counter

from evgrasp.core.errors import UsageError
from evgrasp.core.progress import Progress
from evgrasp.datasets.executors import run_tasks

CHUNK = 10
"""Episodes per task: amortises a worker's scene compile and renderer set-up."""


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion (good at rates near 0 or 1)."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


def run_chunk(
    seeds: list[int], window: float, preset: str = "evk1-vga", object: str = "cube"
) -> list[dict]:
    """Episodes of ``seeds`` in one process (one world, one IK controller); ``preset``: the
    sensor preset's name or .toml path (resolved here: a worker gets the text); ``object``: the
    kind, ``random`` or ``unknown`` (a random kind, perceived as unknown)."""
    from evgrasp.controllers.ik_controller import IKController
    from evgrasp.envs.episode import World, run_episode
    from evgrasp.perception.events import get_preset

    sensor = get_preset(preset)
    ik, world = IKController(), World()
    try:
        out = []
        for s in seeds:
            unknown = object == "unknown"
            kind = "random" if unknown else object
            r = run_episode(
                s, False, window, ik, world=world, preset=sensor, object=kind, unknown=unknown
            )
            out.append(
                {
                    k: r[k]
                    for k in (
                        "seed",
                        "success",
                        "phase",
                        "reason",
                        "sim_seconds",
                        "wall_seconds",
                        "collisions",
                        "object",
                    )
                }
            )
        return out
    finally:
        world.close()


def evaluate(
    episodes: int,
    seed: int,
    *,
    window: float = 2.0,
    executor: str = "local",
    workers: int = 1,
    ray_address: str | None = None,
    quiet: bool = False,
    preset: str = "evk1-vga",
    object: str = "cube",
) -> dict:
    """Success statistics of ``episodes`` episodes from ``seed`` (see the module docstring);
    ``object``: a kind, ``random`` or ``unknown`` (then also ``per_kind`` rates)."""
    from evgrasp.envs.objects import check_object_option

    if episodes < 1:
        raise UsageError(f"--episodes must be >= 1, got {episodes}")
    check_object_option(object)
    from evgrasp.perception.events import get_preset

    get_preset(preset)  # an unknown preset is refused before any worker starts
    seeds = list(range(seed, seed + episodes))
    chunks = [(seeds[i : i + CHUNK], window, preset, object) for i in range(0, episodes, CHUNK)]
    same = (f" --accumulate {window:g}" if window != 2.0 else "") + (
        f" --preset {preset}" if preset != "evk1-vga" else ""
    )
    same += "" if object == "cube" else f" --object {object}"
    results: list[dict] = []
    t0 = time.perf_counter()
    with Progress(episodes, "evaluate", "episodes", enabled=not quiet) as bar:

        def on_done(part: list[dict]) -> None:
            results.extend(part)
            bar.update(len(part))

        run_tasks(
            run_chunk,
            chunks,
            executor=executor,
            workers=workers,
            ray_address=ray_address,
            on_done=on_done,
        )
    results.sort(key=lambda r: r["seed"])
    wall = time.perf_counter() - t0
    succ = sum(r["success"] for r in results)
    lo, hi = wilson_interval(succ, len(results))
    failures = [r for r in results if not r["success"]]
    out = {
        "episodes": len(results),
        "successes": succ,
        "success_rate": succ / len(results),
        "ci95": [lo, hi],
        "failures_by_phase": dict(Counter(r["phase"] for r in failures)),
        "failed_seeds": [
            {
                "seed": r["seed"],
                "phase": r["phase"],
                "reason": r["reason"],
                "replay": f"evgrasp demo --seed {r['seed']} --episodes 1{same}",
            }
            for r in failures
        ],
        "collisions": int(sum(r["collisions"] for r in results)),
        "sim_seconds": float(sum(r["sim_seconds"] for r in results)),
        "wall_seconds": wall,
        "episodes_per_s": len(results) / wall if wall > 0 else 0.0,
        "executor": executor,
        "workers": workers,
        "window_s": window,
        "preset": preset,
    }
    if object != "cube":
        from evgrasp.jobs.demo import _per_kind

        out["object"] = object
        out["per_kind"] = _per_kind(results)
    return out
