"""msg_adapters: round trips core.types <-> ROS messages, and validation of incoming messages."""
from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from hypothesis import given, settings
from hypothesis import strategies as st
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

import msg_adapters as ma
from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.prediction import predict_lead
from plannetx_ros.core.types import PlanningProblem, PlanStatus, SpeedLimit

CFG = OcpConfig()
N, TD = CFG.horizon, CFG.t_d


def test_time_round_trip_and_range():
    for ns in (0, 1, 999_999_999, 1_000_000_000, 1_797_191_798_513_129_928):
        assert ma.time_to_ns(ma.ns_to_time(ns)) == ns
    assert ma.clock_to_ns(ma.clock_msg(6_200_000_000)) == 6_200_000_000
    with pytest.raises(ValueError, match="stamp"):
        ma.ns_to_time(-1)
    assert ma.duration_to_s(ma.s_to_duration(29 * 0.2)) == pytest.approx(5.8, abs=1e-9)
    with pytest.raises(ValueError, match="time_from_start"):
        ma.s_to_duration(math.nan)


def test_state_round_trip_and_jerk_optional():
    msg = ma.state_to_msg([12.5, 20.0, -1.0, 0.5], 3_400_000_000, "road")
    assert msg.joint_names == ["longitudinal"] and len(msg.points) == 1 and msg.header.frame_id == "road"
    x, stamp = ma.msg_to_state(msg)
    assert stamp == 3_400_000_000 and np.array_equal(x, [12.5, 20.0, -1.0, 0.5])
    msg.points[0].effort = []  # jerk unknown -> 0
    assert ma.msg_to_state(msg)[0][3] == 0.0


def test_lead_round_trip_none_and_grid():
    lead = predict_lead(40.0, 20.0, -2.0, N, TD, CFG.t_acc)
    msg = ma.lead_to_msg(lead, 7, TD)
    assert len(msg.points) == N + 1 and msg.points[0].effort.tolist() == []
    assert ma.duration_to_s(msg.points[5].time_from_start) == pytest.approx(5 * TD)
    back, stamp = ma.msg_to_lead(msg, N, TD)
    assert stamp == 7 and np.array_equal(back, lead)
    none, _ = ma.msg_to_lead(ma.lead_to_msg(None, 7, TD), N, TD)
    assert none is None


def test_lead_on_another_time_grid_is_interpolated():
    t = np.linspace(0.0, N * TD, 13)
    msg = JointTrajectory(joint_names=["longitudinal"], points=[
        JointTrajectoryPoint(positions=[10.0 + 5.0 * ti], velocities=[5.0], accelerations=[0.0],
                             time_from_start=ma.s_to_duration(ti)) for ti in t])
    lead, _ = ma.msg_to_lead(msg, N, TD)
    assert lead.shape == (N + 1, 3)
    assert np.allclose(lead[:, 0], 10.0 + 5.0 * np.arange(N + 1) * TD)


def test_plan_round_trip_matches_the_planner_output():
    lead = predict_lead(50.0, 15.0, 0.0, N, TD, CFG.t_acc)
    plan = make_planner("brake", CFG).plan(PlanningProblem(np.array([0.0, 20.0, 0.0, 0.0]), lead,
                                                           (30.0, 30.0, math.inf)))
    traj, ctrl = ma.plan_to_msgs(plan, 123, TD)
    assert len(traj.points) == N + 1 and len(ctrl.points) == N and ctrl.joint_names == ["snap"]
    X, s1 = ma.msg_to_plan_states(traj)
    U, s2 = ma.msg_to_controls(ctrl)
    assert s1 == s2 == 123
    assert np.array_equal(X, plan.states) and np.array_equal(U, plan.controls)


def test_speed_limit_round_trip_with_inf_and_layout_label():
    for lim in (SpeedLimit(30.0, 20.0, 80.0), SpeedLimit(25.0, 25.0, math.inf)):
        msg = ma.speed_limit_to_msg(lim)
        assert msg.layout.dim[0].label == ma.SPEED_LIMIT_LABEL and msg.layout.dim[0].size == 3
        assert ma.msg_to_speed_limit(msg) == lim


