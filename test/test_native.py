"""The C libraries as a package ships them: the bindings match the header, the portable and the
optimised builds plan alike, the variant choice and the stale-build fallback, the golden plans, and
(slow) a `pip install .` / `setup.py build` that builds every variant into the install."""
from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from plannetx_ros.core import native
from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.planners import _native
from plannetx_ros.core.planners.mpc import MpcPlanner
from plannetx_ros.core.sampling import next_step_problem, sample_problem
from plannetx_ros.core.types import PlanningProblem

ROOT = Path(__file__).resolve().parents[1]
CFG = OcpConfig()
HAVE_CC = native.compiler() is not None
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler: no C library to check")


def _variants() -> list[str]:
    """The solver variants this CPU runs (the baseline, and the optimised one where the CPU has it), and
    the ASan/UBSan build under ``make check-native`` (PLANNETX_NATIVE_VARIANT=sanitize)."""
    lib = native.LIBRARIES["plx_ipm"]
    have = native.cpu_flags()
    out = [native.BASELINE] + [v for v in lib.variants if native.VARIANTS[v].cpu_flags <= have]
    return out + ["sanitize"] * (os.environ.get(native.VARIANT_ENV) == "sanitize")


@needs_cc
@pytest.mark.parametrize("variant", _variants())
def test_bindings_match_the_header(variant):
    """PlxCtx's size and field offsets and the layout constants equal _ipm.h's (plx_layout)."""
    lib = _native.load(variant)
    out = (ctypes.c_long * 64)()
    m = lib.plx_layout(out, 64)
    got = list(out[:m])
    fields = [f for f, _ in _native.PlxCtx._fields_]
    assert got[0] == ctypes.sizeof(_native.PlxCtx)
    assert got[1:1 + len(fields)] == [getattr(_native.PlxCtx, f).offset for f in fields]
    r, e = _native.ROWS, _native.EXTRAS
    assert got[1 + len(fields):] == [_native.N_BOUNDS, _native.N_ROWS, _native.N_EXTRA, _native.META, r["sigma"],
                                     r["brake"], r["gap"], r["zeta"], r["an_hi"], r["an_lo"], e["zeta"], e["zeta_a"]]


@needs_cc
@pytest.mark.parametrize("variant", [native.BASELINE] + [v for v in native.LIBRARIES["plx_rollout"].variants
                                                         if native.VARIANTS[v].cpu_flags <= native.cpu_flags()])
def test_rollout_context_matches_the_kernel(variant):
    """fast._PlanCtx (the roll-out kernel's plx_ctx mirrored in ctypes) has the C struct's size and offsets."""
    from plannetx_ros.core.learning import fast

    cdll = native.load("plx_rollout", variant)
    fn = cdll.plx_rollout_layout
    fn.restype, fn.argtypes = ctypes.c_int, [ctypes.c_void_p, ctypes.c_int]
    out = (ctypes.c_long * 64)()
    m = fn(out, 64)
    fields = [f for f, _ in fast._PlanCtx._fields_]
    assert list(out[:m]) == [ctypes.sizeof(fast._PlanCtx)] + [getattr(fast._PlanCtx, f).offset for f in fields]


def _plans(n: int) -> list[tuple]:
    """States, controls and iterations of n sampled problems (both samplers), cold then one warm MPC step."""
    planner = MpcPlanner(CFG)
    rng = np.random.default_rng(7)
    out = []
    for i in range(n):
        p, _ = sample_problem(rng, CFG, overspeed=bool(i % 2))
        planner.reset()
        a = planner.plan(p)
        b = planner.plan(next_step_problem(p, a.states, CFG.t_d))
        out += [(q.states, q.controls, q.status.iterations, q.status.crossing_stage) for q in (a, b)]
    return out


