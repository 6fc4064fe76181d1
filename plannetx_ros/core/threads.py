"""Thread limits of the numerical libraries, applied by the entry points (``plannetx-ros``, the nodes),
never at import time.

The planners are single-threaded: OpenBLAS worker threads that spin after every small numpy call
steal the second core of a small machine (measured on the 2-core development machine). An explicit
``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS`` in the environment is respected.
"""
from __future__ import annotations

import logging
import os

log = logging.getLogger(__name__)

_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
_LIMITER = None


def limit_blas_threads(n: int = 1) -> bool:
    """Limit the BLAS libraries loaded in this process to ``n`` threads (threadpoolctl), unless the
    environment sets a thread count; returns True if a limit was applied."""
    global _LIMITER
    if any(os.environ.get(name) for name in _ENV):
        return False
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: without it BLAS keeps its own default
        log.debug("threadpoolctl not installed; BLAS threads not limited")
        return False
    import numpy  # noqa: F401  (the BLAS it loads is what gets limited)

    _LIMITER = threadpool_limits(limits=int(n), user_api="blas")
    return True
