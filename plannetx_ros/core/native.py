"""The project's C libraries: the one definition of how they are built, and how one is picked and loaded.

Two libraries, each in a portable baseline build and optimised builds for newer x86-64 levels:

- ``plx_ipm`` (``planners/_ipm.c``, ``planners/_ipm.h``): the interior-point solver and the
  branch-and-bound. Compiled without FMA contraction and with fixed-order sums, so every build
  (baseline, x86-64-v3, any optimisation level) computes bit-identical plans and iteration counts.
- ``plx_rollout`` (``learning/rollout.c``): the learned planners' fused float32 roll-out
  (reassociated float32 sums: its builds agree to float32 rounding, not bit for bit).

Build time: ``setup.py`` calls :func:`build_all` (``pip install .``, ``pip install -e .`` and
``colcon build`` all run it), which compiles every variant the compiler accepts into the package,
next to the source: ``<stem>.<variant>.so``. An optimised variant the compiler rejects is skipped
(logged); the baseline must build. Each library embeds a build key (a hash of its sources and
flags, ``plx_build_key()``), so an in-place build older than its source is never used.

Run time: :func:`load` picks the best variant the CPU supports (``/proc/cpuinfo`` flags; other
systems get the baseline), or the one ``$PLANNETX_NATIVE_VARIANT`` names (``auto`` default,
``baseline`` forces the portable build, ``x86-64-v3``/``x86-64-v4`` an optimised one, ``sanitize`` an
ASan/UBSan build for ``make check-native``, which needs the sanitizer runtimes preloaded). Without a
current built library (a source checkout never installed, or a C file edited after the install) it
builds that variant into :func:`cache_dir` with the same build function (logged; ``pip install -e .``
rebuilds in place). The compiler is ``$CC``, else ``gcc``, else ``cc``.

This module imports only the standard library: ``setup.py`` loads it by path before anything is installed.
"""
from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path
from typing import Optional, Sequence

log = logging.getLogger(__name__)

_LOCK = threading.Lock()
CORE_DIR = Path(__file__).resolve().parent
VARIANT_ENV = "PLANNETX_NATIVE_VARIANT"
BASELINE = "baseline"


class NativeBuildError(RuntimeError):
    """A C library cannot be built or loaded here (no compiler, a compile error, a failed load)."""


@dataclasses.dataclass(frozen=True)
class Variant:
    """One build of a library: its compiler flags and the ``/proc/cpuinfo`` flags a CPU needs to run it."""

    name: str
    flags: tuple[str, ...]
    cpu_flags: frozenset[str] = frozenset()


_V3_CPU = frozenset({"avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave"})
VARIANTS: dict[str, Variant] = {
    BASELINE: Variant(BASELINE, ("-O3",)),   # the compiler's default target (x86-64: SSE2)
    "x86-64-v3": Variant("x86-64-v3", ("-O3", "-march=x86-64-v3"), _V3_CPU),
    "x86-64-v4": Variant("x86-64-v4", ("-O3", "-march=x86-64-v4"),
                         _V3_CPU | {"avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl"}),
}
SANITIZE_FLAGS = ("-O1", "-g", "-fsanitize=address,undefined", "-fno-omit-frame-pointer",
                  "-fno-sanitize-recover=undefined")


@dataclasses.dataclass(frozen=True)
class Library:
    """A shared library built from ``source`` (a path relative to ``core/``), the ``headers`` it
    includes (part of its build key), the ``flags`` of every build and the optimised ``variants``
    built besides the baseline (best first)."""

    stem: str
    source: str
    headers: tuple[str, ...]
    flags: tuple[str, ...]
    variants: tuple[str, ...]
    libs: tuple[str, ...] = ("-lm",)

    @property
    def source_path(self) -> Path:
        return CORE_DIR / self.source

    def sources_text(self) -> str:
        """The C source followed by its headers (what the build key hashes)."""
        return "".join((CORE_DIR / p).read_text(encoding="utf-8") for p in (self.source, *self.headers))

    def built_path(self, variant: str, out_dir: Optional[Path] = None) -> Path:
        """Where the build of ``variant`` lives in the package (or under ``out_dir``, same layout)."""
        rel = Path(self.source).parent / f"{self.stem}.{variant}.so"
        return (out_dir if out_dir is not None else CORE_DIR) / rel


