"""Pure unit tests of the ROS-free core: config, types, dynamics, prediction."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from plannetx_ros.core import dynamics
from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.prediction import predict_lead
from plannetx_ros.core.types import PlanningProblem, SpeedLimit

ROOT = Path(__file__).resolve().parents[1]


def test_defaults_equal_params_yaml():
    assert OcpConfig.from_yaml(ROOT / "params" / "ocp.yaml") == OcpConfig()


@pytest.mark.parametrize("field,value", [("horizon", 1), ("t_d", 0.0), ("gamma", 1.5), ("w_a", -1.0),
                                         ("v_min", -1.0), ("a_min", 1.0), ("j_max", float("nan")),
                                         ("d_min", 0.0), ("horizon", 2.5)])
def test_config_rejects_invalid_field_naming_it(field, value):
    with pytest.raises(ValueError, match=field):
        OcpConfig(**{field: value})


def test_config_unknown_field_lists_valid_ones():
    with pytest.raises(ValueError, match="valid fields"):
        OcpConfig.from_dict({"horizn": 30})


def test_config_hash_changes_with_content():
    assert OcpConfig().config_hash() == OcpConfig().config_hash()
    assert OcpConfig().config_hash() != OcpConfig(w_s=0.31).config_hash()


@pytest.mark.parametrize("t_d", [0.05, 0.2, 0.5])
def test_discretisation_equals_matrix_exponential(t_d):
    a_c = np.zeros((5, 5))
    for i in range(4):
        a_c[i, i + 1] = 1.0
    expm = scipy.linalg.expm(a_c * t_d)
    a_d, b_d = dynamics.discrete_matrices(t_d)
    np.testing.assert_allclose(a_d, expm[:4, :4], rtol=0, atol=1e-14)
    np.testing.assert_allclose(b_d, expm[:4, 4], rtol=0, atol=1e-14)


def test_numpy_and_casadi_renderings_agree(rng):
    f = dynamics.casadi_step(0.2)
    for _ in range(20):
        x, u = rng.normal(size=4) * 10, rng.normal() * 5
        np.testing.assert_allclose(np.array(f(x, u)).ravel(), dynamics.step(x, u, 0.2), atol=1e-12)


def test_rollout_matches_steps(rng):
    x0, us = rng.normal(size=4), rng.normal(size=30)
    xs = dynamics.rollout(x0, us, 0.2)
    x = x0
    for k, u in enumerate(us):
        x = dynamics.step(x, u, 0.2)
        np.testing.assert_allclose(xs[k + 1], x, atol=1e-12)


def test_lead_prediction_keeps_accel_then_coasts_and_never_reverses():
    p = predict_lead(10.0, 20.0, 1.0, 30, 0.2, 1.0)
    assert p.shape == (31, 3)
    np.testing.assert_allclose(p[5], [10 + 20 * 1.0 + 0.5, 21.0, 0.0])      # t = 1.0 s: end of accel
    np.testing.assert_allclose(p[10, 1], 21.0)
    np.testing.assert_allclose(p[10, 0], 10 + 20.5 + 21.0)
    b = predict_lead(10.0, 2.0, -4.0, 30, 0.2, 3.0)                          # stops after 0.5 s
    assert np.all(b[:, 1] >= 0) and np.all(np.diff(b[:, 0]) >= -1e-12)
    np.testing.assert_allclose(b[-1, 0], 10 + 2.0 * 0.5 - 0.5 * 4.0 * 0.25)
    assert b[-1, 2] == 0.0


def test_speed_limit_is_piecewise():
    sl = SpeedLimit(30.0, 20.0, 100.0)
    np.testing.assert_array_equal(sl.at([99.9, 100.0, 150.0]), [30.0, 20.0, 20.0])
    assert sl.has_change and not SpeedLimit(30.0, 30.0, 5.0).has_change
    assert not SpeedLimit(30.0, 20.0, math.inf).has_change


@pytest.mark.parametrize("kwargs,field", [
    ({"x0": [0, 1, 2]}, "x0"),
    ({"x0": [0, float("nan"), 0, 0]}, "x0"),
    ({"x0": [0, -1.0, 0, 0]}, "x0"),
    ({"x0": [0, 1, 0, 0], "lead": np.zeros((31, 2))}, "lead"),
    ({"x0": [0, 1, 0, 0], "lead": np.full((31, 3), np.inf)}, "lead"),
    ({"x0": [0, 1, 0, 0], "lead": np.c_[np.arange(31.0), -np.ones(31), np.zeros(31)]}, "lead"),
    ({"x0": [0, 1, 0, 0], "speed_limit": (30.0, -1.0, 5.0)}, "v_max_2"),
    ({"x0": [0, 1, 0, 0], "speed_limit": (float("nan"), 20.0, 5.0)}, "v_max_1"),
    ({"x0": [0, 1, 0, 0], "speed_limit": (30.0, 20.0, float("nan"))}, "s_change"),
    ({"x0": [0, 1, 0, 0], "speed_limit": (30.0,)}, "speed_limit"),
])
def test_problem_rejects_bad_input_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        PlanningProblem(**kwargs)


def test_core_imports_without_ros():
    code = ("import sys, importlib, pkgutil, plannetx_ros.core as c\n"
            "for m in pkgutil.walk_packages(c.__path__, 'plannetx_ros.core.'):\n"
            "    if '.learning' in m.name or m.name.endswith('learned'):\n"
            "        continue\n"
            "    importlib.import_module(m.name)\n"
            "bad = [n for n in sys.modules\n"
            "       if n.split('.')[0] in ('rclpy', 'rosbags', 'mcap', 'mcap_ros2') or n.endswith('_msgs')]\n"
            "print(bad); sys.exit(1 if bad else 0)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_core_sources_have_no_ros_imports():
    import re

    pat = re.compile(r"^\s*(import|from)\s+(rclpy|[a-z_]+_msgs|rosbags|mcap)\b", re.M)
    hits = [str(p) for p in (ROOT / "plannetx_ros" / "core").rglob("*.py") if pat.search(p.read_text())]
    assert hits == []


def test_native_solver_keeps_ieee_subnormals():
    """Loading our C code must not switch the process to flush-to-zero (as -ffast-math builds do)."""
    from plannetx_ros.core.planners import available_planners, make_planner
    from plannetx_ros.core.sampling import sample_problem

    problem, _ = sample_problem(np.random.default_rng(0), OcpConfig())
    mpc = make_planner("mpc")
    assert mpc.engine == "ipm"   # the C solver is loaded
    mpc.plan(problem)
    if "plannetx" in available_planners():   # its fused C roll-out kernel is compiled on first plan
        make_planner("plannetx").plan(problem)
    tiny = np.float64(2.2250738585072014e-308)   # smallest normal
    assert tiny / 4 > 0.0
