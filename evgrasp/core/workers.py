"""Environment for worker processes (local pools, Ray, vector environments).

Spawned workers inherit the parent's environment when they start; :func:`worker_env` sets one
thread each for BLAS and numba (and, unless ``render_threads``, for Mesa's llvmpipe) while
they start, so that W workers use W cores rather than W times the machine.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

# numba's pool too: the compiled event emulator runs its per-pixel kernels on it.
BLAS_ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                   "NUMBA_NUM_THREADS": "1"}  # fmt: skip
RENDER_ONE_THREAD = {"LP_NUM_THREADS": "1"}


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