_COMMON = ("-fPIC", "-shared", "-std=c99", "-fno-math-errno")
LIBRARIES: dict[str, Library] = {
    # no FMA contraction: the same roundings in every variant (and measured: no slower with x86-64-v3)
    "plx_ipm": Library("plx_ipm", "planners/_ipm.c", ("planners/_ipm.h",), _COMMON + ("-ffp-contract=off",),
                       ("x86-64-v3",)),
    # no -ffast-math: it links crtfastmath.o, which sets flush-to-zero for the whole process
    "plx_rollout": Library("plx_rollout", "learning/rollout.c", (),
                           _COMMON + ("-ffp-contract=fast", "-fassociative-math", "-fno-signed-zeros",
                                      "-fno-trapping-math"),
                           ("x86-64-v4", "x86-64-v3")),
}


def cache_dir() -> Path:
    """Where the development fallback builds go (``$PLANNETX_CACHE_DIR``, default
    ``$XDG_CACHE_HOME/plannetx_ros`` or ``~/.cache/plannetx_ros``)."""
    env = os.environ.get("PLANNETX_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "plannetx_ros"


def compiler() -> str | None:
    """The C compiler to use, or None if there is none."""
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


def build_flags(lib: Library, variant: str) -> tuple[str, ...]:
    """Every compiler flag of ``lib``'s build ``variant`` (``sanitize``: ASan/UBSan, no optimised ISA)."""
    if variant == "sanitize":
        return (*lib.flags, *SANITIZE_FLAGS)
    return (*lib.flags, *VARIANTS[variant].flags)


def build_key(lib: Library, flags: Sequence[str]) -> str:
    """Hash of the sources, the flags and the machine type: a library is current iff its key matches."""
    h = hashlib.sha256(lib.sources_text().encode() + "\0".join(flags).encode() + platform.machine().encode())
    return h.hexdigest()[:16]


def compile_library(lib: Library, flags: Sequence[str], target: Path, include_dir: Optional[Path] = None) -> Path:
    """Compile ``lib`` with ``flags`` into ``target`` (atomically: a temporary file, then a rename).

    The library gets ``const char *plx_build_key(void)`` (see :func:`build_key`); ``include_dir``: where
    its headers are (default: the source's folder). NativeBuildError
    with the compiler's message if there is no compiler or the compile fails.
    """
    cc = compiler()
    if not cc:
        raise NativeBuildError(f"no C compiler (gcc/cc, or $CC) found to build {lib.stem}")
    key = build_key(lib, flags)
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=f".{lib.stem}-") as tmpd:
        key_c = os.path.join(tmpd, "build_key.c")
        with open(key_c, "w", encoding="utf-8") as fh:
            fh.write(f'const char *plx_build_key(void) {{ return "{key}"; }}\n')
        out = os.path.join(tmpd, target.name)
        inc = str(include_dir or lib.source_path.parent)
        cmd = [cc, *flags, "-I", inc, "-o", out, str(lib.source_path), key_c, *lib.libs]
        log.info("building %s: %s", lib.stem, " ".join(cmd))
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as exc:  # the compiler named by CC does not run
            raise NativeBuildError(f"cannot run the C compiler {cc!r}: {exc}") from None
        if proc.returncode != 0:
            raise NativeBuildError(f"compiling {lib.stem} ({' '.join(flags)}) failed: {proc.stderr.strip()[:2000]}")
        os.replace(out, target)
    return target


def build_all(out_dir: Optional[Path] = None, jobs: Optional[int] = None) -> list[Path]:
    """Build every library's baseline and each optimised variant the compiler accepts into the package
    (``out_dir``: a build tree with the package's layout, e.g. setup.py's ``build_lib/plannetx_ros/core``),
    ``jobs`` compiles at a time (default: the CPUs). Returns the built files; NativeBuildError if a
    baseline fails."""
    from concurrent.futures import ThreadPoolExecutor

    todo = [(lib, v) for lib in LIBRARIES.values() for v in (BASELINE, *lib.variants)]

    def one(item: tuple[Library, str]) -> Optional[Path]:
        lib, variant = item
        try:
            return compile_library(lib, build_flags(lib, variant), lib.built_path(variant, out_dir))
        except NativeBuildError as exc:
            if variant == BASELINE:
                raise
            log.warning("%s: optimised variant %s not built (%s)", lib.stem, variant, str(exc).splitlines()[0])
            return None

    with ThreadPoolExecutor(max_workers=jobs or os.cpu_count() or 1) as pool:
        return [p for p in pool.map(one, todo) if p is not None]


def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags (``/proc/cpuinfo``; empty where there is none)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return frozenset(line.split(":", 1)[1].split())
    except OSError:
        pass
    return frozenset()


