"""Environment for worker processes (local pools, Ray, vector environments).

Spawned workers inherit the parent's environment when they start; :func:`worker_env` sets one
thread each for BLAS and numba (and, unless ``render_threads``, for Mesa's llvmpipe) while
they start, so that W workers use W cores rather than W times the machine;
:func:`brief_spin_wait` keeps OpenMP's idle threads from holding the cores a render needs.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

# numba's pool too: the compiled event emulator runs its per-pixel kernels on it.
BLAS_ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                   "NUMBA_NUM_THREADS": "1"}  # fmt: skip
RENDER_ONE_THREAD = {"LP_NUM_THREADS": "1"}

# GNU OpenMP (numba's usual thread pool here) keeps its idle threads spinning for 300,000
# iterations after each parallel region before they sleep (its default while OMP_WAIT_POLICY
# is unset). Between the emulator's kernels the env renders with Mesa's llvmpipe, whose
# threads need those cores: a tenth of that spin took a moving events step from 45-50 to
# 52-64 steps/s (2 cores, plain loops, five interleaved pairs); no kernel got slower.
SPIN_COUNT = "30000"


def brief_spin_wait() -> None:
    """Shorten OpenMP's idle spin (``GOMP_SPINCOUNT``) unless the user chose a wait policy.

    Takes effect only when called before the OpenMP runtime loads (numba loads it at its
    first parallel kernel launch); a no-op for numba's other thread pools (TBB, workqueue).
    """
    if "OMP_WAIT_POLICY" not in os.environ:
        os.environ.setdefault("GOMP_SPINCOUNT", SPIN_COUNT)


@contextlib.contextmanager
def worker_env(render_threads: bool = False) -> Iterator[None]:
    """One-thread settings in ``os.environ`` for the block (restored after)."""
    values = dict(BLAS_ONE_THREAD) if render_threads else {**BLAS_ONE_THREAD, **RENDER_ONE_THREAD}
    saved = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
