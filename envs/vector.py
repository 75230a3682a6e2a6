"""Batched vector environment: ``workers`` processes, each stepping several environments.

Gymnasium's ``AsyncVectorEnv`` runs one environment per process and pays two pipe messages per
environment and step; for a state-mode step of about 0.5 ms that overhead is as large as the
step itself (measured: async slower than sync on 2 cores). Here each worker holds
``num_envs / workers`` environments and steps them all on one message, so the overhead is paid
once per worker and step; and the calling process is itself one of the workers (it steps its
share while the others step theirs), so 2 workers are one extra process.

``gym.make_vec("evgrasp/TransparentCubeGrasp-v0", num_envs=8,
vectorization_mode="vector_entry_point", workers=2, obs_mode="state")`` makes one; the
behaviour is that of ``SyncVectorEnv`` with next-step autoreset (a test compares them): the
same seeds give the same observations, rewards and terminations.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from evgrasp.core.workers import worker_env
from evgrasp.envs.errors import EnvError
from evgrasp.envs.registration import ENV_ID
from evgrasp.perception.events.signal_kernel import kernel_threads


class _EnvGroup:
    """``count`` environments stepped together (next-step autoreset): one worker's share."""

    def __init__(self, count: int, kwargs: dict) -> None:
        import evgrasp  # noqa: F401  (registration, GL backend)

        self.envs = [gym.make(ENV_ID, **kwargs) for _ in range(count)]
        self.done = [False] * count

    def spaces(self):
        e = self.envs[0]
        return e.observation_space, e.action_space, e.metadata

    def reset(self, seeds, options):
        out = [env.reset(seed=s, options=options) for env, s in zip(self.envs, seeds, strict=True)]
        self.done = [False] * len(self.envs)
        return _stack([o for o, _ in out]), _batch_infos([i for _, i in out])

    def step(self, actions):
        out = []
        for k, (env, a) in enumerate(zip(self.envs, actions, strict=True)):
            if self.done[k]:  # next-step autoreset, as Gymnasium's vector envs do
                obs, info = env.reset()
                out.append((obs, 0.0, False, False, info))
                self.done[k] = False
            else:
                obs, r, term, trunc, info = env.step(a)
                self.done[k] = bool(term or trunc)
                out.append((obs, r, term, trunc, info))
        # Stacked here, in parallel with the other workers: one array per key.
        flags = np.array([o[1:4] for o in out], dtype=np.float64)
        return _stack([o[0] for o in out]), flags, _batch_infos([o[4] for o in out])

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _worker(conn, count: int, kwargs: dict) -> None:
    """A worker process: one :class:`_EnvGroup`, stepped on each request."""
    group = _EnvGroup(count, kwargs)
    try:
        while True:
            cmd, payload = conn.recv()
            if cmd == "spaces":
                conn.send(group.spaces())
            elif cmd == "reset":
                conn.send(group.reset(*payload))
            elif cmd == "step":
                conn.send(group.step(payload))
            elif cmd == "close":
                break
    finally:
        group.close()
        conn.close()


def _stack(observations: list[dict]) -> dict[str, np.ndarray]:
    return {k: np.stack([o[k] for o in observations]) for k in observations[0]}


def _batch_infos(infos: list[dict]) -> dict[str, np.ndarray]:
    """Gymnasium's vector info layout for a worker's environments: per key the values
    (stacked) and a ``_key`` mask of the environments that reported it."""
    out: dict[str, np.ndarray] = {}
    for key in {k for info in infos for k in info}:
        present = np.array([key in info for info in infos])
        first = next(info[key] for info in infos if key in info)
        values = [info.get(key, np.zeros_like(first)) for info in infos]
        out[key] = np.array(values, dtype=object if isinstance(first, str) else None)
        out[f"_{key}"] = present
    return out


def _concat_infos(parts: list[dict], sizes: list[int]) -> dict[str, np.ndarray]:
    """Join the workers' batched infos (keys one worker lacks: masked out there)."""
    out: dict[str, np.ndarray] = {}
    keys = {k for p in parts for k in p if not k.startswith("_")}
    for key in keys:
        ref = next(p[key] for p in parts if key in p)
        vals, masks = [], []
        for p, n in zip(parts, sizes, strict=True):
            vals.append(p[key] if key in p else np.zeros((n, *ref.shape[1:]), ref.dtype))
            masks.append(p[f"_{key}"] if key in p else np.zeros(n, bool))
        out[key] = np.concatenate(vals)
        out[f"_{key}"] = np.concatenate(masks)
    return out


