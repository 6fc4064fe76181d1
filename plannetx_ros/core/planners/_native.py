"""Load the C interior-point solver ``_ipm.c`` (built once into the cache by :mod:`plannetx_ros.core.native`)
and declare its ctypes signatures. Used by :mod:`.convex` only.
"""
from __future__ import annotations

import ctypes
import logging
import threading
from pathlib import Path

from ..native import NativeBuildError, load_library
from ..native import library_path as _library_path

log = logging.getLogger(__name__)

_SOURCE = Path(__file__).with_name("_ipm.c")
FLAGS = ("-O3", "-march=native", "-fPIC", "-shared", "-std=c99", "-fno-math-errno",
         "-ffp-contract=fast")   # FMA contraction (off under -std=c99): measured 4 % less C time
_LOCK = threading.Lock()
_LIB: ctypes.CDLL | None = None


class NativeSolverUnavailable(NativeBuildError):
    """Raised when the C solver cannot be built (no compiler); callers may use the CasADi engine."""


def library_path() -> Path:
    """Where the built solver is cached."""
    return _library_path("plx_ipm", _SOURCE.read_text(encoding="utf-8"), FLAGS)


def load() -> ctypes.CDLL:
    """The loaded library (built on first call)."""
    global _LIB
    with _LOCK:
        if _LIB is None:
            try:
                lib = load_library("plx_ipm", _SOURCE.read_text(encoding="utf-8"), FLAGS)
            except NativeBuildError as exc:
                raise NativeSolverUnavailable(str(exc)) from None
            vp = ctypes.c_void_p   # raw addresses (array.ctypes.data): cheaper per call than typed pointers
            lib.plx_violation_sums.restype = ctypes.c_int
            lib.plx_violation_sums.argtypes = [ctypes.c_int, vp, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                               ctypes.c_double, ctypes.c_int, ctypes.c_double, vp]
            lib.plx_true_violation.restype = ctypes.c_double
            lib.plx_true_violation.argtypes = [ctypes.c_int, vp, vp, vp, ctypes.c_double, ctypes.c_double,
                                               ctypes.c_double, ctypes.c_int, ctypes.c_double]
            lib.plx_work_size.restype = ctypes.c_long
            lib.plx_work_size.argtypes = [ctypes.c_int]
            ci, cd = ctypes.c_int, ctypes.c_double
            lib.plx_convex.restype = ci
            lib.plx_convex.argtypes = [vp, ci, ci, ci, ci, cd, ci, vp]
            lib.plx_bnb.restype = ci
            lib.plx_bnb.argtypes = [vp, ci, ci, ci, ci, ci, ci, ci, vp]
            lib.plx_pool_size.restype = ctypes.c_long
            lib.plx_pool_size.argtypes = [ci]
            _LIB = lib
        return _LIB