LEVELS = (BASELINE, "x86-64-v3", "x86-64-v4")   # the optimised variants, by the CPU they need


def choose_variant(lib: Library) -> str:
    """The variant of ``lib`` to load: the best one the CPU supports, up to the level
    ``$PLANNETX_NATIVE_VARIANT`` names (``auto``/unset: no limit; ``baseline``: the portable build;
    ``sanitize``: the ASan/UBSan build). ValueError for an unknown name or a level this CPU cannot run."""
    x86 = platform.machine().lower() in ("x86_64", "amd64")
    want = os.environ.get(VARIANT_ENV, "auto").strip() or "auto"
    choices = ("auto", *LEVELS, "sanitize")
    if want not in choices:
        raise ValueError(f"{VARIANT_ENV} must be one of {', '.join(choices)}, got {want!r}")
    if want == "sanitize":
        return want
    have = cpu_flags() if x86 else frozenset()
    runs = lambda v: v == BASELINE or (x86 and VARIANTS[v].cpu_flags <= have)  # noqa: E731
    if want != "auto" and not runs(want):
        missing = ", ".join(sorted(VARIANTS[want].cpu_flags - have)) if x86 else "an x86-64 CPU"
        raise ValueError(f"{VARIANT_ENV}={want}: this CPU cannot run it (missing {missing})")
    cap = LEVELS.index(want) if want != "auto" else len(LEVELS)
    return next((v for v in lib.variants if LEVELS.index(v) <= cap and runs(v)), BASELINE)


def _current(path: Path, key: str) -> Optional[ctypes.CDLL]:
    """The library at ``path`` if it exists and carries ``key``, else None."""
    if not path.exists():
        return None
    try:
        cdll = ctypes.CDLL(str(path))
        fn = cdll.plx_build_key
    except (OSError, AttributeError) as exc:
        log.warning("ignoring %s: %s", path, exc)
        return None
    fn.restype = ctypes.c_char_p
    return cdll if fn().decode() == key else None


def load(stem: str, variant: Optional[str] = None) -> ctypes.CDLL:
    """The loaded library ``stem`` (a key of :data:`LIBRARIES`) in ``variant`` (default :func:`choose_variant`).

    The package's build if it is current, else a build into :func:`cache_dir` (made on first use);
    NativeBuildError if it cannot be built or loaded, ValueError for a bad ``$PLANNETX_NATIVE_VARIANT``.
    """
    lib = LIBRARIES[stem]
    variant = variant or choose_variant(lib)
    flags = build_flags(lib, variant)
    key = build_key(lib, flags)
    with _LOCK:
        cdll = _current(lib.built_path(variant), key)
        if cdll is not None:
            log.debug("%s: loaded %s", stem, lib.built_path(variant))
            return cdll
        cached = cache_dir() / f"{stem}.{variant}_{key}.so"
        cdll = _current(cached, key)
        if cdll is None:
            level = logging.INFO if variant == "sanitize" else logging.WARNING
            log.log(level, "%s: no current installed build of variant %s (`pip install -e .` builds it in place); "
                    "building it into %s", stem, variant, cache_dir())
            compile_library(lib, flags, cached)
            try:
                cdll = ctypes.CDLL(str(cached))
            except OSError as exc:
                raise NativeBuildError(f"cannot load {cached}: {exc}") from None
        return cdll


def loaded_path(cdll: ctypes.CDLL) -> str:
    """The file a library returned by :func:`load` was loaded from."""
    return str(cdll._name)


def load_source(stem: str, source: str, variant: Optional[str] = None) -> ctypes.CDLL:
    """Another C text in place of library ``stem``'s source (A/B benchmarks of an older kernel), built
    with the same flags into :func:`cache_dir` and loaded; the package's headers stay includable."""
    lib = LIBRARIES[stem]
    variant = variant or choose_variant(lib)
    flags = build_flags(lib, variant)
    digest = hashlib.sha256(source.encode() + "\0".join(flags).encode()).hexdigest()[:16]
    src = cache_dir() / f"{stem}_ab_{digest}.c"
    src.parent.mkdir(parents=True, exist_ok=True)
    src.write_text(source, encoding="utf-8")
    other = dataclasses.replace(lib, stem=f"{stem}_ab", source=str(src), headers=())
    target = cache_dir() / f"{stem}_ab_{digest}.so"
    with _LOCK:
        if not target.exists():
            compile_library(other, flags, target, include_dir=lib.source_path.parent)
    try:
        return ctypes.CDLL(str(target))
    except OSError as exc:
        raise NativeBuildError(f"cannot load {target}: {exc}") from None
