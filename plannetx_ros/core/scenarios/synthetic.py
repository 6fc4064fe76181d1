"""Seeded generators of the closed-loop scenarios: the paper's synthetic kinds and the harder ones the
benchmark adds.

Built-in kinds (``SCENARIO_KINDS``; paper section 4, "Closed-loop performance"), unchanged generators:

- ``braking``: an IDM lead ahead whose desired speed drops at a sampled time, so it decelerates
  (up to a sampled braking bound of 2..5 m/s^2, never beyond the ego's ``|a_min|``).
- ``speed_limit_down`` / ``speed_limit_up``: the limit changes at a sampled position ahead;
  with probability 1/2 an IDM lead (which obeys the limits) drives ahead.
- ``cut_in``: a car in the adjacent lane at a uniformly sampled speed enters the ego lane in front
  of the ego at a sampled time, becoming the new lead; optionally a farther lead ahead.

Benchmark kinds (``EXTRA_KINDS``):

- ``speed_limit_low``: ego at 12..22 m/s, the limit drops to 5..9 m/s at a position 1.1..1.8 x the
  distance a 3 m/s^2 stop to the new limit needs; an IDM lead obeying the limits with probability 1/2.
- ``cut_out``: an ego-lane lead 1..2 s ahead at 0.7..1 x the ego's speed leaves the lane at 0.5..3 s;
  with probability 1/2 a farther car (30..70 m beyond, 0.5..1 x the ego's speed) becomes the lead,
  else none (the road is free).
- ``stop_and_go``: a lead at 5..10 m/s brakes at 2..4.5 m/s^2 from 0.3..1 s to standstill, stands for
  0.5..1.5 s and restarts towards 6..12 m/s; the duration covers the restart plus 2.5 s.
- ``close_start``: the ego starts at 0.4..0.85 x the safety distance behind a lead at constant speed
  (ego 10..28 m/s, lead the ego's speed -2..+2 m/s).
- ``over_limit``: the ego starts 1..5 m/s above a 10..30 m/s limit; with probability 1/2 the limit
  drops further (to 0.5..0.9 x) 60..120 m ahead; an IDM lead 50..100 m ahead with probability 1/2.
- ``multi_cut_in``: 2 or 3 cars, one after the other (1..2 s apart, the first at 0.5..1.5 s), cut
  into the gap in front of the ego, each closer than the last; recorded constant-speed tracks
  (non-reactive, 0.7..1 x the ego's speed); the speed limit is the ego's start speed.
- ``idm_traffic``: a platoon of 2..4 IDM cars ahead in the ego lane (braking bound 3..4.5 m/s^2)
  whose head changes its desired speed to 0.4..1.2 x the ego's speed at 0.5..3 s.

Training kinds (``TRAINING_KINDS``: for ``plannetx-ros aggregate --kinds``, not in the benchmark suite,
so the suite's figures stay comparable):

- ``close_follow``: recorded highway traffic's common start: the ego 0.35..0.85 x the safety
  distance behind a lead (ego 6..28 m/s, lead -2..+1 m/s of it) that brakes to 0.3..0.9 x its speed
  (up to 1.5..4 m/s^2) from 0..1.5 s, and with probability 1/2 leaves the lane at 1..4 s (then a
  farther car leads with probability 1/2, else the road is free).
- ``noisy_follow``: recorded highway traffic's measured lead acceleration. The ego 0.35..1.5 x the
  safety distance behind a recorded lead (ego 4..28 m/s, lead -3..+1 m/s of it) whose true motion
  holds accelerations for 0.5..2.5 s each (gentle, +-0.5 m/s^2, or up to -b..1.2 m/s^2 with b
  1.5..4; stopping at v = 0), and whose recorded acceleration, the one the prediction uses, is the
  true one plus a noise of quiet stretches and bursts clipped to +-3.41 m/s^2, NGSIM's clip (over
  300 seeds: median |a| 0.48 m/s^2, 8 % of the samples above 2.5 m/s^2, 3 % at the clip; the
  recorded cars of the shared US-101 files as the loader reads them: 0.09, 10 %, 5.5 %); with
  probability 1/3 the lead leaves the lane at 1..4 s.

Every generated scenario is checked to leave a collision avoidable: where a car enters the ego's path
(start, cut-in, cut-out revealing a car) the ego, reacting one step t_d later with full jerk-limited
braking, keeps >= ``AVOID_MARGIN_M`` to it (assuming the ego kept its start speed, the worst case under
the kinds' speed limits); a sample that fails is redrawn.

Positions are along the lane in m (road frame), the ego's ``s`` is its front bumper, a car's ``s0``
its rear bumper. Durations are uniform in [5, 8] s (mean 6.5 s, the paper's average) except
``stop_and_go``. :func:`synthetic_suite` draws the benchmark suite, ``SUITE_SHARES`` gives the kinds'
shares (equal: 1/11 each, 140 of the paper's 1540).
"""
from __future__ import annotations