def test_status_round_trip():
    st_ = PlanStatus(planner="mpc", success=False, solver_status="optimal", solve_time_s=0.00123, iterations=17,
                     fallback_used=False, message="safety distance violated", objective=3.5, max_slack=0.2)
    msg = ma.status_to_msg(st_, 5_000, "mpc", {"lead_input": "ok", "invalid_inputs": 2})
    values, stamp = ma.msg_to_status(msg)
    assert stamp == 5_000
    assert values["planner"] == "mpc" and values["success"] == "false" and values["iterations"] == "17"
    assert float(values["solve_time_s"]) == 0.00123 and values["invalid_inputs"] == "2"
    assert values["level"] == "1"  # WARN: not success
    with pytest.raises(ValueError, match="no DiagnosticStatus"):
        ma.msg_to_status(msg, "other")


def _traj(n, joint="longitudinal", dt=TD, value=1.0):
    return JointTrajectory(joint_names=[joint], points=[
        JointTrajectoryPoint(positions=[value + k], velocities=[1.0], accelerations=[0.0],
                             time_from_start=ma.s_to_duration(k * dt)) for k in range(n)])


@pytest.mark.parametrize("mutate, match", [
    (lambda m: setattr(m, "joint_names", ["x"]), "joint_names"),
    (lambda m: m.points.append(m.points[0]), "exactly 1 point"),
    (lambda m: setattr(m.points[0], "positions", [math.nan]), "NaN or Inf"),
    (lambda m: setattr(m.points[0], "velocities", [math.inf]), "NaN or Inf"),
    (lambda m: setattr(m.points[0], "velocities", [-1.0]), "speed"),
    (lambda m: setattr(m.points[0], "accelerations", []), "accelerations"),
    (lambda m: setattr(m.points[0], "effort", [1.0, 2.0]), "effort"),
])
def test_invalid_ego_state(mutate, match):
    msg = ma.state_to_msg([0.0, 10.0, 0.0, 0.0], 1)
    mutate(msg)
    with pytest.raises(ValueError, match=match):
        ma.msg_to_state(msg)


def test_invalid_lead_prediction():
    with pytest.raises(ValueError, match="expected 31 points"):
        ma.msg_to_lead(_traj(5), N, TD)
    with pytest.raises(ValueError, match="joint_names"):
        ma.msg_to_lead(_traj(N + 1, joint="snap"), N, TD)
    bad = _traj(N + 1)
    bad.points[4].time_from_start = Duration(sec=0, nanosec=100)
    with pytest.raises(ValueError, match="not strictly increasing"):
        ma.msg_to_lead(bad, N, TD)
    bad = _traj(N + 1)
    bad.points[7].accelerations = [math.nan]
    with pytest.raises(ValueError, match="NaN or Inf"):
        ma.msg_to_lead(bad, N, TD)


@pytest.mark.parametrize("data, match", [([30.0, 20.0], "expected 3 values"), ([30.0, 20.0, 1.0, 2.0], "expected 3"),
                                         ([math.nan, 20.0, 5.0], "NaN"), ([30.0, 20.0, math.nan], "NaN"),
                                         ([-1.0, 20.0, 5.0], "v_max_1"), ([30.0, 20.0, -math.inf], "s_change")])
def test_invalid_speed_limit(data, match):
    with pytest.raises(ValueError, match=match):
        ma.msg_to_speed_limit(Float64MultiArray(data=data))


def test_not_a_message():
    for fn in (ma.msg_to_state, ma.msg_to_speed_limit, ma.msg_to_controls):
        with pytest.raises(ValueError):
            fn(object())


floats = st.floats(allow_nan=True, allow_infinity=True, width=64) | st.sampled_from([0.0, 1.0, 20.0, -1.0])


