"""``evgrasp bench env``: steps per second of ``evgrasp/TransparentCubeGrasp-v0``.

Measured in one run: ``state`` mode (both control modes) against the raw cost of its physics
substeps plus one IK solve on the same action sequence; ``events`` mode at 160x120 and 640x480
with the arm moving (random actions) and still (zero actions), against the bare loop of a
moving step (``mj_step`` x frame_skip, the event camera's RGB render and the depth camera's
render at ``depth_size``, no shadows, as the env renders; nothing else), interleaved in blocks
with the env's steps on the compiled and the numpy signal path, with the breakdown of a moving
step (render, emulator, window, the rest); sync vs async vector envs; and what two threads
deliver over one on compute-bound work (the ceiling of a two-worker speedup). Env and bare
steps run in plain loops (blocks); each bare block replays the physics states the env's block
started its steps from (the arm where the env's renders saw it) right after it; the ratio is
that of the paired sums. The batched events vector env runs beside the sync one in
interleaved blocks, with the cores the sync one keeps busy (a single env already renders on
llvmpipe's threads and emulates on numba's): about what two workers can add.
"""

from __future__ import annotations

import argparse
import resource
import time

import gymnasium as gym
import mujoco
import numpy as np

from evgrasp.core.files import log
from evgrasp.core.workers import brief_spin_wait

ENV_ID = "evgrasp/TransparentCubeGrasp-v0"


def _actions(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n, 7)).astype(np.float32)


def _steps_per_s(env, actions: np.ndarray) -> float:
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - t0)


def _raw_steps_per_s(env, actions: np.ndarray) -> float:
    """The same substeps and one IK solve per step, without the environment around them."""
    from evgrasp.envs.grasp_env import _rotvec_matrix

    u = env.unwrapped
    u.reset(seed=0)
    m, d, ik, c = u.model, u.data, u.ik, u.config
    act = u.robot._act
    qa = u._qa
    T = ik.tcp_pose()
    lo, hi = np.asarray(c.workspace)
    t0 = time.perf_counter()
    for a in actions:
        T[:3, 3] = np.clip(T[:3, 3] + a[:3] * c.max_translation, lo, hi)
        T[:3, :3] = _rotvec_matrix(a[3:6] * c.max_rotation) @ T[:3, :3]
        d.ctrl[act] = ik.step(T, d.qpos[qa])
        mujoco.mj_step(m, d, nstep=u._n_sub)
    return len(actions) / (time.perf_counter() - t0)


def _bare_block_s(env, starts: list[tuple]) -> float:
    """Wall time [s] of a plain loop of bare steps, one from each physics state in ``starts``:
    ``mj_step`` x frame_skip, the event camera's RGB render and the depth camera's render at
    ``depth_size`` (no shadows), nothing else. The env's state is restored after."""
    u = env.unwrapped
    m, d = u.model, u.data
    r, (w, h) = u._renderer, u.config.depth_size
    after = _state(d)
    total = 0.0
    for start in starts:
        _restore(d, start)
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=u._n_sub)
        r.radiance(d, as_uint8=True)
        r.true_depth(d, size=(h, w))
        total += time.perf_counter() - t0
    _restore(d, after)
    mujoco.mj_forward(m, d)
    return total


def _state(d: mujoco.MjData) -> tuple:
    """(time, qpos, qvel, act, ctrl) of ``d``, copied."""
    return d.time, d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.ctrl.copy()


def _restore(d: mujoco.MjData, state: tuple) -> None:
    d.time, d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:] = state


class _StepTimer:
    """Wall time of the parts of an events step (wrappers on one env instance)."""

    PARTS = ("render", "emulator", "window")

    def __init__(self, env) -> None:
        u = env.unwrapped
        self.total = dict.fromkeys(self.PARTS, 0.0)
        self.active = True
        self._wrap(u._renderer, "radiance", "render")
        self._wrap(u, "_render_depth", "render")
        self._wrap(u.emulator, "step_pixels", "emulator")
        self._wrap(u._window, "add_flat", "window")
        self._wrap(u._window, "counts", "window")

    def _wrap(self, obj, name: str, part: str) -> None:
        fn = getattr(obj, name)

        def timed(*args, **kwargs):
            if not self.active:  # a bare step's renders are not the env's
                return fn(*args, **kwargs)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.total[part] += time.perf_counter() - t0

        setattr(obj, name, timed)

    def reset(self) -> None:
        self.total = dict.fromkeys(self.PARTS, 0.0)