import zlib
from typing import Optional

import numpy as np

from ..config import OcpConfig
from ..constraints import safety_distance
from ..types import SpeedLimit
from .idm import IdmParams
from .scenario import RecordedTrack, Scenario, TrafficCar

SCENARIO_KINDS: tuple[str, ...] = ("braking", "speed_limit_down", "speed_limit_up", "cut_in")
EXTRA_KINDS: tuple[str, ...] = ("speed_limit_low", "cut_out", "stop_and_go", "close_start", "over_limit",
                                "multi_cut_in", "idm_traffic")
ALL_KINDS: tuple[str, ...] = SCENARIO_KINDS + EXTRA_KINDS
TRAINING_KINDS: tuple[str, ...] = ("close_follow", "noisy_follow")
GENERATED_KINDS: tuple[str, ...] = ALL_KINDS + TRAINING_KINDS  # what make_scenario draws
SUITE_SHARES: dict[str, float] = {k: 1.0 / len(ALL_KINDS) for k in ALL_KINDS}
AVOID_MARGIN_M = 1.0  # m: the gap a reacting, fully braking ego keeps in every generated scenario


def _rng(kind: str, seed: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), zlib.crc32(kind.encode())])


def make_scenario(kind: str, seed: int = 0, cfg: Optional[OcpConfig] = None) -> Scenario:
    """The scenario ``kind`` (one of ``ALL_KINDS`` or ``TRAINING_KINDS``) for ``seed`` (int >= 0);
    deterministic."""
    if kind not in GENERATED_KINDS:
        raise ValueError(f"unknown scenario kind {kind!r}; valid kinds: {', '.join(GENERATED_KINDS)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"scenario seed must be an int >= 0, got {seed!r}")
    cfg = cfg or OcpConfig()
    rng = _rng(kind, int(seed))
    if kind in EXTRA_KINDS or kind in TRAINING_KINDS:
        return _make_extra(kind, int(seed), rng, cfg)
    duration = float(np.round(rng.uniform(5.0, 8.0), 1))
    v_top = min(33.0, cfg.v_max)
    b_max = min(5.0, -cfg.a_min)
    if kind == "braking":
        v0 = rng.uniform(15.0, 28.0)
        v_lead = float(np.clip(v0 + rng.uniform(-2.0, 2.0), 5.0, v_top))
        gap = cfg.d_min + v0 * rng.uniform(1.2, 2.2)
        idm = IdmParams(v_des=v_lead, b_max=rng.uniform(2.0, b_max), b_comf=3.0)
        t_b = rng.uniform(0.5, 2.0)
        lead = TrafficCar("lead", s0=gap, v0=v_lead, idm=idm,
                          v_des_schedule=((t_b, v_lead * rng.uniform(0.1, 0.5)),), obeys_speed_limit=False)
        cars: tuple[TrafficCar, ...] = (lead,)
        limit = SpeedLimit(v_top, v_top)
        desc = f"lead {gap:.0f} m ahead at {v_lead:.1f} m/s brakes (<= {idm.b_max:.1f} m/s^2) from t={t_b:.1f} s"
    elif kind in ("speed_limit_down", "speed_limit_up"):
        if kind == "speed_limit_down":
            v0 = rng.uniform(20.0, 30.0)
            v1 = min(v_top, v0 + rng.uniform(0.0, 3.0))
            v2 = rng.uniform(8.0, v0 - 6.0)
            s_change = rng.uniform(40.0, 110.0)
        else:
            v0 = rng.uniform(8.0, 18.0)
            v1 = min(v_top, v0 + rng.uniform(0.0, 2.0))
            v2 = rng.uniform(v1 + 6.0, v_top)
            s_change = rng.uniform(10.0, 60.0)
        limit = SpeedLimit(v1, v2, s_change)
        cars = ()
        if rng.uniform() < 0.5:
            gap = rng.uniform(60.0, 110.0)
            v_l = min(v1, rng.uniform(0.8, 1.0) * v1)
            cars = (TrafficCar("lead", s0=gap, v0=v_l, idm=IdmParams(v_des=v_top)),)
        desc = f"speed limit {v1:.1f} -> {v2:.1f} m/s at s={s_change:.0f} m" + (", IDM lead ahead" if cars else "")
    else:  # cut_in
        v0 = rng.uniform(15.0, 28.0)
        t_cut = rng.uniform(0.5, 2.0)
        while True:  # sample until the gap at the cut-in is positive with a margin (crash not inevitable)
            v_c = rng.uniform(0.6, 1.0) * v0
            gap0 = rng.uniform(15.0, 45.0)
            if gap0 + (v_c - v0) * t_cut >= cfg.d_min + 8.0:
                break
        cutter = TrafficCar("cut_in", s0=gap0, v0=v_c, idm=IdmParams(v_des=v_c), lane="adjacent",
                            cut_in_time=t_cut, obeys_speed_limit=False)
        cars = (cutter,)
        if rng.uniform() < 0.5:
            cars = (TrafficCar("lead", s0=gap0 + rng.uniform(40.0, 80.0), v0=v0, idm=IdmParams(v_des=v0),
                               obeys_speed_limit=False),) + cars
        limit = SpeedLimit(v_top, v_top)
        desc = f"car at {v_c:.1f} m/s cuts in {gap0:.0f} m ahead at t={t_cut:.1f} s"
    return Scenario(name=f"{kind}_{int(seed)}", kind=kind, seed=int(seed), duration_s=duration,
                    ego_x0=(0.0, float(v0), 0.0, 0.0), cars=cars, speed_limit=limit, description=desc)


def parse_scenario(name: str, seed: Optional[int] = None, cfg: Optional[OcpConfig] = None) -> Scenario:
    """``"braking"`` (with ``seed``, default 0) or ``"braking_3"`` (seed in the name) -> Scenario."""
    kinds = GENERATED_KINDS
    if name in kinds:
        return make_scenario(name, 0 if seed is None else seed, cfg)
    kind, _, tail = name.rpartition("_")
    if kind in kinds and tail.isdigit():
        if seed is not None and seed != int(tail):
            raise ValueError(f"scenario {name!r} names seed {tail} but seed={seed} was given")
        return make_scenario(kind, int(tail), cfg)
    raise ValueError(f"unknown scenario {name!r}; valid: {', '.join(kinds)} (optionally '_<seed>')")


def builtin_suite(n_per_kind: int = 1, seed: int = 0, cfg: Optional[OcpConfig] = None) -> list[Scenario]:
    """``n_per_kind`` scenarios of every kind, seeds ``seed .. seed + n_per_kind - 1``."""
    return [make_scenario(k, seed + i, cfg) for k in SCENARIO_KINDS for i in range(n_per_kind)]


def _braking_margin(cfg: OcpConfig, gap: float, v_ego: float, v_other: float, a_other: float = 0.0,
                    a_ego: float = 0.0, horizon_s: float = 15.0) -> float:
    """Smallest bumper gap [m] when the ego (at ``v_ego`` [m/s], acceleration ``a_ego`` [m/s^2]) keeps its
    acceleration for one step t_d and then brakes with jerk ``j_min`` down to ``a_min`` until standstill,
    behind a car ``gap`` [m] ahead at ``v_other`` [m/s] with constant acceleration ``a_other`` [m/s^2]
    (neither below v = 0)."""
    dt = 0.005
    t = np.arange(0.0, horizon_s + dt, dt)
    a_e = np.where(t < cfg.t_d, a_ego, np.maximum(a_ego + cfg.j_min * (t - cfg.t_d), cfg.a_min))
    v_e = np.maximum(v_ego + np.concatenate(([0.0], np.cumsum(0.5 * (a_e[1:] + a_e[:-1]) * dt))), 0.0)
    v_o = np.maximum(v_other + a_other * t, 0.0)
    rel = np.concatenate(([0.0], np.cumsum(0.5 * ((v_o - v_e)[1:] + (v_o - v_e)[:-1]) * dt)))
    return float(gap + rel.min())


def _braking_distance(cfg: OcpConfig, v_from: float, v_to: float, reaction_s: float = 0.0) -> float:
    """Distance [m] an ego at ``v_from`` [m/s] (a = 0) needs to reach ``v_to`` with jerk-limited full
    braking (``reaction_s`` [s] at constant speed, then ``j_min`` down to ``a_min``)."""
    if v_from <= v_to:
        return 0.0
    dt = 0.005
    t = np.arange(0.0, 30.0, dt)
    a = np.where(t < reaction_s, 0.0, np.maximum(cfg.j_min * (t - reaction_s), cfg.a_min))
    v = v_from + np.concatenate(([0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * dt)))
    i = int(np.argmax(v <= v_to))
    return float(np.sum(0.5 * (v[1:i + 1] + v[:i]) * dt))


# The suite's acceptance of built-in scenarios (their generators stay as they are, others depend on them):
# the built-in cut_in check assumes an ego at constant speed, but an ego on a free road accelerates
# (the MPC at ~1.2 m/s^2) and cannot brake out of that in time for a close cut-in; the built-in
# speed_limit_down can place a drop nearer than full braking from v_max_1 needs.
SUITE_EGO_ACCEL = 1.5  # m/s^2: the free-road acceleration an ego may have when a car cuts in


def suite_accepts(sc: Scenario, cfg: Optional[OcpConfig] = None) -> bool:
    """Whether :func:`synthetic_suite` takes the scenario: a ``cut_in`` whose cut-in an ego that
    accelerated at ``SUITE_EGO_ACCEL`` since the start survives with >= ``AVOID_MARGIN_M`` (full
    jerk-limited braking one step t_d after the cut-in), a ``speed_limit_down`` whose drop is reachable
    from the start speed with full braking (2 m margin; the drop is known from the start); every other
    scenario."""
    cfg = cfg or OcpConfig()
    v0 = sc.ego_x0[1]
    if sc.kind == "cut_in":
        c = next(car for car in sc.cars if car.cut_in_time is not None)
        t = c.cut_in_time
        assert t is not None  # the car was picked for having one
        v_e = min(v0 + SUITE_EGO_ACCEL * t, sc.speed_limit.v_max_1)
        s_e = v0 * t + 0.5 * (v_e - v0) * t
        gap = c.s0 + c.v0 * t - s_e
        return gap > 0 and _braking_margin(cfg, gap, v_e, c.v0, a_ego=SUITE_EGO_ACCEL) >= AVOID_MARGIN_M
    if sc.kind == "speed_limit_down":
        lim = sc.speed_limit
        return _braking_distance(cfg, v0, lim.v_max_2) <= lim.s_change - 2.0
    return True


def _start_inside(cfg: OcpConfig, rng: np.random.Generator, v_range: tuple[float, float],
                  dv_range: tuple[float, float], frac_range: tuple[float, float],
                  brake: Optional[tuple[float, float]] = None) -> tuple[float, float, float, float, float]:
    """A start inside the safety distance that a reacting ego survives: ego speed v0 [m/s] uniform in
    ``v_range``, lead speed v0 + uniform ``dv_range`` (>= 3 m/s), gap = uniform ``frac_range`` x the
    safety distance (>= d_min), with ``brake``: the lead's braking b [m/s^2] uniform in it, which the
    ego learns of one step later (``_braking_margin`` with the lead at -b), else b = 0; redrawn until
    the margin is >= ``AVOID_MARGIN_M``. Returns (v0, v_lead, safety distance, gap, b)."""
    while True:
        v0 = rng.uniform(*v_range)
        v_l = max(3.0, v0 + rng.uniform(*dv_range))
        need = safety_distance(cfg, v0, v_l)
        gap = need * rng.uniform(*frac_range)
        b = rng.uniform(*brake) if brake is not None else 0.0
        if gap >= cfg.d_min and _braking_margin(cfg, gap, v0, v_l, a_other=-b) >= AVOID_MARGIN_M:
            return float(v0), float(v_l), float(need), float(gap), float(b)


def _constant_track(s0: float, v: float, t_end: float, t_lane: Optional[float], into_lane: bool) -> RecordedTrack:
    """A recorded constant-speed track sampled every 0.1 s over [0, t_end]; in the ego lane from
    ``t_lane`` on (``into_lane``) or never."""
    t = np.round(np.arange(0.0, t_end + 0.05, 0.1), 10)
    lane = (t >= t_lane - 1e-9) if (into_lane and t_lane is not None) else np.zeros(t.shape, bool)
    return RecordedTrack(t=t, s=s0 + v * t, v=np.full(t.shape, v), a=np.zeros(t.shape), in_ego_lane=lane)


NGSIM_A_CLIP = 3.41   # m/s^2: NGSIM's recorded accelerations are clipped at 11.2 ft/s^2


def _noisy_track(rng: np.random.Generator, s0: float, v0: float, t_end: float, b: float,
                 t_leave: Optional[float]) -> RecordedTrack:
    """A recorded lead sampled every 0.1 s over [0, t_end]. Its true accelerations are held 0.5..2.5 s
    each, gentle (uniform in +-0.5 m/s^2) with probability 0.6, else uniform in [-b, 1.2] m/s^2 (the
    car stops at v = 0 rather than reverse); s and v integrate them exactly. The recorded ``a`` is
    the true one plus a noise that switches between a quiet regime (AR(1), correlation 0.8 per
    sample, standard deviation 0.1) and bursts (standard deviation 2.5; entered with probability
    0.04 and left with 0.2 per sample), clipped to ``NGSIM_A_CLIP``: in the NGSIM recordings a few
    per cent of the samples sit at the clip and most are quiet (figures in the module docstring).
    In the ego lane until ``t_leave`` (None: all along)."""
    dt = 0.1
    t = np.round(np.arange(0.0, t_end + 0.05, dt), 10)
    m = t.shape[0]
    a_true = np.empty(m)
    k = 0
    while k < m:
        n = max(1, int(round(rng.uniform(0.5, 2.5) / dt)))
        a_true[k:k + n] = rng.uniform(-0.5, 0.5) if rng.uniform() < 0.6 else rng.uniform(-b, 1.2)
        k += n
    s, v = np.empty(m), np.empty(m)
    s[0], v[0] = s0, v0
    for i in range(1, m):
        if v[i - 1] + a_true[i - 1] * dt < 0.0:   # stops within the sample: stands still
            a_true[i - 1] = -v[i - 1] / dt
        a = a_true[i - 1]
        s[i] = s[i - 1] + v[i - 1] * dt + 0.5 * a * dt * dt
        v[i] = max(0.0, v[i - 1] + a * dt)
    if v[-1] == 0.0:
        a_true[-1] = 0.0
    rho, noise, e, burst = 0.8, np.empty(m), 0.0, False
    for i in range(m):
        burst = rng.uniform() < (0.8 if burst else 0.04)
        e = rho * e + np.sqrt(1.0 - rho * rho) * (2.5 if burst else 0.1) * rng.standard_normal()
        noise[i] = e
    a_rec = np.clip(a_true + noise, -NGSIM_A_CLIP, NGSIM_A_CLIP)
    lane = t < t_leave - 1e-9 if t_leave is not None else np.ones(m, bool)
    return RecordedTrack(t=t, s=s, v=v, a=a_rec, in_ego_lane=lane)


def _make_extra(kind: str, seed: int, rng: np.random.Generator, cfg: OcpConfig) -> Scenario:
    """The benchmark kinds (``EXTRA_KINDS``) and the training kinds (``TRAINING_KINDS``; parameter ranges
    in the module docstring)."""
    duration = float(np.round(rng.uniform(5.0, 8.0), 1))
    v_top = min(33.0, cfg.v_max)
    b_max = min(4.5, -cfg.a_min)
    d_min = cfg.d_min
    cars: tuple[TrafficCar, ...] = ()
    if kind == "speed_limit_low":
        v0 = rng.uniform(12.0, 22.0)
        v1 = min(v_top, v0 + rng.uniform(0.0, 2.0))
        v2 = rng.uniform(5.0, 9.0)
        s_need = (v0 * v0 - v2 * v2) / (2.0 * 3.0) + 0.75 * v0 + 5.0
        s_change = s_need * rng.uniform(1.1, 1.8)
        limit = SpeedLimit(v1, v2, s_change)
        if rng.uniform() < 0.5:
            gap = rng.uniform(40.0, 90.0)
            cars = (TrafficCar("lead", s0=gap, v0=min(v1, rng.uniform(0.8, 1.0) * v1), idm=IdmParams(v_des=v_top)),)
        desc = f"speed limit drops {v1:.1f} -> {v2:.1f} m/s at s={s_change:.0f} m" + (", IDM lead" if cars else "")
        x0 = (0.0, float(v0), 0.0, 0.0)
    elif kind == "cut_out":
        v0 = rng.uniform(15.0, 28.0)
        while True:
            v_l = rng.uniform(0.7, 1.0) * v0
            gap = d_min + v0 * rng.uniform(1.0, 2.0)
            t_out = rng.uniform(0.5, 3.0)
            far = rng.uniform() < 0.5
            if not far:
                break
            v_f = rng.uniform(0.5, 1.0) * v0
            s_f = gap + rng.uniform(30.0, 70.0)
            gap_at_out = s_f + (v_f - v0) * t_out  # ego kept v0: the worst case (it follows a slower lead)
            if gap_at_out > 0 and _braking_margin(cfg, gap_at_out, v0, v_f) >= AVOID_MARGIN_M:
                break
        lead = TrafficCar("lead", s0=gap, v0=v_l, idm=IdmParams(v_des=v_l, b_max=b_max), cut_out_time=t_out,
                          obeys_speed_limit=False)
        cars = (lead,)
        if far:
            cars += (TrafficCar("far", s0=s_f, v0=v_f, idm=IdmParams(v_des=v_f, b_max=b_max), obeys_speed_limit=False),)
        limit = SpeedLimit(v_top, v_top)
        desc = (f"lead {gap:.0f} m ahead at {v_l:.1f} m/s leaves the lane at t={t_out:.1f} s; "
                + (f"then a car at {v_f:.1f} m/s {s_f:.0f} m ahead leads" if far else "then the road is free"))
        x0 = (0.0, float(v0), 0.0, 0.0)
    elif kind == "stop_and_go":
        v_l = rng.uniform(5.0, 10.0)
        v0 = max(0.0, v_l + rng.uniform(-1.0, 1.0))
        gap = d_min + v0 * rng.uniform(1.0, 1.8) + 1.0
        b = rng.uniform(2.0, b_max)
        t_b = rng.uniform(0.3, 1.0)
        t_go = t_b + v_l / b + rng.uniform(0.5, 1.5)
        v_go = rng.uniform(6.0, 12.0)
        duration = float(np.round(max(duration, t_go + 2.5), 1))
        lead = TrafficCar("lead", s0=gap, v0=v_l, idm=IdmParams(v_des=v_l, b_max=b),
                          v_des_schedule=((t_b, 0.0), (t_go, v_go)), obeys_speed_limit=False)
        cars = (lead,)
        limit = SpeedLimit(v_top, v_top)
        desc = f"lead at {v_l:.1f} m/s stops (<= {b:.1f} m/s^2) from t={t_b:.1f} s, restarts at t={t_go:.1f} s"
        x0 = (0.0, float(v0), 0.0, 0.0)
    elif kind == "close_start":
        v0, v_l, need, gap, _ = _start_inside(cfg, rng, (10.0, 28.0), (-2.0, 2.0), (0.4, 0.85))
        cars = (TrafficCar("lead", s0=gap, v0=v_l, idm=IdmParams(v_des=v_l, b_max=b_max), obeys_speed_limit=False),)
        limit = SpeedLimit(v_top, v_top)
        desc = f"starts {gap:.1f} m (< safety distance {need:.1f} m) behind a lead at {v_l:.1f} m/s"
        x0 = (0.0, float(v0), 0.0, 0.0)
    elif kind == "over_limit":
        lim = rng.uniform(10.0, 30.0)
        v0 = min(cfg.v_max, lim + rng.uniform(1.0, 5.0))
        if rng.uniform() < 0.5:
            v2 = lim * rng.uniform(0.5, 0.9)
            limit = SpeedLimit(lim, v2, (_braking_distance(cfg, v0, v2, cfg.t_d) + 10.0) * rng.uniform(1.2, 2.0))
        else:
            limit = SpeedLimit(lim, lim)
        if rng.uniform() < 0.5:
            gap = rng.uniform(50.0, 100.0)
            cars = (TrafficCar("lead", s0=gap, v0=lim * rng.uniform(0.8, 1.0),
                               idm=IdmParams(v_des=v_top, b_max=b_max)),)
        desc = (f"ego at {v0:.1f} m/s above the {lim:.1f} m/s limit"
                + (f", drop to {limit.v_max_2:.1f} m/s at s={limit.s_change:.0f} m" if limit.has_change else "")
                + (", IDM lead" if cars else ""))
        x0 = (0.0, float(v0), 0.0, 0.0)
    elif kind == "multi_cut_in":
        v0 = rng.uniform(18.0, 28.0)
        n_cut = int(rng.integers(2, 4))
        while True:
            times = [rng.uniform(0.5, 1.5)]
            for _ in range(n_cut - 1):
                times.append(times[-1] + rng.uniform(1.0, 2.0))
            speeds = [rng.uniform(0.7, 1.0) * v0 for _ in range(n_cut)]
            # Start positions chosen at the cut-in time: each enters behind the previous one, inside the gap.
            gaps_at_cut = []
            ok = True
            prev_s: Optional[float] = None
            s_starts = []
            for i, (tc, vc) in enumerate(zip(times, speeds)):
                ego_s = v0 * tc  # the worst case: the ego kept its start speed (the limit)
                hi = 60.0 if prev_s is None else (prev_s + speeds[i - 1] * tc) - 4.5 - 5.0 - ego_s
                g = rng.uniform(0.5, 1.0) * hi if hi > 0 else -1.0
                if g < d_min + 6.0 or _braking_margin(cfg, g, v0, vc) < AVOID_MARGIN_M:
                    ok = False
                    break
                gaps_at_cut.append(g)
                s0 = ego_s + g - vc * tc
                s_starts.append(s0)
                prev_s = s0
            # No car may run into the one ahead of it (tracks are non-reactive).
            t_end = duration
            if ok:
                for i in range(1, n_cut):
                    if s_starts[i] + speeds[i] * t_end + 4.5 + 1.0 > s_starts[i - 1] + speeds[i - 1] * t_end:
                        ok = False
            if ok:
                break
        cars = tuple(TrafficCar(f"cut_in_{i + 1}", s0=float(s_starts[i]), v0=float(speeds[i]), lane="adjacent",
                                track=_constant_track(s_starts[i], speeds[i], duration, times[i], True))
                     for i in range(n_cut))
        limit = SpeedLimit(float(v0), float(v0))
        desc = f"{n_cut} cars cut in at t=" + ", ".join(f"{t:.1f}" for t in times) + " s, gaps " + \
            ", ".join(f"{g:.0f}" for g in gaps_at_cut) + " m"
        x0 = (0.0, float(v0), 0.0, 0.0)
    elif kind == "idm_traffic":
        v0 = rng.uniform(12.0, 28.0)
        n_cars = int(rng.integers(2, 5))
        s = d_min + v0 * rng.uniform(1.2, 2.0)
        cars_l = []
        for _ in range(n_cars):
            v_c = v0 * rng.uniform(0.9, 1.1)
            idm = IdmParams(v_des=v_c, b_max=rng.uniform(3.0, b_max))
            cars_l.append((s, v_c, idm))
            s += 4.5 + 2.0 + v_c * rng.uniform(1.2, 2.0)
        t_ch = rng.uniform(0.5, 3.0)
        v_new = v0 * rng.uniform(0.4, 1.2)
        cars = tuple(TrafficCar(f"car_{i + 1}", s0=float(sc), v0=float(vc), idm=idm, obeys_speed_limit=False,
                                v_des_schedule=((t_ch, float(v_new)),) if i == n_cars - 1 else ())
                     for i, (sc, vc, idm) in enumerate(cars_l))
        limit = SpeedLimit(v_top, v_top)
        desc = f"platoon of {n_cars} IDM cars; the head's desired speed becomes {v_new:.1f} m/s at t={t_ch:.1f} s"
        x0 = (0.0, float(v0), 0.0, 0.0)
    elif kind == "close_follow":
        v0, v_l, need, gap, b = _start_inside(cfg, rng, (6.0, 28.0), (-2.0, 1.0), (0.35, 0.85), brake=(1.5, 4.0))
        t_b = rng.uniform(0.0, 1.5)
        v_to = v_l * rng.uniform(0.3, 0.9)
        t_leave: Optional[float] = float(rng.uniform(1.0, 4.0)) if rng.uniform() < 0.5 else None
        lead = TrafficCar("lead", s0=gap, v0=v_l, idm=IdmParams(v_des=v_l, b_max=b), cut_out_time=t_leave,
                          v_des_schedule=((t_b, float(v_to)),), obeys_speed_limit=False)
        cars = (lead,)
        far_txt = ""
        if t_leave is not None and rng.uniform() < 0.5:
            v_f = rng.uniform(0.6, 1.0) * v0
            s_f = gap + rng.uniform(30.0, 70.0)
            gap_at_out = s_f + (v_f - v0) * t_leave  # the ego kept v0: the worst case
            if gap_at_out > 0 and _braking_margin(cfg, gap_at_out, v0, v_f) >= AVOID_MARGIN_M:
                cars += (TrafficCar("far", s0=s_f, v0=v_f, idm=IdmParams(v_des=v_f, b_max=b_max),
                                    obeys_speed_limit=False),)
                far_txt = f", then a car at {v_f:.1f} m/s {s_f:.0f} m ahead leads"
        limit = SpeedLimit(v_top, v_top)
        desc = (f"starts {gap:.1f} m (< safety distance {need:.1f} m) behind a lead at {v_l:.1f} m/s that brakes "
                f"to {v_to:.1f} m/s (<= {b:.1f} m/s^2) from t={t_b:.1f} s"
                + (f" and leaves the lane at t={t_leave:.1f} s{far_txt}" if t_leave is not None else ""))
        x0 = (0.0, float(v0), 0.0, 0.0)
    elif kind == "noisy_follow":
        v0, v_l, need, gap, b = _start_inside(cfg, rng, (4.0, 28.0), (-3.0, 1.0), (0.35, 1.5), brake=(1.5, 4.0))
        t_leave = float(rng.uniform(1.0, 4.0)) if rng.uniform() < 1.0 / 3.0 else None
        cars = (TrafficCar("lead", s0=gap, v0=v_l, track=_noisy_track(rng, gap, v_l, duration, b, t_leave)),)
        limit = SpeedLimit(v_top, v_top)
        desc = (f"starts {gap:.1f} m ({gap / need:.2f} x the safety distance) behind a recorded lead at "
                f"{v_l:.1f} m/s with noisy measured acceleration (true braking <= {b:.1f} m/s^2)"
                + (f", which leaves the lane at t={t_leave:.1f} s" if t_leave is not None else ""))
        x0 = (0.0, float(v0), 0.0, 0.0)
    else:  # pragma: no cover - make_scenario validated the kind
        raise ValueError(f"unknown scenario kind {kind!r}")
    return Scenario(name=f"{kind}_{seed}", kind=kind, seed=seed, duration_s=duration, ego_x0=x0, cars=cars,
                    speed_limit=limit, description=desc)


def suite_counts(n: int) -> dict[str, int]:
    """How many of ``n`` suite scenarios each kind gets (``SUITE_SHARES``; the remainder goes to the
    first kinds in ``ALL_KINDS`` order)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be an int >= 1, got {n!r}")
    base = {k: int(np.floor(n * SUITE_SHARES[k])) for k in ALL_KINDS}
    rest = int(n) - sum(base.values())
    for k in ALL_KINDS[:rest]:
        base[k] += 1
    return base


def synthetic_suite(n: int = 1540, seed: int = 0, cfg: Optional[OcpConfig] = None,
                    limit: Optional[int] = None) -> list[Scenario]:
    """The benchmark's synthetic suite: ``n`` scenarios (the paper's 1540 by default) split over
    ``ALL_KINDS`` by ``SUITE_SHARES`` (:func:`suite_counts`); kind k gets the n_k first accepted seeds
    from ``seed`` on (names ``<kind>_<seed>``), skipping the seeds :func:`suite_accepts` rejects (a built-in
    ``cut_in`` or ``speed_limit_down`` whose collision or speed-limit violation is unavoidable). Deterministic; the
    kinds interleaved (the first scenario of every kind, then the second, ...), so that any prefix of
    the suite covers the kinds evenly. ``limit``: only the first ``limit`` scenarios of that order
    (generated without the rest)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    counts = suite_counts(n)
    order = [(k, i) for i in range(max(counts.values())) for k in ALL_KINDS if i < counts[k]]
    if limit is not None:
        if isinstance(limit, bool) or not isinstance(limit, (int, np.integer)) or limit < 0:
            raise ValueError(f"limit must be an int >= 0, got {limit!r}")
        order = order[:limit]
    need = {k: 0 for k in ALL_KINDS}
    for k, i in order:
        need[k] = max(need[k], i + 1)
    per_kind = {}
    for k in ALL_KINDS:
        got: list[Scenario] = []
        s = int(seed)
        while len(got) < need[k]:
            sc = make_scenario(k, s, cfg)
            if suite_accepts(sc, cfg):
                got.append(sc)
            s += 1
        per_kind[k] = got
    return [per_kind[k][i] for k, i in order]
