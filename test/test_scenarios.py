"""Synthetic scenarios (the built-in kinds and the benchmark kinds), the benchmark suite and the IDM."""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math

import numpy as np
import pytest

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.constraints import safety_distance
from plannetx_ros.core.scenarios import (
    ALL_KINDS,
    EXTRA_KINDS,
    SCENARIO_KINDS,
    IdmParams,
    builtin_suite,
    idm_acceleration,
    make_scenario,
    parse_scenario,
    suite_counts,
    synthetic_suite,
)
from plannetx_ros.core.scenarios.synthetic import TRAINING_KINDS, suite_accepts
from plannetx_ros.core.sim import ClosedLoopSim


@pytest.mark.parametrize("kind", SCENARIO_KINDS)
def test_seeded_named_and_deterministic(kind):
    a, b, c = make_scenario(kind, 3), make_scenario(kind, 3), make_scenario(kind, 4)
    assert a == b and a != c
    assert a.name == f"{kind}_3" and a.kind == kind and a.description
    assert 5.0 <= a.duration_s <= 8.0


def test_average_duration_is_the_papers():
    durations = [make_scenario(k, s).duration_s for k in SCENARIO_KINDS for s in range(25)]
    assert 6.1 < np.mean(durations) < 6.9


def test_kinds_have_their_features():
    cfg = OcpConfig()
    for seed in range(10):
        down = make_scenario("speed_limit_down", seed).speed_limit
        up = make_scenario("speed_limit_up", seed).speed_limit
        assert down.has_change and down.v_max_2 < down.v_max_1 <= cfg.v_max
        assert up.has_change and up.v_max_2 > up.v_max_1
        ego_v = make_scenario("speed_limit_down", seed).ego_x0[1]
        assert ego_v <= down.v_max_1  # starts feasible
        cut = make_scenario("cut_in", seed)
        cutter = [c for c in cut.cars if c.cut_in_time is not None]
        assert len(cutter) == 1 and cutter[0].lane == "adjacent"
        brk = make_scenario("braking", seed).cars[0]
        assert brk.v_des_schedule and brk.v_des_schedule[0][1] < brk.v0
        assert brk.idm.b_max <= -cfg.a_min


def test_invalid_names_and_seeds():
    with pytest.raises(ValueError, match="valid kinds: braking"):
        make_scenario("nope")
    with pytest.raises(ValueError, match="seed"):
        make_scenario("braking", -1)
    assert parse_scenario("cut_in_7") == make_scenario("cut_in", 7)
    assert parse_scenario("braking", 2) == make_scenario("braking", 2)
    with pytest.raises(ValueError, match="unknown scenario"):
        parse_scenario("cut_in_x")
    with pytest.raises(ValueError, match="names seed"):
        parse_scenario("cut_in_7", 3)
    assert [s.name for s in builtin_suite(2)][:2] == ["braking_0", "braking_1"]
    assert len(builtin_suite(2)) == 2 * len(SCENARIO_KINDS)


def test_idm():
    p = IdmParams(v_des=20.0, a_max=1.5, b_max=6.0)
    assert idm_acceleration(p, 0.0, 20.0) == pytest.approx(1.5)
    assert idm_acceleration(p, 20.0, 20.0) == pytest.approx(0.0, abs=1e-12)
    assert idm_acceleration(p, 25.0, 20.0) < 0
    assert idm_acceleration(p, 20.0, 20.0, gap=5.0, v_leader=0.0) == -6.0  # clipped at b_max
    far = idm_acceleration(p, 20.0, 30.0, gap=1e4, v_leader=20.0)
    near = idm_acceleration(p, 20.0, 30.0, gap=20.0, v_leader=20.0)
    assert near < far
    with pytest.raises(ValueError, match="IdmParams.b_max"):
        IdmParams(b_max=0.0)
    with pytest.raises(ValueError, match="IdmParams.v_des"):
        dataclasses.replace(p, v_des=-1.0)


