"""Thread limits of the numerical libraries, applied by the entry points (``plannetx-ros``, the nodes),
never at import time.

The planners are single-threaded: OpenBLAS worker threads that spin after every small numpy call
steal the second core of a small machine (measured on the 2-core development machine). An explicit
``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS`` in the environment is respected.
"""
from __future__ import annotations

import logging
import os
import sys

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


def limit_torch_threads(n: int = 1) -> bool:
    """Set torch's intra-op threads to ``n`` if torch is already imported in this process (this never
    imports it), unless the environment sets a thread count; returns True if torch now uses ``n``.

    torch defaults to one thread per core; for the planners' small tensors the second thread only
    waits and steals the core another process needs (the int8 backend planned in ~40 ms with one
    thread and 130-150 ms with two on the loaded 2-core development machine).
    """
    torch = sys.modules.get("torch")
    if torch is None or any(os.environ.get(name) for name in _ENV):
        return False
    if torch.get_num_threads() != int(n):
        torch.set_num_threads(int(n))
    return True