@needs_cc
@pytest.mark.skipif(len(_variants()) < 2, reason="this CPU runs only the baseline build")
def test_portable_and_optimised_solvers_plan_bit_identically(monkeypatch):
    """The baseline (SSE2) and x86-64-v3 (AVX2, FMA) builds compute the same plans bit for bit, with the
    same iteration counts: no FMA contraction, fixed-order sums (native.LIBRARIES)."""
    runs = {}
    for variant in _variants():
        monkeypatch.setenv(native.VARIANT_ENV, variant)
        runs[variant] = _plans(100)
    base, *others = runs.values()
    for other in others:
        for (xa, ua, ia, ka), (xb, ub, ib, kb) in zip(base, other):
            assert np.array_equal(xa, xb) and np.array_equal(ua, ub)
            assert (ia, ka) == (ib, kb)


GOLDEN = Path(__file__).resolve().parent / "data" / "golden_plans.npz"


@pytest.mark.parametrize("variant", _variants() if HAVE_CC else ["casadi"])
def test_the_mpc_reproduces_the_golden_plans(variant, monkeypatch):
    """Every plan of test/data/golden_plans.npz (benchmarks/golden_plans.py: sampled, standstill, limit
    changes, infeasible starts, a crash, a closed-loop chain; cold and warm) again: states and controls
    within 1e-9, the same IPM iterations, convex solves, crossing stages and statuses."""
    if variant == "casadi":
        pytest.skip("no C compiler: the golden plans pin the C solver")
    monkeypatch.setenv(native.VARIANT_ENV, variant)
    g = np.load(GOLDEN)
    assert int(g["horizon"]) == CFG.horizon
    planner = MpcPlanner(CFG)
    for i in range(len(g["x0"])):
        problem = PlanningProblem(x0=g["x0"][i], lead=g["lead"][i] if g["has_lead"][i] else None,
                                  speed_limit=tuple(g["limit"][i]))
        if g["reset"][i]:
            planner.reset()
        plan = planner.plan(problem)
        st = plan.status
        assert (st.iterations, st.convex_solves, st.crossing_stage) == \
            (g["iterations"][i], g["convex_solves"][i], g["crossing_stage"][i]), f"plan {i}"
        assert (st.solver_status, st.success, st.fallback_used, st.globally_optimal) == \
            (g["solver_status"][i], g["success"][i], g["fallback_used"][i], g["globally_optimal"][i]), f"plan {i}"
        np.testing.assert_allclose(plan.states, g["states"][i], rtol=0, atol=1e-9, err_msg=f"plan {i}")
        np.testing.assert_allclose(plan.controls, g["controls"][i], rtol=0, atol=1e-9, err_msg=f"plan {i}")


def test_variant_choice_and_bad_names(monkeypatch):
    """auto takes the best variant the CPU runs; baseline forces the portable one; a bad name or a level
    the CPU lacks is one ValueError naming the choices / what is missing."""
    lib = native.LIBRARIES["plx_ipm"]
    best = _variants()[-1 - (os.environ.get(native.VARIANT_ENV) == "sanitize")]
    monkeypatch.delenv(native.VARIANT_ENV, raising=False)
    assert native.choose_variant(lib) == best
    monkeypatch.setenv(native.VARIANT_ENV, "baseline")
    assert native.choose_variant(lib) == "baseline"
    monkeypatch.setenv(native.VARIANT_ENV, "turbo")
    with pytest.raises(ValueError, match="PLANNETX_NATIVE_VARIANT must be one of auto, baseline, x86-64-v3"):
        native.choose_variant(lib)
    missing = native.VARIANTS["x86-64-v4"].cpu_flags - native.cpu_flags()
    if missing:
        monkeypatch.setenv(native.VARIANT_ENV, "x86-64-v4")
        with pytest.raises(ValueError, match="this CPU cannot run it"):
            native.choose_variant(lib)