def _moving_events(env, n: int, blocks: int) -> dict:
    """Moving steps/s on the compiled and the numpy signal path and of the bare loop, in
    ``blocks`` interleaved blocks of ``n`` steps, each a plain loop (what a training loop
    sees: a step's cost depends on what ran just before it, e.g. idle kernel threads still
    spinning). The bare block replays the physics states the compiled block's steps started
    from, right after it: the same arm poses (a render's cost depends on the pose by up to 2x
    here) at nearly the same moment of this shared machine, whose speed drifts by 2x within
    minutes. Best block of each, the ratio of the paired sums over all blocks, and the
    compiled path's breakdown in [ms] per step."""
    u = env.unwrapped
    em = u.emulator
    fast = em._fast
    acts = _actions(n * blocks + 1)
    timer = _StepTimer(env)
    runs: dict[str, list[float]] = {"fast": [], "numpy": [], "bare": []}
    parts: list[dict] = []
    paired = [0.0, 0.0]  # compiled env steps, bare steps: wall [s]
    env.reset(seed=0)
    env.step(acts[-1])  # compiles / warms the caches
    if fast is not None:
        fast.warm(em)
    for b in range(blocks):
        block = acts[b * n : (b + 1) * n]
        for kind in ("fast", "numpy"):
            if kind == "numpy" and fast is None:
                continue
            em._fast = fast if kind == "fast" else None
            timer.reset()
            wall, starts = 0.0, []
            for a in block:
                starts.append(_state(u.data))
                t0 = time.perf_counter()
                _, _, term, trunc, _ = env.step(a)
                if term or trunc:
                    env.reset()
                wall += time.perf_counter() - t0
            runs[kind].append(n / wall)
            if kind == "fast":
                timer.active = False  # a bare step's renders are not the env's
                bare = _bare_block_s(env, starts)
                timer.active = True
                runs["bare"].append(n / bare)
                paired[0] += wall
                paired[1] += bare
                ms = {k: v / n * 1e3 for k, v in timer.total.items()}
                ms["rest"] = wall / n * 1e3 - sum(ms.values())
                parts.append(ms)
    em._fast = fast
    best = max(range(blocks), key=lambda i: runs["fast"][i])
    out = {k: max(v) for k, v in runs.items() if v}
    out["runs"] = runs
    out["paired_ratio"] = paired[1] / paired[0]
    out["breakdown_ms"] = parts[best]
    out["compiled"] = fast is not None
    return out


def _make_vec(mode: str, n_envs: int, obs_mode: str):
    # Workers are spawned, not forked: a fork of a process that already rendered (EGL / Mesa
    # threads) can deadlock in the child.
    kwargs = {"vector_kwargs": {"context": "spawn"}} if mode == "async" else {}
    if mode == "batched":  # evgrasp's BatchedVectorEnv: 2 workers, n_envs / 2 each
        mode, kwargs = "vector_entry_point", {"workers": 2}
    return gym.make_vec(ENV_ID, num_envs=n_envs, vectorization_mode=mode, obs_mode=obs_mode,
                        **kwargs)  # fmt: skip


def _vector_steps_per_s(mode: str, n_envs: int, steps: int, obs_mode: str = "state") -> float:
    envs = _make_vec(mode, n_envs, obs_mode)
    try:
        envs.reset(seed=0)
        actions = _actions(steps * n_envs).reshape(steps, n_envs, 7)
        envs.step(actions[0])  # first step: workers load the compiled kernels
        t0 = time.perf_counter()
        for a in actions:
            envs.step(a)
        return steps * n_envs / (time.perf_counter() - t0)
    finally:
        envs.close()