class BatchedVectorEnv(VectorEnv):
    """``num_envs`` copies of the environment in ``workers`` processes (see module docstring).

    Args:
        num_envs: Environments in total (a multiple of ``workers``).
        workers: Workers (each steps ``num_envs / workers`` environments).
        inline: The calling process is one of the workers: it steps its share while the
            ``workers - 1`` worker processes step theirs (one process and its messages fewer;
            on 2 cores, measured faster). False: ``workers`` processes, the caller waits.
        **kwargs: Environment options (:class:`~evgrasp.envs.grasp_env.GraspEnvConfig`).
    """

    def __init__(self, num_envs: int, workers: int = 2, inline: bool = True,
                 **kwargs: Any) -> None:  # fmt: skip
        if workers < 1 or num_envs < workers or num_envs % workers:
            raise EnvError(f"num_envs={num_envs} must be a positive multiple of workers={workers}")
        self.num_envs, self.workers = num_envs, workers
        self._per = num_envs // workers
        ctx = mp.get_context("spawn")  # a fork of a process that rendered can deadlock in Mesa
        # BLAS on one thread per worker; rendering keeps llvmpipe's threads (events mode
        # renders every moving step, and two render threads per worker measured faster).
        with worker_env(render_threads=True):
            self._conns, self._procs = [], []
            for _ in range(workers - 1 if inline else workers):
                parent, child = ctx.Pipe()
                p = ctx.Process(target=_worker, args=(child, self._per, kwargs), daemon=True)
                p.start()
                child.close()
                self._conns.append(parent)
                self._procs.append(p)
        # Started after the processes, so that they load while this one does.
        self._local = _EnvGroup(self._per, kwargs) if inline else None
        if self._local is not None:
            obs_space, act_space, metadata = self._local.spaces()
        else:
            self._conns[0].send(("spaces", None))
            obs_space, act_space, metadata = self._recv(self._conns[0])
        self.single_observation_space, self.single_action_space = obs_space, act_space
        self.observation_space = batch_space(obs_space, num_envs)
        self.action_space = batch_space(act_space, num_envs)
        self.metadata = {**metadata, "autoreset_mode": AutoresetMode.NEXT_STEP}
        self.closed = False

    def _run(self, cmd: str, parts: list) -> list:
        """Send each process its part, run the local share meanwhile, gather in order."""
        local = self._local is not None
        for conn, part in zip(self._conns, parts[1:] if local else parts, strict=True):
            conn.send((cmd, part))
        mine = []
        if local:
            # One kernel thread here, as in each worker: the workers have the other cores.
            with kernel_threads(1) if self._conns else contextlib.nullcontext():
                step = self._local.reset if cmd == "reset" else self._local.step
                mine = [step(*parts[0]) if cmd == "reset" else step(parts[0])]
        return mine + [self._recv(conn) for conn in self._conns]

    def _recv(self, conn):
        try:
            return conn.recv()
        except (EOFError, ConnectionResetError, BrokenPipeError):
            raise EnvError(
                "a vector-env worker process died (its error is printed above)"
            ) from None

    @staticmethod
    def _concat(parts: list[dict]) -> dict[str, np.ndarray]:
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        n = self._per
        out = self._run(
            "reset", [(seeds[w * n : (w + 1) * n], options) for w in range(self.workers)]
        )
        infos = _concat_infos([i for _, i in out], [self._per] * self.workers)
        return self._concat([o for o, _ in out]), infos

    def step(self, actions):
        actions = np.asarray(actions)
        n = self._per
        out = self._run("step", [actions[w * n : (w + 1) * n] for w in range(self.workers)])
        obs = self._concat([o for o, _, _ in out])
        flags = np.concatenate([f for _, f, _ in out])
        infos = _concat_infos([i for _, _, i in out], [self._per] * self.workers)
        rewards, terms, truncs = flags[:, 0], flags[:, 1] > 0, flags[:, 2] > 0
        return obs, rewards, terms, truncs, infos

    def close_extras(self, **kwargs: Any) -> None:
        if self._local is not None:
            self._local.close()
        for conn in self._conns:
            with contextlib.suppress(BrokenPipeError, OSError):
                conn.send(("close", None))
        for p in self._procs:
            p.join(timeout=10)
            if p.is_alive():
                p.kill()
