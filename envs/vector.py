"""Batched vector environment: ``workers`` processes, each stepping several environments.

Gymnasium's ``AsyncVectorEnv`` runs one environment per process and pays two pipe messages per
environment and step; for a state-mode step of about 0.5 ms that overhead is as large as the
step itself (measured: async slower than sync on 2 cores). Here each worker holds
``num_envs / workers`` environments and steps them all on one message, so the overhead is paid
once per worker and step.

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


def _worker(conn, count: int, kwargs: dict) -> None:
    """A worker: ``count`` environments, stepped together on each request."""
    import evgrasp  # noqa: F401  (registration, GL backend)

    envs = [gym.make(ENV_ID, **kwargs) for _ in range(count)]
    done = [False] * count
    try:
        while True:
            cmd, payload = conn.recv()
            if cmd == "spaces":
                conn.send((envs[0].observation_space, envs[0].action_space, envs[0].metadata))
            elif cmd == "reset":
                seeds, options = payload
                out = [
                    env.reset(seed=s, options=options) for env, s in zip(envs, seeds, strict=True)
                ]
                done = [False] * count
                conn.send((_stack([o for o, _ in out]), _batch_infos([i for _, i in out])))
            elif cmd == "step":
                out = []
                for k, (env, a) in enumerate(zip(envs, payload, strict=True)):
                    if done[k]:  # next-step autoreset, as Gymnasium's vector envs do
                        obs, info = env.reset()
                        out.append((obs, 0.0, False, False, info))
                        done[k] = False
                    else:
                        obs, r, term, trunc, info = env.step(a)
                        done[k] = bool(term or trunc)
                        out.append((obs, r, term, trunc, info))
                # Stacked here, in parallel with the other workers: one array per key.
                flags = np.array([o[1:4] for o in out], dtype=np.float64)
                conn.send((_stack([o[0] for o in out]), flags, _batch_infos([o[4] for o in out])))
            elif cmd == "close":
                break
    finally:
        for env in envs:
            env.close()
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
        workers: Worker processes.
        **kwargs: Environment options (:class:`~evgrasp.envs.grasp_env.GraspEnvConfig`).
    """

    def __init__(self, num_envs: int, workers: int = 2, **kwargs: Any) -> None:
        if workers < 1 or num_envs < workers or num_envs % workers:
            raise EnvError(f"num_envs={num_envs} must be a positive multiple of workers={workers}")
        self.num_envs, self.workers = num_envs, workers
        self._per = num_envs // workers
        ctx = mp.get_context("spawn")  # a fork of a process that rendered can deadlock in Mesa
        # BLAS on one thread per worker; rendering keeps llvmpipe's threads (events mode
        # renders every moving step, and two render threads per worker measured faster).
        with worker_env(render_threads=True):
            self._conns, self._procs = [], []
            for _ in range(workers):
                parent, child = ctx.Pipe()
                p = ctx.Process(target=_worker, args=(child, self._per, kwargs), daemon=True)
                p.start()
                child.close()
                self._conns.append(parent)
                self._procs.append(p)
        self._conns[0].send(("spaces", None))
        obs_space, act_space, metadata = self._recv(self._conns[0])
        self.single_observation_space, self.single_action_space = obs_space, act_space
        self.observation_space = batch_space(obs_space, num_envs)
        self.action_space = batch_space(act_space, num_envs)
        self.metadata = {**metadata, "autoreset_mode": AutoresetMode.NEXT_STEP}
        self.closed = False

    def _gather(self) -> list:
        return [self._recv(conn) for conn in self._conns]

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
        for w, conn in enumerate(self._conns):
            conn.send(("reset", (seeds[w * self._per : (w + 1) * self._per], options)))
        out = self._gather()
        infos = _concat_infos([i for _, i in out], [self._per] * self.workers)
        return self._concat([o for o, _ in out]), infos

    def step(self, actions):
        actions = np.asarray(actions)
        for w, conn in enumerate(self._conns):
            conn.send(("step", actions[w * self._per : (w + 1) * self._per]))
        out = self._gather()
        obs = self._concat([o for o, _, _ in out])
        flags = np.concatenate([f for _, f, _ in out])
        infos = _concat_infos([i for _, _, i in out], [self._per] * self.workers)
        rewards, terms, truncs = flags[:, 0], flags[:, 1] > 0, flags[:, 2] > 0
        return obs, rewards, terms, truncs, infos

    def close_extras(self, **kwargs: Any) -> None:
        for conn in self._conns:
            with contextlib.suppress(BrokenPipeError, OSError):
                conn.send(("close", None))
        for p in self._procs:
            p.join(timeout=10)
            if p.is_alive():
                p.kill()
