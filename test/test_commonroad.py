"""CommonRoad import (core/scenarios/commonroad.py) on the real NGSIM US-101 files of
/work/shared/data/commonroad (see SOURCES.md there), checked against commonroad-io's own reading of
the files; a 2020a file written with commonroad-io's writer; bad input; a closed-loop MPC run."""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.scenarios import Scenario, load_commonroad
from plannetx_ros.core.scenarios.commonroad import HIGHWAY_SPEED_LIMIT

DATA = Path(os.environ.get("PLANNETX_COMMONROAD_DATA", "/work/shared/data/commonroad"))
FILES = ("USA_US101-10_1_T-1", "USA_US101-22_1_T-1", "USA_US101-23_1_T-1", "USA_US101-2_1_T-1", "USA_US101-4_1_T-1")
# SOURCES.md: the lead at t = 0 (name found by this importer) and the table's gap and speed. The table's
# "lead gap" is the distance between the two vehicles' centres (it exceeds the bumper gap by half of
# both lengths, ~4.8 m), so that is what is compared.
LEADS = {
    "USA_US101-2_1_T-1": ("car_507", 38.2, 16.6),
    "USA_US101-4_1_T-1": ("car_451", 15.5, 3.8),
    "USA_US101-10_1_T-1": ("car_542", 11.8, 11.7),
    "USA_US101-22_1_T-1": ("car_679", 11.2, 13.1),
    "USA_US101-23_1_T-1": ("car_74", 96.1, 15.4),
}
DT_FILE = 0.1

pytestmark = pytest.mark.skipif(not all((DATA / f"{n}.xml").is_file() for n in FILES),
                                reason=f"the shared CommonRoad files are not in {DATA}")


def _read_cr(path: Path):
    from commonroad.common.reader.file_reader_xml import XMLFileReader

    return XMLFileReader(str(path)).open()


@pytest.fixture(scope="module")
def scenarios() -> dict[str, Scenario]:
    return {sc.name: sc for sc in load_commonroad(DATA)}


@pytest.fixture(scope="module")
def raw() -> dict[str, tuple]:
    """commonroad-io's own reading of each file: (Scenario, PlanningProblemSet); read-only use."""
    return {name: _read_cr(DATA / f"{name}.xml") for name in FILES}


def _lead_at(sc: Scenario, t: float, ego_front: float) -> tuple[str, float, float]:
    """(name, rear s [m], v [m/s]) of the nearest car ahead in the ego lane at time t, as the
    simulator picks it (rear ahead of the ego's rear); ('', inf, nan) when there is none."""
    best = ("", math.inf, math.nan)
    for car in sc.cars:
        if not car.track.present(t):
            continue
        s, v, _, lane = car.track.state_at(t)
        if lane and s > ego_front - sc.ego_length and s < best[1]:
            best = (car.name, s, v)
    return best


def _flip_steps(sc: Scenario, name: str) -> list[int]:
    """File time steps at which the car's track enters the ego lane."""
    track = next(c.track for c in sc.cars if c.name == name)
    enter = np.nonzero(~track.in_ego_lane[:-1] & track.in_ego_lane[1:])[0] + 1
    return [int(round(track.t[i] / DT_FILE)) for i in enter]


def test_folder_loads_all_files_sorted(scenarios):
    assert list(scenarios) == sorted(FILES)
    for name, sc in scenarios.items():
        assert sc.kind == "commonroad" and sc.seed == 0
        assert sc.source == str(DATA / f"{name}.xml")
        assert sc.ego_track is None
        assert len(sc.cars) >= 3
        assert all(c.recorded for c in sc.cars)
        for car in sc.cars:  # sampled at the file's 0.1 s, not the OCP's t_d
            assert np.allclose(np.diff(car.track.t), DT_FILE)
            assert np.all(car.track.v >= 0) and car.track.in_ego_lane.any()