@needs_cc
def test_a_stale_build_is_not_used_and_the_fallback_builds_into_the_cache(tmp_path, monkeypatch):
    """A library whose sources changed after its build carries another build key: load() ignores it and
    builds the current source into the cache (what a source checkout never installed gets too)."""
    src = tmp_path / "src"
    src.mkdir()
    (src / "k.c").write_text("int plx_answer(void) { return 41; }\n")
    lib = native.Library("plx_k", str(src / "k.c"), (), ("-fPIC", "-shared", "-std=c99"), ())
    flags = native.build_flags(lib, native.BASELINE)
    built = native.compile_library(lib, flags, tmp_path / "pkg" / "plx_k.baseline.so")
    key = native.build_key(lib, flags)
    assert ctypes.CDLL(str(built)).plx_answer() == 41
    (src / "k.c").write_text("int plx_answer(void) { return 42; }\n")
    assert native.build_key(lib, flags) != key
    monkeypatch.setitem(native.LIBRARIES, "plx_k", lib)
    monkeypatch.setenv("PLANNETX_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(native.Library, "built_path", lambda self, variant, out_dir=None: built)
    cdll = native.load("plx_k", native.BASELINE)
    assert cdll.plx_answer() == 42
    assert Path(native.loaded_path(cdll)).parent == tmp_path / "cache"


def test_build_failure_is_one_clear_error(tmp_path, monkeypatch):
    """No compiler, or a compile error: NativeBuildError naming the library and the reason."""
    (tmp_path / "bad.c").write_text("this is not C\n")
    lib = native.Library("plx_bad", str(tmp_path / "bad.c"), (), ("-fPIC", "-shared"), ())
    if HAVE_CC:
        with pytest.raises(native.NativeBuildError, match="compiling plx_bad .* failed"):
            native.compile_library(lib, lib.flags, tmp_path / "bad.so")
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(native.NativeBuildError, match="cannot run the C compiler"):
        native.compile_library(lib, lib.flags, tmp_path / "bad.so")


def _copy_package(dst: Path) -> None:
    """The files setup.py packages (a clean copy: no built libraries, no caches)."""
    ignore = shutil.ignore_patterns("*.so", "__pycache__", "*.egg-info")
    for name in ("setup.py", "setup.cfg", "package.xml"):
        shutil.copy2(ROOT / name, dst / name)
    for name in ("plannetx_ros", "msg_adapters", "resource", "params", "launch"):
        shutil.copytree(ROOT / name, dst / name, ignore=ignore)


@pytest.mark.slow
@needs_cc
def test_pip_install_and_setup_build_put_every_variant_into_the_package(tmp_path):
    """`pip install .` (into a target folder) and colcon's `setup.py build` compile the baseline and the
    optimised variants into the installed package; the installed package loads them, no cache build."""
    src = tmp_path / "src"
    src.mkdir()
    _copy_package(src)
    target = tmp_path / "site"
    env = {**os.environ, "PLANNETX_REQUIRE_NATIVE": "1"}
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--disable-pip-version-check", "--target", str(target), str(src)],
                   check=True, env=env, cwd=tmp_path, timeout=300)
    names = {p.name for p in (target / "plannetx_ros" / "core").rglob("*.so")}
    assert {"plx_ipm.baseline.so", "plx_rollout.baseline.so"} <= names
    for stem, lib in native.LIBRARIES.items():
        assert {f"{stem}.{v}.so" for v in lib.variants if native.VARIANTS[v].cpu_flags <= native.cpu_flags()} <= names
    probe = ("import sys; from plannetx_ros.core.planners import _native; from plannetx_ros.core import native; "
             "print(native.loaded_path(_native.load())); print(native.loaded_path(_native.load('baseline')))")
    cache = tmp_path / "cache"
    out = subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True, text=True, cwd=tmp_path,
                         env={**os.environ, "PYTHONPATH": str(target), "PLANNETX_CACHE_DIR": str(cache)}).stdout
    assert all(Path(line).parent == target / "plannetx_ros" / "core" / "planners" for line in out.split())
    assert not cache.exists()
    # colcon (ament_python) runs `setup.py build`: the build tree gets the libraries as well
    subprocess.run([sys.executable, "setup.py", "-q", "build", "--build-base", str(tmp_path / "build")],
                   check=True, env=env, cwd=src, capture_output=True, timeout=300)
    built = {p.name for p in (tmp_path / "build").rglob("*.so")}
    assert {"plx_ipm.baseline.so", "plx_rollout.baseline.so"} <= built
