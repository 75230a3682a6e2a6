"""Run independent tasks locally (a process pool) or on a Ray cluster, with one interface.

``run_tasks(fn, args_list, executor=..., workers=..., on_done=...)`` calls ``fn(*args)`` for
every entry and hands each result to ``on_done`` in the parent as it completes (the parent is
the only writer of shared state such as a manifest). The same ``fn`` runs in both executors.

* ``local``: ``spawn``-started worker processes (a fork of a process that already rendered can
  deadlock in Mesa); each worker limits Mesa's llvmpipe and BLAS to one thread
  (:func:`evgrasp.core.workers.worker_env`), so that W workers use W cores. A worker that
  dies breaks the pool: the run stops with an error, and a rerun redoes what was not complete.
* ``ray``: one Ray task per entry, retried on worker loss (``max_retries``); ``ray.init``
  connects to ``address`` (``ray start --head`` on a cluster), or starts a local instance with
  ``workers`` CPUs when None.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context

from evgrasp.core.errors import UsageError
from evgrasp.core.workers import worker_env
from evgrasp.datasets.errors import DatasetError

EXECUTORS = ("local", "ray")
RAY_RETRIES = 3


def run_tasks(
    fn: Callable,
    args_list: Sequence[tuple],
    *,
    executor: str = "local",
    workers: int = 1,
    ray_address: str | None = None,
    on_done: Callable[[object], None] = lambda r: None,
) -> None:
    """Run ``fn(*args)`` for each entry of ``args_list``; results go to ``on_done``."""
    if executor not in EXECUTORS:
        raise UsageError(f"--executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if workers < 1:
        raise UsageError(f"--workers must be >= 1, got {workers}")
    if not args_list:
        return
    if executor == "ray":
        _run_ray(fn, args_list, workers, ray_address, on_done)
        return
    with worker_env(), ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
        pending = {pool.submit(fn, *args) for args in args_list}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    on_done(future.result())
        except BrokenProcessPool:
            raise DatasetError(
                "a worker process died (killed, or out of memory); what completed is kept: "
                "run the same command again to finish"
            ) from None


def _run_ray(fn, args_list, workers: int, address: str | None, on_done) -> None:
    try:
        import ray
    except ImportError:
        raise UsageError("--executor ray needs Ray: pip install 'evgrasp[ray]'") from None
    started = not ray.is_initialized()
    if started:
        kwargs = {"address": address} if address else {"num_cpus": workers}
        with worker_env():  # Ray's worker processes inherit the driver's environment
            ray.init(**kwargs, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(max_retries=RAY_RETRIES, num_cpus=1)(fn)
        pending = [remote.remote(*args) for args in args_list]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                on_done(ray.get(ref))
    finally:
        if started:
            ray.shutdown()
