"""BLAS thread control: the kernels multiply small matrices (n ≤ ~120), where BLAS threads
only add synchronisation, and on a loaded machine they oversubscribe the cores (a robust
quadruped solve took 27–86 s instead of 4 s beside other work).  Solves and Monte Carlo runs
therefore limit the BLAS libraries loaded in the process to one thread while they run and
restore the caller's setting afterwards (``threadpoolctl``; the limit is scoped, nothing is
changed globally).  ``SQP_ROBUST_BLAS_THREADS=n`` sets another limit; ``0`` leaves BLAS alone.
"""

from __future__ import annotations

import functools
import os
from contextlib import nullcontext

ENV_VAR = "SQP_ROBUST_BLAS_THREADS"


@functools.lru_cache(maxsize=1)
def _controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def blas_thread_limit():
    """A context manager limiting BLAS to ``SQP_ROBUST_BLAS_THREADS`` (default 1) threads."""
    try:
        limit = int(os.environ.get(ENV_VAR, "1"))
    except ValueError:
        limit = 1
    if limit <= 0:
        return nullcontext()
    try:
        return _controller().limit(limits=limit, user_api="blas")
    except ImportError:         # threadpoolctl is a dependency; tolerate its absence
        return nullcontext()


def limited_blas_threads(fn):
    """Decorator: run ``fn`` under :func:`blas_thread_limit`."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with blas_thread_limit():
            return fn(*args, **kwargs)
    return wrapper