@st.composite
def trajectories(draw):
    n = draw(st.integers(0, N + 3))
    joint = draw(st.sampled_from(["longitudinal", "longitudinal", "snap", ""]))
    regular = draw(st.booleans())
    pts = []
    for k in range(n):
        def arr():
            return draw(st.lists(floats, min_size=0, max_size=2) | st.lists(floats, min_size=1, max_size=1))
        t = k * TD if regular else draw(st.floats(0.0, 10.0))
        pts.append(JointTrajectoryPoint(positions=arr(), velocities=arr(), accelerations=arr(), effort=arr(),
                                        time_from_start=ma.s_to_duration(t)))
    return JointTrajectory(joint_names=[joint], points=pts)


@settings(max_examples=300, deadline=None)
@given(trajectories())
def test_random_trajectories_convert_or_raise_value_error(msg):
    for convert in (ma.msg_to_state, lambda m: ma.msg_to_lead(m, N, TD), ma.msg_to_controls, ma.msg_to_plan_states):
        try:
            out, _ = convert(msg)
        except ValueError:
            continue
        if out is not None:
            assert np.all(np.isfinite(out))


@settings(max_examples=200, deadline=None)
@given(st.lists(floats, min_size=0, max_size=5))
def test_random_speed_limits_convert_or_raise_value_error(data):
    try:
        lim = ma.msg_to_speed_limit(Float64MultiArray(data=data))
    except ValueError:
        return
    assert lim.v_max_1 > 0 and lim.v_max_2 > 0 and not math.isnan(lim.s_change)


def test_plan_cdr_buffer_bytes_are_the_plan_messages():
    """The planner publishes these bytes: after deserialization (rclpy and rosbags) they are exactly
    plan_to_msgs' messages, and rosbags re-serializes them to the same bytes (a valid bag payload)."""
    from rclpy.serialization import deserialize_message
    from rosbags.typesys import Stores, get_typestore
    from trajectory_msgs.msg import JointTrajectory

    from plannetx_ros.core.config import OcpConfig
    from plannetx_ros.core.planners import make_planner
    from plannetx_ros.core.sampling import sample_problem
    from plannetx_ros.core.types import Plan, PlanStatus

    ts = get_typestore(Stores.ROS2_JAZZY)
    cfg = OcpConfig()
    mpc = make_planner("mpc", cfg)
    buf = ma.PlanCdrBuffer(cfg.horizon, cfg.t_d, "road")
    rng = np.random.default_rng(9)
    for _ in range(6):
        plan = mpc.plan(sample_problem(rng, cfg)[0])
        stamp = int(rng.integers(0, 2 ** 50))
        want = ma.plan_to_msgs(plan, stamp, cfg.t_d)
        got = buf.fill(plan, stamp)
        for raw, msg in zip(got, want):
            assert isinstance(raw, bytes)
            assert deserialize_message(raw, JointTrajectory) == msg
            back = ts.deserialize_cdr(raw, "trajectory_msgs/msg/JointTrajectory")
            assert bytes(ts.serialize_cdr(back, "trajectory_msgs/msg/JointTrajectory")) == raw
    bad = Plan(np.zeros((cfg.horizon + 1, 4)), np.zeros(cfg.horizon),
               PlanStatus(planner="x", success=True, solver_status="optimal", solve_time_s=0.0))
    with pytest.raises(ValueError, match="stamp"):
        buf.fill(bad, -1)
    with pytest.raises(ValueError, match="plan: expected states"):
        buf.fill(make_planner("brake", OcpConfig(horizon=10)).plan(PlanningProblem(x0=[0.0, 1.0, 0.0, 0.0])), 0)