def test_braking_lead_decelerates_and_cut_in_changes_the_lead():
    cfg = OcpConfig()
    sc = make_scenario("braking", 1)
    sim = ClosedLoopSim(sc, cfg)
    v0 = sim.observe().lead[0, 1]
    while not sim.done:
        sim.step(0.0)
    lead_v_end = sim._v[0]
    assert lead_v_end < v0 - 3.0
    sc = make_scenario("cut_in", 2)
    sim = ClosedLoopSim(sc, cfg)
    cutter = next(c for c in sc.cars if c.cut_in_time is not None)
    names = []
    while not sim.done:
        names.append(sim.observe().lead_name)
        sim.step(0.0)
    first = names.index("cut_in")
    assert abs(first * cfg.t_d - cutter.cut_in_time) <= cfg.t_d + 1e-9
    assert all(n != "cut_in" for n in names[:first])


# ------------------------------------------------------------------------------------------------ benchmark suite
def _canon(x):
    if dataclasses.is_dataclass(x):
        return {f.name: _canon(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, (list, tuple)):
        return [_canon(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_canon(v) for v in x.tolist()]
    if isinstance(x, (bool, np.bool_)) or x is None or isinstance(x, str):
        return x if not isinstance(x, np.bool_) else bool(x)
    return repr(float(x))


# sha256 of the canonical form of seeds 0..19: the built-in generators must not change (other tests, the
# demos and recorded bags depend on them).
BUILTIN_DIGESTS = {"braking": "b0c655b5d8df238e", "speed_limit_down": "1d87c0ce48029c22",
                   "speed_limit_up": "b6b8124a645bdb4d", "cut_in": "c8ccd692391fc1fc"}


def _digest(kind):
    return hashlib.sha256(json.dumps([_canon(make_scenario(kind, s)) for s in range(20)]).encode()).hexdigest()[:16]


@pytest.mark.parametrize("kind", SCENARIO_KINDS)
def test_builtin_generators_are_unchanged(kind):
    assert _digest(kind) == BUILTIN_DIGESTS[kind]


@pytest.mark.parametrize("kind", EXTRA_KINDS + TRAINING_KINDS)
def test_benchmark_kinds_are_seeded_named_and_parseable(kind):
    a, b, c = make_scenario(kind, 3), make_scenario(kind, 3), make_scenario(kind, 4)
    assert a == b and a != c and a.name == f"{kind}_3" and a.kind == kind and a.description
    assert parse_scenario(f"{kind}_3") == a and parse_scenario(kind, 5) == make_scenario(kind, 5)
    assert 5.0 <= a.duration_s <= 10.0


def test_benchmark_kinds_have_their_features():
    cfg = OcpConfig()
    for seed in range(15):
        low = make_scenario("speed_limit_low", seed).speed_limit
        assert low.has_change and 5.0 <= low.v_max_2 <= 9.0
        cs = make_scenario("close_start", seed)
        lead = cs.cars[0]
        assert cfg.d_min <= lead.s0 < safety_distance(cfg, cs.ego_x0[1], lead.v0)   # starts inside the distance
        ov = make_scenario("over_limit", seed)
        assert ov.ego_x0[1] > ov.speed_limit.v_max_1 + 0.5
        mc = make_scenario("multi_cut_in", seed)
        assert 2 <= len(mc.cars) <= 3 and all(c.recorded and c.lane == "adjacent" for c in mc.cars)
        entries = [float(c.track.t[np.argmax(c.track.in_ego_lane)]) for c in mc.cars]
        assert entries == sorted(entries)
        co = make_scenario("cut_out", seed)
        assert co.cars[0].cut_out_time is not None and co.cars[0].lane == "ego"
        it = make_scenario("idm_traffic", seed)
        assert 2 <= len(it.cars) <= 4 and all(not c.recorded and c.lane == "ego" for c in it.cars)


def test_close_follow_starts_inside_the_distance_behind_a_braking_lead_and_stays_out_of_the_suite():
    cfg = OcpConfig()
    outs = 0
    for seed in range(30):
        sc = make_scenario("close_follow", seed)
        lead = sc.cars[0]
        assert cfg.d_min <= lead.s0 < safety_distance(cfg, sc.ego_x0[1], lead.v0)
        assert lead.v_des_schedule and lead.v_des_schedule[0][1] < lead.v0   # it brakes
        outs += lead.cut_out_time is not None
    assert 5 < outs < 25                                                      # about half leave the lane
    assert "close_follow" not in ALL_KINDS and "close_follow" not in suite_counts(1540)
    with pytest.raises(ValueError, match="close_follow"):
        make_scenario("no_such_kind", 0)


def test_noisy_follow_lead_is_recorded_with_ngsim_like_acceleration():
    """A recorded lead whose s and v integrate its true motion while its recorded acceleration (what
    the prediction uses) carries NGSIM-like noise: mostly quiet, bursts to the +-3.41 m/s^2 clip."""
    from plannetx_ros.core.scenarios.synthetic import NGSIM_A_CLIP

    rec, leaves = [], 0
    for seed in range(200):
        sc = make_scenario("noisy_follow", seed)
        (lead,) = sc.cars
        tr = lead.track
        assert lead.recorded and lead.lane == "ego" and tr.t[0] == 0.0 and tr.t[-1] >= sc.duration_s - 1e-9
        assert np.all(np.diff(tr.s) >= -1e-12) and np.all(tr.v >= 0.0)
        # s and v integrate a motion whose accelerations are at most the lead's braking bound, 4 m/s^2
        dv = np.diff(tr.v) / np.diff(tr.t)
        assert dv.min() >= -4.0 - 1e-9 and dv.max() <= 1.2 + 1e-9
        np.testing.assert_allclose(np.diff(tr.s), (tr.v[:-1] + tr.v[1:]) / 2 * np.diff(tr.t), atol=1e-9)
        assert np.abs(tr.a).max() <= NGSIM_A_CLIP
        rec.append(np.abs(tr.a))
        leaves += not tr.in_ego_lane[-1]
    a = np.concatenate(rec)
    # the module docstring's figures (median 0.48 m/s^2, 8 % above 2.5 m/s^2, 3 % at the clip)
    assert 0.3 < np.median(a) < 0.7 and 0.05 < np.mean(a > 2.5) < 0.12 and 0.015 < np.mean(a == NGSIM_A_CLIP) < 0.05
    assert 40 < leaves < 100                                                   # about a third leave the lane
    assert "noisy_follow" not in ALL_KINDS and "noisy_follow" not in suite_counts(1540)


def test_stop_and_go_lead_stops_and_restarts():
    cfg = OcpConfig()
    for seed in range(5):
        sc = make_scenario("stop_and_go", seed)
        sim = ClosedLoopSim(sc, cfg)
        v = []
        while not sim.done:
            v.append(sim._v[0])
            sim.step(-2.0 if sim.observe().gap < 15.0 else 0.0)
        v = np.array(v)
        stop = int(np.argmax(v == 0.0))
        assert v[stop] == 0.0 and v[-1] > 0.5, sc.name          # standstill, then going again


def test_synthetic_suite_shares_names_and_duration():
    counts = suite_counts(1540)
    assert set(counts) == set(ALL_KINDS) and sum(counts.values()) == 1540 and set(counts.values()) == {140}
    assert sum(suite_counts(13).values()) == 13
    suite = synthetic_suite(1540)
    names = [s.name for s in suite]
    assert len(set(names)) == 1540
    assert 6.3 < np.mean([s.duration_s for s in suite]) < 6.8       # the paper's ~6.5 s
    assert [s.kind for s in suite[:len(ALL_KINDS)]] == list(ALL_KINDS)   # interleaved: a prefix covers every kind
    assert all(parse_scenario(n) == s for n, s in zip(names[::97], suite[::97]))
    assert synthetic_suite(30, seed=2) == synthetic_suite(30, seed=2)
    assert synthetic_suite(1540, limit=25) == suite[:25]
    assert all(suite_accepts(s) for s in suite)
    with pytest.raises(ValueError, match="n must be"):
        synthetic_suite(0)


def test_the_suite_skips_builtin_scenarios_with_an_unavoidable_outcome():
    # cut_in_9: the car cuts in 13 m ahead of an ego that accelerates on the free road; even full
    # jerk-limited braking hits it (measured with the MPC). The generator keeps it, the suite skips it.
    assert not suite_accepts(make_scenario("cut_in", 9))
    assert "cut_in_9" not in {s.name for s in synthetic_suite(1540)}
    assert suite_accepts(make_scenario("cut_in", 0)) and suite_accepts(make_scenario("braking", 9))
    assert math.isfinite(make_scenario("speed_limit_down", 0).speed_limit.s_change)