def test_duration_is_the_recorded_span(scenarios, raw):
    for name, sc in scenarios.items():
        cr, _ = raw[name]
        last = max(o.prediction.final_time_step if o.prediction is not None else o.initial_state.time_step
                   for o in cr.dynamic_obstacles)
        assert sc.duration_s == pytest.approx(last * cr.dt)
    assert scenarios["USA_US101-22_1_T-1"].duration_s == pytest.approx(16.6)


def test_initial_ego_state_is_the_planning_problems(scenarios, raw):
    for name, sc in scenarios.items():
        _, problems = raw[name]
        (state,) = [p.initial_state for p in problems.planning_problem_dict.values()]
        assert sc.ego_x0 == (0.0, pytest.approx(state.velocity), pytest.approx(state.acceleration or 0.0), 0.0)
        assert sc.ego_length == 4.5
        assert f"planning problem {next(iter(problems.planning_problem_dict))}" in sc.description


def test_lead_at_start_matches_sources_table(scenarios):
    for name, (lead, centre_gap, v_lead) in LEADS.items():
        sc = scenarios[name]
        found, s_rear, v = _lead_at(sc, 0.0, sc.ego_x0[0])
        assert found == lead, name
        length = next(c.length for c in sc.cars if c.name == lead)
        assert (s_rear + length / 2) - (sc.ego_x0[0] - sc.ego_length / 2) == pytest.approx(centre_gap, abs=1.0), name
        assert v == pytest.approx(v_lead, abs=0.2), name


def test_rear_and_front_bumpers_against_commonroad_positions(scenarios, raw):
    """The bumper gap equals the centres' Euclidean distance minus half of both lengths (the road is
    straight over this distance), computed from commonroad-io's own objects."""
    sc = scenarios["USA_US101-10_1_T-1"]
    cr, problems = raw["USA_US101-10_1_T-1"]
    ego = next(iter(problems.planning_problem_dict.values())).initial_state.position
    lead = cr.obstacle_by_id(542)
    dist = float(np.linalg.norm(lead.initial_state.position - ego))
    car = next(c for c in sc.cars if c.name == "car_542")
    assert car.length == pytest.approx(lead.obstacle_shape.length)
    assert car.s0 == pytest.approx(dist - lead.obstacle_shape.length / 2 - sc.ego_length / 2, abs=0.3)


def test_us101_23_cut_in_becomes_the_lead(scenarios):
    sc = scenarios["USA_US101-23_1_T-1"]
    steps = _flip_steps(sc, "car_90")
    assert len(steps) == 1 and abs(steps[0] - 26) <= 3, steps  # SOURCES.md: cut-in around step 26
    v0 = sc.ego_x0[1]
    k = steps[0]
    before = _lead_at(sc, (k - 1) * DT_FILE, v0 * (k - 1) * DT_FILE)
    after = _lead_at(sc, k * DT_FILE, v0 * k * DT_FILE)
    assert before[0] == "car_74" and after[0] == "car_90"


def test_us101_10_cut_in_is_ahead_of_the_lead(scenarios):
    """SOURCES.md's cut-in around step 16 of USA_US101-10 is car 518 entering the ego lane ~80 m ahead,
    behind car 515 and far beyond the lead car 542: the lead does not change."""
    sc = scenarios["USA_US101-10_1_T-1"]
    steps = _flip_steps(sc, "car_518")
    assert len(steps) == 1 and abs(steps[0] - 16) <= 2, steps
    k = steps[0]
    t = k * DT_FILE
    cutter = next(c for c in sc.cars if c.name == "car_518").track.state_at(t)
    lead = _lead_at(sc, t, sc.ego_x0[1] * t)
    assert cutter[3] and lead[0] == "car_542" and cutter[0] > lead[1] + 40.0


