"""Build (once, cached) and load the project's C libraries: the interior-point solver
(``planners/_ipm.c``) and the learned planners' roll-out kernel (``learning/rollout.c``).

The shared libraries are never committed: each is compiled on first use into :func:`cache_dir`
(``$PLANNETX_CACHE_DIR``, default ``$XDG_CACHE_HOME/plannetx_ros`` or ``~/.cache/plannetx_ros``) under
a name derived from the source, the flags and the machine, so a changed source or another CPU gets
its own build. Concurrent first uses are safe (the build goes to a temporary file, then an atomic
rename). The compiler is ``$CC``, else ``gcc``, else ``cc``.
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
from typing import Sequence

log = logging.getLogger(__name__)

_LOCK = threading.Lock()


class NativeBuildError(RuntimeError):
    """A C library cannot be built or loaded here (no compiler, a compile error, a failed load)."""


def cache_dir() -> Path:
    """Where built libraries are kept (see the module docstring)."""
    env = os.environ.get("PLANNETX_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "plannetx_ros"


def cpu_tag() -> str:
    """A line that identifies the CPU (its model name or flags): builds with ``-march=native`` differ per CPU."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith(("model name", "flags")):
                    return line
    except OSError:
        pass
    return platform.processor()


def compiler() -> str | None:
    """The C compiler to use, or None if there is none."""
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


def library_path(stem: str, source: str, flags: Sequence[str]) -> Path:
    """The cache path of library ``stem`` built from ``source`` (the C text) with ``flags``."""
    key = hashlib.sha256(source.encode() + " ".join(flags).encode() + platform.machine().encode()
                         + cpu_tag().encode()).hexdigest()[:16]
    return cache_dir() / f"{stem}_{key}.so"


def build_library(stem: str, source: str, flags: Sequence[str], libs: Sequence[str] = ("-lm",)) -> Path:
    """Compile ``source`` into the cache (unless already there) and return the library's path.

    NativeBuildError with the reason if there is no compiler or the compile fails.
    """
    target = library_path(stem, source, flags)
    with _LOCK:
        if target.exists():
            return target
        cc = compiler()
        if not cc:
            raise NativeBuildError(f"no C compiler (gcc/cc, or $CC) found to build {stem}")
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=target.parent) as tmpd:
            src = os.path.join(tmpd, f"{stem}.c")
            with open(src, "w", encoding="utf-8") as fh:
                fh.write(source)
            out = os.path.join(tmpd, f"{stem}.so")
            cmd = [cc, *flags, "-o", out, src, *libs]
            log.info("building %s: %s", stem, " ".join(cmd))
            try:
                proc = subprocess.run(cmd, capture_output=True, text=True)
            except OSError as exc:  # the compiler named by CC does not run
                raise NativeBuildError(f"cannot run the C compiler {cc!r}: {exc}") from None
            if proc.returncode != 0:
                raise NativeBuildError(f"compiling {stem} failed: {proc.stderr.strip()[:2000]}")
            os.replace(out, target)
    return target


def load_library(stem: str, source: str, flags: Sequence[str], libs: Sequence[str] = ("-lm",)) -> ctypes.CDLL:
    """The loaded library ``stem`` (built on first use); NativeBuildError if it cannot be built or loaded."""
    path = build_library(stem, source, flags, libs)
    try:
        return ctypes.CDLL(str(path))
    except OSError as exc:
        raise NativeBuildError(f"cannot load {path}: {exc}") from None