def _cpu_s() -> float:
    """CPU time [s] of this process so far, all its threads (user + system)."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _events_vector_paired(n_envs: int, steps: int, blocks: int) -> dict:
    """Events mode, sync against batched (2 workers), both alive, in ``blocks`` interleaved
    blocks of ``steps`` steps (the machine's speed drifts by up to 2x within minutes: blocks
    side by side see nearly the same machine). Returns env-steps/s of each over all blocks,
    the ratio of the paired sums, and the cores the sync env kept busy (its process's CPU
    time over wall time: a single env already renders and emulates on several threads)."""
    envs = {k: _make_vec(k, n_envs, "events") for k in ("sync", "batched")}
    try:
        acts = _actions(steps * blocks * n_envs + n_envs, seed=1).reshape(-1, n_envs, 7)
        for e in envs.values():
            e.reset(seed=0)
            e.step(acts[-1])  # workers load the compiled kernels
        wall = dict.fromkeys(envs, 0.0)
        cpu = 0.0
        for b in range(blocks):
            for k, e in envs.items():
                c0, t0 = _cpu_s(), time.perf_counter()
                for a in acts[b * steps : (b + 1) * steps]:
                    e.step(a)
                wall[k] += time.perf_counter() - t0
                if k == "sync":
                    cpu += _cpu_s() - c0
    finally:
        for e in envs.values():
            e.close()
    n = steps * blocks * n_envs
    return {"sync": n / wall["sync"], "batched": n / wall["batched"],
            "ratio": wall["sync"] / wall["batched"], "sync_cores": cpu / wall["sync"]}  # fmt: skip


def _machine_parallelism(total: int = 40_000_000, repeat: int = 3) -> float | None:
    """Throughput of two threads over one on the same compute-bound work (no memory traffic):
    what the machine's cores deliver together, the ceiling of any two-worker speedup here.
    Best of ``repeat`` pairs; None without numba."""
    from evgrasp.perception.events import accel

    if not accel.available():
        return None
    brief_spin_wait()  # as the emulator's kernels set it: the first launch loads OpenMP
    import numba

    @numba.njit(parallel=True)
    def sqrt_sums(n, parts):  # pragma: no cover - compiled
        out = np.zeros(parts)
        for j in numba.prange(parts):
            s = 0.0
            for i in range(n):
                s += np.sqrt(i + 0.5 * j)
            out[j] = s
        return out

    sqrt_sums(10, 2)
    best = 0.0
    for _ in range(repeat):
        wall = []
        for parts in (1, 2):
            t0 = time.perf_counter()
            sqrt_sums(total // parts, parts)
            wall.append(time.perf_counter() - t0)
        best = max(best, wall[0] / wall[1])
    return best


def bench_env(args: argparse.Namespace) -> dict:
    import evgrasp.envs  # noqa: F401  (registration)

    out: dict = {}
    out["machine_two_thread_speedup"] = _machine_parallelism()
    log(f"bench: two threads do {out['machine_two_thread_speedup'] or float('nan'):.2f}x the "
        "compute-bound work of one here")  # fmt: skip
    n = args.steps
    acts = _actions(n)
    env = gym.make(ENV_ID, obs_mode="state")
    # Best of --repeat interleaved runs of each (this machine is shared: a run can lose a
    # core for a while), as `bench io` quotes its best of 3.
    runs = [(_steps_per_s(env, acts), _raw_steps_per_s(env, acts)) for _ in range(args.repeat)]
    out["state_ee_steps_per_s"] = max(r[0] for r in runs)
    out["state_ee_raw_steps_per_s"] = max(r[1] for r in runs)
    out["state_ee_runs"] = [list(r) for r in runs]
    out["state_ee_cost_ratio"] = out["state_ee_raw_steps_per_s"] / out["state_ee_steps_per_s"]
    env.close()
    ee, raw = out["state_ee_steps_per_s"], out["state_ee_raw_steps_per_s"]
    log(f"bench: state/ee_delta_pose {ee:.0f} steps/s, raw {raw:.0f}, ratio {raw / ee:.2f}")
    env = gym.make(ENV_ID, obs_mode="state", control_mode="joint_delta")
    out["state_joint_steps_per_s"] = max(_steps_per_s(env, acts) for _ in range(args.repeat))
    u = env.unwrapped
    u.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(u.model, u.data, nstep=u._n_sub)
    out["state_joint_raw_steps_per_s"] = n / (time.perf_counter() - t0)
    out["state_joint_cost_ratio"] = (
        out["state_joint_raw_steps_per_s"] / out["state_joint_steps_per_s"]
    )
    env.close()
    log(f"bench: state/joint_delta {out['state_joint_steps_per_s']:.0f} steps/s "
        f"(ratio {out['state_joint_cost_ratio']:.2f})")  # fmt: skip
    for size in ((160, 120), (640, 480)):
        env = gym.make(ENV_ID, obs_mode="events", event_size=size)
        key = f"events_{size[0]}x{size[1]}"
        m = _moving_events(env, args.event_steps, args.repeat)
        out[f"{key}_moving_steps_per_s"] = m["fast"]
        out[f"{key}_bare_loop_steps_per_s"] = m["bare"]
        out[f"{key}_moving_vs_bare"] = m["paired_ratio"]
        if "numpy" in m:
            out[f"{key}_moving_numpy_steps_per_s"] = m["numpy"]
            out[f"{key}_compiled_speedup"] = m["fast"] / m["numpy"]
        out[f"{key}_moving_runs"] = m["runs"]
        out[f"{key}_moving_breakdown_ms"] = m["breakdown_ms"]
        out[f"{key}_signal_path"] = "numba" if m["compiled"] else "numpy"
        still = np.zeros((args.event_steps, 7), np.float32)
        still[:, 6] = -1
        out[f"{key}_still_steps_per_s"] = _steps_per_s(env, still)
        env.close()
        bd = ", ".join(f"{k} {v:.1f}" for k, v in m["breakdown_ms"].items())
        log(f"bench: {key}: moving {m['fast']:.1f} steps/s = {m['paired_ratio']:.2f}x the "
            f"bare loop ({m['bare']:.1f}); numpy path {m.get('numpy', float('nan')):.1f}; "
            f"ms/step: {bd}; still {out[f'{key}_still_steps_per_s']:.1f}")  # fmt: skip
    sync = _vector_steps_per_s("sync", 2, n // 4)
    asyn = _vector_steps_per_s("async", 2, n // 4)
    out.update(vector_sync_2_steps_per_s=sync, vector_async_2_steps_per_s=asyn,
               async_speedup_2_workers=asyn / sync)  # fmt: skip
    log(f"bench: 2 envs sync {sync:.0f} steps/s, async {asyn:.0f} ({asyn / sync:.2f}x)")
    # Batched: 2 workers (this process and one other) stepping 8 and 16 environments, one
    # message per worker and step.
    envs_n = getattr(args, "vector_envs", None)
    sizes = (8, 16) if envs_n is None else (envs_n,)
    for n_envs in sizes:
        sync = _vector_steps_per_s("sync", n_envs, max(n // n_envs, 20))
        batched = _vector_steps_per_s("batched", n_envs, max(n // n_envs, 20))
        out[f"vector_sync_{n_envs}_steps_per_s"] = sync
        out[f"vector_batched_{n_envs}_steps_per_s"] = batched
        out[f"batched_{n_envs}_speedup_2_workers"] = batched / sync
        log(f"bench: {n_envs} envs sync {sync:.0f} steps/s, batched {batched:.0f} "
            f"({batched / sync:.2f}x)")  # fmt: skip
    out["batched_speedup_2_workers"] = out[f"batched_{sizes[-1]}_speedup_2_workers"]
    # Events mode: steps cost ~30-80 ms, so the pipes' overhead no longer dominates.
    n_ev = max(4, args.event_steps // 2)
    sync = _vector_steps_per_s("sync", 2, n_ev, "events")
    asyn = _vector_steps_per_s("async", 2, n_ev, "events")
    out.update(events_vector_sync_2_steps_per_s=sync, events_vector_async_2_steps_per_s=asyn,
               events_async_speedup_2_workers=asyn / sync)  # fmt: skip
    log(f"bench: events 2 envs sync {sync:.1f} steps/s, async {asyn:.1f} ({asyn / sync:.2f}x)")
    k = sizes[0]
    ev = _events_vector_paired(k, max(2, n_ev // 4), 2 * args.repeat)
    out[f"events_vector_sync_{k}_steps_per_s"] = ev["sync"]
    out[f"events_vector_batched_{k}_steps_per_s"] = ev["batched"]
    out["events_batched_speedup_2_workers"] = ev["ratio"]
    # What two workers can add if a step costs the same CPU time in either (an estimate: the
    # sync env's busy cores include idle threads spinning): the machine's two-thread
    # throughput over the cores one sync env keeps busy already.
    out[f"events_vector_sync_{k}_cores_used"] = ev["sync_cores"]
    two = out["machine_two_thread_speedup"]
    ceiling = two / ev["sync_cores"] if two else None
    out["events_batched_ceiling_2_workers"] = ceiling
    log(f"bench: events {k} envs sync {ev['sync']:.1f}, batched {ev['batched']:.1f} "
        f"({ev['ratio']:.2f}x, interleaved); sync kept {ev['sync_cores']:.2f} cores busy, "
        f"so two workers can add about {ceiling or float('nan'):.2f}x")  # fmt: skip
    return out