def test_us101_22_cut_out_changes_the_lead(scenarios):
    """The lead at t = 0 (car 679) leaves the ego lane at step 22: the next car ahead becomes the lead."""
    sc = scenarios["USA_US101-22_1_T-1"]
    track = next(c for c in sc.cars if c.name == "car_679").track
    leave = np.nonzero(track.in_ego_lane[:-1] & ~track.in_ego_lane[1:])[0] + 1
    assert [int(round(track.t[i] / DT_FILE)) for i in leave] == [22]
    v0 = sc.ego_x0[1]
    assert _lead_at(sc, 2.1, v0 * 2.1)[0] == "car_679"
    assert _lead_at(sc, 2.2, v0 * 2.2)[0] == "car_656"


def test_recording_that_ends_in_the_ego_lane_continues_at_its_last_speed(scenarios, raw):
    sc = scenarios["USA_US101-2_1_T-1"]
    cr, _ = raw["USA_US101-2_1_T-1"]
    lead = next(c for c in sc.cars if c.name == "car_507").track
    recorded_end = cr.obstacle_by_id(507).prediction.final_time_step * DT_FILE
    assert recorded_end < sc.duration_s - 0.5
    assert lead.t[-1] == pytest.approx(sc.duration_s)
    after = lead.t > recorded_end + 1e-9
    assert after.any() and np.all(lead.in_ego_lane[after]) and np.all(lead.a[after] == 0)
    assert np.allclose(lead.v[after], lead.v[~after][-1])
    assert np.allclose(np.diff(lead.s[after]), lead.v[~after][-1] * DT_FILE)


def test_default_speed_limit(scenarios):
    for sc in scenarios.values():  # the shared files have no MAX_SPEED sign
        assert sc.speed_limit.as_tuple() == (min(36.0, HIGHWAY_SPEED_LIMIT),) * 2 + (math.inf,)
        assert "highway limit" in sc.description
    path = DATA / "USA_US101-4_1_T-1.xml"
    [sc] = load_commonroad(path, default_speed_limit=25.0)
    assert sc.speed_limit.as_tuple() == (25.0, 25.0, math.inf) and "default_speed_limit" in sc.description
    [sc] = load_commonroad(path, cfg=OcpConfig(v_max=20.0), default_speed_limit=25.0)
    assert sc.speed_limit.as_tuple() == (20.0, 20.0, math.inf)


def test_ego_id_replaces_a_recorded_vehicle(raw):
    path = DATA / "USA_US101-10_1_T-1.xml"
    cr, _ = raw["USA_US101-10_1_T-1"]
    ob = cr.obstacle_by_id(542)
    [sc] = load_commonroad(path, ego_id=542)
    st = ob.initial_state
    assert sc.ego_x0 == (0.0, pytest.approx(st.velocity), pytest.approx(st.acceleration), 0.0)
    assert sc.ego_length == pytest.approx(ob.obstacle_shape.length)
    assert "car_542" not in {c.name for c in sc.cars}
    assert "replaces recorded vehicle 542" in sc.description
    track = sc.ego_track
    states = [st] + list(ob.prediction.trajectory.state_list)
    assert track.t[0] == 0.0 and track.s[0] == pytest.approx(0.0)
    assert np.allclose(track.t, [s.time_step * DT_FILE for s in states])
    assert np.allclose(track.v, [s.velocity for s in states])
    assert np.all(track.in_ego_lane)
    # front bumper along the lane: its advance equals the recorded centre's displacement (straight road)
    xy = np.array([s.position for s in states])
    assert np.allclose(track.s - track.s[0], np.linalg.norm(xy - xy[0], axis=1), atol=0.5)
    # the next car ahead (533) is the lead now; bumper gap from commonroad-io's positions
    nxt = cr.obstacle_by_id(533)
    dist = float(np.linalg.norm(nxt.initial_state.position - st.position))
    name, s_rear, _ = _lead_at(sc, 0.0, 0.0)
    assert name == "car_533"
    assert s_rear == pytest.approx(dist - nxt.obstacle_shape.length / 2 - ob.obstacle_shape.length / 2, abs=0.3)


