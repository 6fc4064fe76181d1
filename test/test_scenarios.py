"""Synthetic scenarios (braking, speed-limit change up/down, cut-in) and the IDM."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.scenarios import (SCENARIO_KINDS, IdmParams, builtin_suite, idm_acceleration, make_scenario,
                                         parse_scenario)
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