def _lead_variants():
    """(name, message) pairs: canonical leads (accepted by the fast decoder) and every way a
    message can leave its layout or fail the checks (left to msg_to_lead)."""
    lead = predict_lead(40.0, 20.0, -2.0, N, TD, CFG.t_acc)
    out = [(f"frame{n}", ma.lead_to_msg(lead, 1_234_567_891_011, TD, "f" * n)) for n in range(9)]
    out.append(("no lead", ma.lead_to_msg(None, 42, TD)))
    out.append(("stopped lead", ma.lead_to_msg(np.c_[np.full(N + 1, 5.0), np.zeros(N + 1), np.zeros(N + 1)], 3, TD)))
    m = ma.lead_to_msg(lead, 5, TD)
    m.points = m.points[:10]
    out.append(("too few points", m))
    out.append(("other grid", ma.lead_to_msg(predict_lead(10.0, 5.0, 0.0, 2 * N, TD / 2, 1.0), 6, TD / 2)))
    for name, field, value in (("nan", "positions", [math.nan]), ("inf", "accelerations", [math.inf]),
                               ("negative speed", "velocities", [-0.5]), ("effort", "effort", [0.1]),
                               ("two values", "positions", [1.0, 2.0]), ("no velocity", "velocities", [])):
        m = ma.lead_to_msg(lead, 7, TD)
        setattr(m.points[11], field, value)
        out.append((name, m))
    m = ma.lead_to_msg(lead, 8, TD)
    m.points[3].time_from_start = Duration(sec=0, nanosec=100)
    out.append(("not increasing", m))
    m = ma.lead_to_msg(lead, 8, TD)
    m.points[30].time_from_start = Duration(sec=-1, nanosec=0)
    out.append(("negative time", m))
    m = ma.lead_to_msg(lead, 9, TD)
    m.joint_names = ["snap"]
    out.append(("joint", m))
    m = ma.lead_to_msg(lead, 9, TD)
    m.joint_names = ["longitudinal", "x"]
    out.append(("two joints", m))
    return out


def _exact_cdr(ts, msg) -> bytes:
    """The exact CDR of an rclpy JointTrajectory (what a raw subscription receives), via rosbags."""
    T = ts.types
    f = lambda v: np.array(list(v), dtype=np.float64)  # noqa: E731
    pts = [T["trajectory_msgs/msg/JointTrajectoryPoint"](
        positions=f(p.positions), velocities=f(p.velocities), accelerations=f(p.accelerations), effort=f(p.effort),
        time_from_start=T["builtin_interfaces/msg/Duration"](sec=p.time_from_start.sec,
                                                             nanosec=p.time_from_start.nanosec)) for p in msg.points]
    head = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=msg.header.stamp.sec,
                                                                          nanosec=msg.header.stamp.nanosec),
                                    frame_id=msg.header.frame_id)
    out = T["trajectory_msgs/msg/JointTrajectory"](header=head, joint_names=list(msg.joint_names), points=pts)
    return bytes(ts.serialize_cdr(out, "trajectory_msgs/msg/JointTrajectory"))


def test_lead_cdr_decoder_agrees_with_the_full_path():
    """The planner's fast lead decoding: for canonical messages the same arrays and stamp as
    deserialize + msg_to_lead; everything else is declined (None), so the full path decides."""
    from rclpy.serialization import deserialize_message, serialize_message
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    dec = ma.LeadCdrDecoder(N, TD)
    accepted = set()
    for name, msg in _lead_variants():
        raw = serialize_message(msg)  # rclpy's bytes (padded: see ROS2_ON_PYPI.md 6) ...
        exact = _exact_cdr(ts, msg)  # ... and the exact wire CDR
        for data in (raw, exact):
            fast = dec.decode(data)
            try:
                full = ma.msg_to_lead(deserialize_message(data, JointTrajectory), N, TD)
            except ValueError:
                full = None
            if fast is None:
                if name.startswith("frame") or name in ("no lead", "stopped lead"):
                    pytest.fail(f"{name}: a canonical lead was declined")
                continue
            accepted.add(name)
            assert full is not None, name
            assert fast[1] == full[1], name
            if full[0] is None:
                assert fast[0] is None, name
            else:
                assert fast[0].dtype == np.float64 and np.array_equal(fast[0], full[0]), name
    assert accepted == {f"frame{n}" for n in range(9)} | {"no lead", "stopped lead"}
    for junk in (b"", b"\x00\x01\x00\x00", bytes(40), b"\x00\x01\x00\x00" + bytes(range(200))):
        assert dec.decode(junk) is None