def test_recorded_vehicles_are_the_egos_load_commonroad_accepts(raw):
    """``recorded_vehicles``: the file's dynamic vehicles, by recorded span, checked against
    commonroad-io's own reading; each can replace the ego."""
    from plannetx_ros.core.scenarios import recorded_vehicles

    name = "USA_US101-10_1_T-1"
    cr, _ = raw[name]
    spans = {o.obstacle_id: len(o.prediction.trajectory.state_list) * DT_FILE for o in cr.dynamic_obstacles
             if o.prediction is not None and o.obstacle_type.name in ("CAR", "TRUCK", "BUS", "MOTORCYCLE")}
    every = recorded_vehicles(DATA / f"{name}.xml")
    long = recorded_vehicles(DATA / f"{name}.xml", min_duration_s=6.0)
    assert every == sorted(spans) and long == sorted(i for i, d in spans.items() if d >= 6.0 - 1e-9)
    assert 0 < len(long) < len(every) and 542 in long
    [sc] = load_commonroad(DATA / f"{name}.xml", ego_id=long[0])
    assert f"replaces recorded vehicle {long[0]}" in sc.description and sc.duration_s > 0
    for bad, needle in ((-1.0, "min_duration_s must be a number >= 0"), (math.nan, "min_duration_s"),
                        (True, "min_duration_s")):
        with pytest.raises(ValueError, match=needle):
            recorded_vehicles(DATA / f"{name}.xml", min_duration_s=bad)
    with pytest.raises(ValueError, match="needs one CommonRoad XML file"):
        recorded_vehicles(DATA)
    with pytest.raises(ValueError, match="does not exist"):
        recorded_vehicles(DATA / "no_such.xml")


@pytest.mark.filterwarnings("ignore:.*has no lanelet type:UserWarning")
def test_2020a_file_with_speed_limit_signs(tmp_path, scenarios):
    """A scenario written in format 2020a by commonroad-io's writer, with MAX_SPEED signs added on the
    ego lane: one in force at the ego's start (lanelet 31, behind it) and one ahead (on lanelet 29)."""
    import shapely
    from commonroad.common.writer.file_writer_interface import OverwriteExistingFile
    from commonroad.common.writer.file_writer_xml import XMLFileWriter
    from commonroad.scenario.traffic_sign import TrafficSign, TrafficSignElement, TrafficSignIDUsa

    src = DATA / "USA_US101-2_1_T-1.xml"
    cr, problems = _read_cr(src)  # a fresh copy: signs are added to it
    net = cr.lanelet_network
    l29 = net.find_lanelet_by_id(29)
    sign_xy = l29.center_vertices[40]
    cr.add_objects(TrafficSign(90001, [TrafficSignElement(TrafficSignIDUsa.MAX_SPEED, ["20.0"])], {31},
                               net.find_lanelet_by_id(31).right_vertices[0]), {31})
    cr.add_objects(TrafficSign(90002, [TrafficSignElement(TrafficSignIDUsa.MAX_SPEED, ["50.0"])], {29}, sign_xy), {29})
    out = tmp_path / "us101_2_signs.xml"
    XMLFileWriter(cr, problems, author="test", affiliation="test", source="test").write_to_file(
        str(out), OverwriteExistingFile.ALWAYS)
    assert 'commonRoadVersion="2020a"' in out.read_text()[:2000]

    [sc] = load_commonroad(out)
    orig = scenarios["USA_US101-2_1_T-1"]
    assert sc.name == "us101_2_signs" and sc.source == str(out)
    assert sc.ego_x0 == pytest.approx(orig.ego_x0, abs=1e-3) and sc.duration_s == orig.duration_s
    assert [c.name for c in sc.cars] == [c.name for c in orig.cars]
    for a, b in zip(sc.cars, orig.cars):  # the writer rounds to 4 decimals
        assert np.allclose(a.track.s, b.track.s, atol=1e-2) and np.array_equal(a.track.in_ego_lane, b.track.in_ego_lane)
    # 50 m/s is capped at cfg.v_max; the change sits where the sign is, along lanelet 29's centre line
    ego = next(iter(problems.planning_problem_dict.values())).initial_state.position
    line = shapely.LineString(l29.center_vertices)
    expected = line.project(shapely.Point(*sign_xy)) - line.project(shapely.Point(*ego)) - sc.ego_length / 2
    v1, v2, s_change = sc.speed_limit.as_tuple()
    assert (v1, v2) == (20.0, 36.0) and s_change == pytest.approx(expected, abs=0.5)
    assert "traffic signs" in sc.description
    [capped] = load_commonroad(out, cfg=OcpConfig(v_max=18.0))
    assert capped.speed_limit.as_tuple() == (18.0, 18.0, math.inf)


