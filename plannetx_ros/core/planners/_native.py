"""ctypes bindings of the C interior-point solver ``_ipm.c`` (its interface: ``_ipm.h``), the one place they
are declared: the layout constants, the context struct :class:`PlxCtx` and the function signatures.
``test_native.py`` checks them against the library's ``plx_layout()``. Used by :mod:`.convex` and :mod:`.mpc`.
The library is built at install time and picked per CPU by :mod:`plannetx_ros.core.native`.
"""
from __future__ import annotations

import ctypes
import logging
import threading

from .. import native
from ..native import NativeBuildError

log = logging.getLogger(__name__)

STEM = "plx_ipm"
# _ipm.h's enums
N_BOUNDS = 8        # PLX_NB: bound columns per stage [v_hi, v_lo, a_hi, a_lo, j_hi, j_lo, s_hi, s_lo]
N_ROWS = 21         # PLX_NR: rows per stage
N_EXTRA = 10        # PLX_NE: extra variables per stage: 8 L1 slacks, zeta (distance), zetaA (terminal)
META = 12           # PLX_META: doubles of a solve's meta record
ROWS = {"sigma": 8, "brake": 16, "gap": 17, "zeta": 18, "an_hi": 19, "an_lo": 20}   # PLX_ROW_*
EXTRAS = {"zeta": 8, "zeta_a": 9}   # PLX_E_*
BNB_OUT = 9         # doubles of plx_bnb's out record

_vp, _ci, _cd, _cl = ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_long


class PlxCtx(ctypes.Structure):
    """``plx_ctx`` of _ipm.h: the addresses of a ConvexOcp's arrays (raw ``void*``: the arrays are numpy's)."""

    _fields_ = [(name, _vp) for name in ("A", "B", "x0", "wa", "wj", "wu", "ws", "scal", "bnd", "lead", "U", "E",
                                         "T", "L", "X", "work", "act", "base", "lim", "opt", "pool")]


# name: (restype, argtypes); raw addresses (array.ctypes.data) are cheaper per call than typed pointers
SIGNATURES: dict[str, tuple] = {
    "plx_work_size": (_cl, [_ci]),
    "plx_pool_size": (_cl, [_ci]),
    "plx_convex": (_ci, [_vp, _ci, _ci, _ci, _ci, _cd, _ci, _vp]),
    "plx_bnb": (_ci, [_vp, _ci, _ci, _ci, _ci, _ci, _ci, _ci, _vp]),
    "plx_violation_sums": (_ci, [_ci, _vp, _cd, _cd, _cd, _cd, _ci, _cd, _vp]),
    "plx_true_violation": (_cd, [_ci, _vp, _vp, _vp, _cd, _cd, _cd, _ci, _cd]),
    "plx_layout": (_ci, [_vp, _ci]),
}

_LOCK = threading.Lock()
_LIBS: dict[str, ctypes.CDLL] = {}


class NativeSolverUnavailable(NativeBuildError):
    """Raised when the C solver cannot be built or loaded (no compiler); callers may use the CasADi engine."""


def bind(cdll: ctypes.CDLL) -> ctypes.CDLL:
    """Declare :data:`SIGNATURES` on a loaded build of the solver; returns it."""
    for name, (res, args) in SIGNATURES.items():
        fn = getattr(cdll, name)
        fn.restype, fn.argtypes = res, args
    return cdll


def load(variant: str | None = None) -> ctypes.CDLL:
    """The solver library in ``variant`` (default: the one :func:`native.choose_variant` picks), bound,
    loaded once per process and variant. NativeSolverUnavailable if it can be neither found nor built."""
    variant = variant or native.choose_variant(native.LIBRARIES[STEM])
    with _LOCK:
        if variant not in _LIBS:
            try:
                _LIBS[variant] = bind(native.load(STEM, variant))
            except NativeBuildError as exc:
                raise NativeSolverUnavailable(str(exc)) from None
            log.debug("%s %s: %s", STEM, variant, native.loaded_path(_LIBS[variant]))
        return _LIBS[variant]
