"""Build (once, cached) and load the C interior-point solver ``_ipm.c`` with gcc.

The shared library is never committed: it is compiled on first use into
``$PLANNETX_CACHE_DIR`` (default ``$XDG_CACHE_HOME/plannetx_ros`` or ``~/.cache/plannetx_ros``)
under a name derived from the source, the flags and the machine, so a changed source or another
CPU gets its own build. Concurrent first uses are safe (atomic rename).
"""
from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

log = logging.getLogger(__name__)

_SOURCE = Path(__file__).with_name("_ipm.c")
_FLAGS = ["-O3", "-march=native", "-fPIC", "-shared", "-std=c99", "-fno-math-errno",
          "-ffp-contract=fast"]   # FMA contraction (off under -std=c99): measured 4 % less C time
_LOCK = threading.Lock()
_LIB: ctypes.CDLL | None = None


class NativeSolverUnavailable(RuntimeError):
    """Raised when the C solver cannot be built (no compiler); callers may use the CasADi engine."""


def cache_dir() -> Path:
    env = os.environ.get("PLANNETX_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "plannetx_ros"


def _cpu_tag() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith(("model name", "flags")):
                    return line
    except OSError:
        pass
    return platform.processor()


def library_path() -> Path:
    src = _SOURCE.read_bytes()
    key = hashlib.sha256(src + " ".join(_FLAGS).encode() + platform.machine().encode()
                         + _cpu_tag().encode()).hexdigest()[:16]
    return cache_dir() / f"plx_ipm_{key}.so"


def _build(target: Path) -> None:
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        raise NativeSolverUnavailable("no C compiler (gcc/cc) found to build the interior-point solver")
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=target.parent)
    os.close(fd)
    cmd = [cc, *_FLAGS, "-o", tmp, str(_SOURCE), "-lm"]
    log.info("building interior-point solver: %s", " ".join(cmd))
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as exc:  # the compiler named by CC does not run
        os.unlink(tmp)
        raise NativeSolverUnavailable(f"cannot run the C compiler {cc!r}: {exc}") from None
    if proc.returncode != 0:
        os.unlink(tmp)
        raise NativeSolverUnavailable(f"compiling {_SOURCE.name} failed: {proc.stderr.strip()[:2000]}")
    os.replace(tmp, target)


def load() -> ctypes.CDLL:
    """The loaded library (built on first call)."""
    global _LIB
    with _LOCK:
        if _LIB is None:
            path = library_path()
            if not path.exists():
                _build(path)
            lib = ctypes.CDLL(str(path))
            lib.plx_solve.restype = ctypes.c_int
            vp = ctypes.c_void_p   # raw addresses (array.ctypes.data): cheaper per call than typed pointers
            lib.plx_solve.argtypes = ([ctypes.c_int] + [vp] * 8 + [ctypes.c_int, vp, ctypes.c_int, vp, ctypes.c_int]
                                      + [vp] * 8)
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