@pytest.mark.filterwarnings("ignore:.*has no lanelet type:UserWarning")
def test_empty_road_and_a_parked_vehicle(tmp_path):
    """2020a files written from US-101-4 with its recorded vehicles removed: without traffic the
    duration is the planning problem's latest goal time (time steps 90..100); a parked vehicle (a
    static obstacle) 30 m ahead in the ego lane is a lead standing still, and the MPC stops behind it."""
    import shapely
    from commonroad.common.writer.file_writer_interface import OverwriteExistingFile
    from commonroad.common.writer.file_writer_xml import XMLFileWriter
    from commonroad.geometry.obstacle_shapes.rect_obstacle_shape import RectObstacleShape
    from commonroad.scenario.obstacle import ObstacleType, StaticObstacle
    from commonroad.scenario.state import InitialState

    from plannetx_ros.core.planners import make_planner
    from plannetx_ros.core.sim import run_closed_loop

    cr, problems = _read_cr(DATA / "USA_US101-4_1_T-1.xml")
    for obstacle in list(cr.dynamic_obstacles):
        cr.remove_obstacle(obstacle)
    ego = next(iter(problems.planning_problem_dict.values())).initial_state
    empty = tmp_path / "empty_road.xml"
    XMLFileWriter(cr, problems, author="test", affiliation="test", source="test").write_to_file(
        str(empty), OverwriteExistingFile.ALWAYS)
    [sc] = load_commonroad(empty)
    assert sc.cars == () and sc.duration_s == pytest.approx(100 * DT_FILE)
    assert sc.ego_x0[1] == pytest.approx(ego.velocity)

    line = shapely.LineString(cr.lanelet_network.find_lanelet_by_id(2).center_vertices)  # the ego's lanelet
    d = line.project(shapely.Point(*ego.position)) + 30.0
    p, q = (np.array(line.interpolate(x).coords[0]) for x in (d, d + 1.0))
    heading = float(np.arctan2(q[1] - p[1], q[0] - p[0]))
    cr.add_objects(StaticObstacle(cr.generate_object_id(), ObstacleType.PARKED_VEHICLE,
                                  RectObstacleShape(width=1.8, length=4.0),
                                  InitialState(position=p, orientation=heading, time_step=0)))
    parked = tmp_path / "parked.xml"
    XMLFileWriter(cr, problems, author="test", affiliation="test", source="test").write_to_file(
        str(parked), OverwriteExistingFile.ALWAYS)
    [sc] = load_commonroad(parked)
    [car] = sc.cars
    assert car.name.startswith("parked_vehicle_") and car.length == pytest.approx(4.0)
    assert car.s0 == pytest.approx(30.0 - 2.0 - sc.ego_length / 2, abs=0.05)
    assert car.track.t[0] == 0.0 and car.track.t[-1] == pytest.approx(sc.duration_s)
    assert np.all(car.track.v == 0) and np.all(car.track.s == car.s0) and np.all(car.track.in_ego_lane)
    res = run_closed_loop(sc, make_planner("mpc"))
    assert not res.collided and set(res.lead_names) == {car.name}
    assert res.ego[-1, 1] < 0.1 and np.nanmin(res.gaps) >= OcpConfig().d_min - 0.1


@pytest.mark.filterwarnings("ignore:.*has no lanelet type:UserWarning")
def test_uncertain_state_values_use_the_middle_of_their_range(tmp_path, scenarios):
    """A recorded state whose speed and heading are intervals (CommonRoad's uncertain values) is read
    at the middle of each interval."""
    from commonroad.common.util import AngleInterval, Interval
    from commonroad.common.writer.file_writer_interface import OverwriteExistingFile
    from commonroad.common.writer.file_writer_xml import XMLFileWriter

    cr, problems = _read_cr(DATA / "USA_US101-4_1_T-1.xml")
    state = cr.obstacle_by_id(451).initial_state
    state.velocity = Interval(state.velocity - 0.5, state.velocity + 0.5)
    state.orientation = AngleInterval(state.orientation - 0.01, state.orientation + 0.01)
    out = tmp_path / "uncertain.xml"
    XMLFileWriter(cr, problems, author="test", affiliation="test", source="test").write_to_file(
        str(out), OverwriteExistingFile.ALWAYS)
    assert "intervalStart" in out.read_text()
    [sc] = load_commonroad(out)
    got = next(c for c in sc.cars if c.name == "car_451")
    want = next(c for c in scenarios["USA_US101-4_1_T-1"].cars if c.name == "car_451")
    assert got.v0 == pytest.approx(want.v0, abs=1e-3) and got.s0 == pytest.approx(want.s0, abs=1e-3)


@pytest.mark.parametrize("make, needle", [
    (lambda d: d / "missing.xml", "does not exist"),
    (lambda d: d, r"no \*\.xml files"),
    (lambda d: _write(d / "other.xml", '<?xml version="1.0"?><root><item/></root>'), "not a readable CommonRoad"),
    (lambda d: _write(d / "broken.xml", "<commonRoad"), "not a readable CommonRoad"),
    (lambda d: _write(d / "empty.xml", ""), "not a readable CommonRoad"),
])
def test_bad_paths_give_one_line_value_error(tmp_path, make, needle):
    with pytest.raises(ValueError, match=needle) as info:
        load_commonroad(make(tmp_path))
    assert "\n" not in str(info.value)


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_bad_arguments_give_value_error():
    path = DATA / "USA_US101-4_1_T-1.xml"
    with pytest.raises(ValueError, match="ego_id 999999 is no recorded vehicle"):
        load_commonroad(path, ego_id=999999)
    with pytest.raises(ValueError, match="ego_id must be an int"):
        load_commonroad(path, ego_id="442")
    with pytest.raises(ValueError, match="default_speed_limit"):
        load_commonroad(path, default_speed_limit=0.0)
    with pytest.raises(ValueError, match="cfg must be an OcpConfig"):
        load_commonroad(path, cfg={"v_max": 30})


def test_closed_loop_mpc_on_every_file(scenarios):
    from plannetx_ros.core.planners import make_planner
    from plannetx_ros.core.sim import run_closed_loop

    mpc = make_planner("mpc")
    results = {name: run_closed_loop(sc, mpc) for name, sc in scenarios.items()}
    for name, res in results.items():
        sc = scenarios[name]
        assert res.controls.shape[0] == sc.n_steps(mpc.config.t_d)
        assert np.all(np.isfinite(res.ego)) and np.all(res.ego[:, 1] >= 0)
        assert res.lead_names[0] == LEADS[name][0]
        by_class = res.collisions_by_class()
        assert by_class["front"] == 0 and by_class["cut_in"] == 0, (name, by_class)
    # the recorded cut-in of USA_US101-23 changes the simulator's lead, near step 26 of the file
    names, t = results["USA_US101-23_1_T-1"].lead_names, results["USA_US101-23_1_T-1"].t
    change = next(k for k in range(1, len(names)) if names[k] != names[k - 1])
    assert (names[change - 1], names[change]) == ("car_74", "car_90") and 2.0 <= t[change] <= 3.0
    assert set(results["USA_US101-10_1_T-1"].lead_names) == {"car_542"}
