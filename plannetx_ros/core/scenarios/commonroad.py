"""CommonRoad XML scenarios (formats 2018b and 2020a) as closed-loop :class:`~.scenario.Scenario` s.

ROS-free. ``load_commonroad(path)`` reads one file, or every ``*.xml`` file of a folder (sorted by
name), with ``commonroad-io`` and turns each into one scenario:

- **Ego.** By default the planning problem's initial state (the problem with the lowest id when a
  file has several): position, orientation, speed, acceleration (0 when the file has none), jerk 0;
  length ``DEFAULT_EGO_LENGTH`` (a planning problem has no shape). With ``ego_id`` the recorded
  vehicle of that id becomes the ego: it leaves the traffic, the ego starts in its recorded initial
  state with its shape's length, and its recording is kept as ``Scenario.ego_track``.
- **Ego lane.** The lanelet that contains the ego's centre (the one whose direction is closest to the
  ego's heading where lanelets overlap), followed through the lanelet graph: successors ahead and
  predecessors behind, far enough for the whole run at ``cfg.v_max`` plus one planning horizon. Where
  a lanelet has several successors, the one the recorded ego drives on (``ego_id``) or else the one
  that continues the heading best. The reference path is the lanelets' centre vertices joined;
  beyond the mapped lanelets (where the map ends before the run could) it continues straight for
  that same reach.
- **Road frame.** ``s`` is the arc length along the reference path, shifted so that the ego's front
  bumper is at ``s = 0`` at t = 0. The ego's ``s`` is its front bumper (centre projected onto the
  path + half its length), a traffic car's ``s`` its rear bumper (centre projected - half its
  shape's length; for a shape whose origin is not its centre, ``origin_x_shift``, the shape's own
  extent ahead of and behind the recorded position).
- **Traffic.** Every dynamic obstacle of a road-vehicle type (``VEHICLE_TYPES``: cars, trucks,
  buses, motorcycles, bicycles, taxis, priority vehicles, unknown; not pedestrians, trains or static
  map objects), and every static obstacle of such a type or a parked vehicle (standing still for the
  whole scenario), becomes a **non-reactive** recorded car (:class:`~.scenario.RecordedTrack`), sampled
  at the file's time step (independent of the OCP's ``t_d``): per recorded step its ``s``, its speed
  along the path ``v cos(heading - path heading)`` (>= 0), its recorded acceleration (finite
  differences of that speed when the file has none) and whether it is in the ego lane (its centre
  inside one of the ego-lane lanelets' polygons; on the straight extensions: within half the end
  lanelet's width of the path and heading within 45 degrees of it). Cars never in the ego lane are
  dropped: the simulator takes the lead as the nearest car ahead in the ego lane at each step, so a
  recorded lane change into or out of the ego lane (a cut-in or cut-out) changes the lead. A car
  whose recording ends while it is in the ego lane (it left the recorded area, which ends before the
  road does) continues at its last speed (a = 0) until the scenario ends, so that it does not vanish
  in front of the ego. The traffic does not react to the ego: a recorded follower can drive into the ego's rear
  when the ego drives slower than the recorded vehicle did (the benchmark classifies such collisions separately).
- **Speed limit.** From the ``MAX_SPEED`` traffic signs of the ego-lane lanelets (in 2018b files the
  lanelets' ``speedLimit``, which commonroad-io turns into such signs). A sign applies from its
  position projected onto the path (the start of its lanelet when it has none or it lies outside the
  lanelet) until the next sign; the scenario gets the limit in force at the ego's start and the first
  different one ahead as ``(v_max_1, v_max_2, s_change)`` (later changes are not representable and
  are named in the description). Without a sign in force at the start: ``default_speed_limit``, else
  ``min(cfg.v_max, HIGHWAY_SPEED_LIMIT)``. Every limit is capped at ``cfg.v_max``. The description
  says where the limit came from.
- ``Scenario.name`` is the file name's stem (the benchmark id), ``kind = "commonroad"``, ``seed = 0``,
  ``source`` the file path, ``duration_s`` the recorded span (the last recorded time step x dt; in
  a file without dynamic obstacles, the latest goal time of its planning problems).
"""
from __future__ import annotations

import logging
import math
import os
from pathlib import Path
from typing import Any, Optional, Sequence, Union

import numpy as np
import shapely

from ..config import OcpConfig
from ..types import SpeedLimit
from .scenario import RecordedTrack, Scenario, TrafficCar

logger = logging.getLogger(__name__)

HIGHWAY_SPEED_LIMIT = 130.0 / 3.6
"""Default speed limit [m/s] where a file has no MAX_SPEED sign on the ego lane: 130 km/h, the German
motorway advisory speed (the paper's real scenarios are highD recordings of German motorways)."""

DEFAULT_EGO_LENGTH = 4.5
"""Ego length [m] when the ego comes from a planning problem (which has no shape)."""

VEHICLE_TYPES = frozenset({"CAR", "TRUCK", "BUS", "MOTORCYCLE", "BICYCLE", "TAXI", "PRIORITY_VEHICLE",
                           "UNKNOWN"})
"""commonroad-io ``ObstacleType`` names imported as traffic cars (the road users that can be a lead)."""

STATIC_VEHICLE_TYPES = VEHICLE_TYPES | {"PARKED_VEHICLE"}
"""Types of static obstacles imported as cars standing still (a parked car in the ego lane is a lead)."""

_EXTENSION_HEADING = math.pi / 4.0  # on the straight extensions, cars heading across the path are not in lane
_START_SEARCH_M = 5.0  # an ego centre outside every lanelet snaps to a centre line within this distance [m]

PathLike = Union[str, "os.PathLike[str]"]


# ------------------------------------------------------------------------------------------ reading
def _read(path: Path) -> tuple[Any, Any]:
    """(commonroad Scenario, PlanningProblemSet) of an XML file, or ValueError with one line.

    The XML reader is the one ``CommonRoadFileReader.open`` uses for 2018b/2020a files; importing it
    directly keeps this loader independent of the protobuf (2024 format) reader, whose generated code
    imports only under protobuf 3.20.x (commonroad-io pins 3.20.2; another package may upgrade it).
    """
    from commonroad.common.reader.file_reader_xml import XMLFileReader

    try:
        scenario, problems = XMLFileReader(str(path)).open()
    except Exception as exc:  # commonroad-io raises AssertionError, ParseError, AttributeError, ...
        detail = " ".join(f"{type(exc).__name__}: {exc}".split())
        raise ValueError(f"{path}: not a readable CommonRoad XML file (2018b or 2020a): {detail[:300]}") from None
    if scenario is None or not scenario.lanelet_network.lanelets:
        raise ValueError(f"{path}: CommonRoad file without lanelets (no road to drive on)")
    return scenario, problems


def _xml_files(path: PathLike) -> list[Path]:
    p = Path(path)
    if not p.exists():
        raise ValueError(f"CommonRoad path does not exist: {p}")
    if p.is_dir():
        files = sorted(f for f in p.glob("*.xml") if f.is_file())
        if not files:
            raise ValueError(f"CommonRoad folder has no *.xml files: {p}")
        return files
    return [p]


# ------------------------------------------------------------------------------------------ geometry
def _shape_extent(shape: Any) -> tuple[float, float]:
    """(rear, front) [m] of a commonroad-io obstacle shape along its heading, relative to the state's
    position (the reference point: the centre, unless a rectangle or truck sets ``origin_x_shift``)."""
    radius = getattr(shape, "radius", None)
    if radius is not None:
        return -float(radius), float(radius)
    from commonroad.scenario.state import CustomState

    try:
        occupancy = shape.compute_occupancy_for_state(CustomState(position=np.zeros(2), orientation=0.0, time_step=0))
        x_min, _, x_max, _ = occupancy.shapely_object.bounds
    except Exception as exc:  # an unknown shape class: say which
        raise ValueError(f"unsupported CommonRoad obstacle shape {type(shape).__name__}: {exc}") from None
    if not (math.isfinite(x_min) and math.isfinite(x_max) and x_max > x_min):
        raise ValueError(f"CommonRoad obstacle shape {type(shape).__name__} has no length")
    return float(x_min), float(x_max)


def _polyline_headings(xy: np.ndarray) -> np.ndarray:
    d = np.diff(xy, axis=0)
    return np.arctan2(d[:, 1], d[:, 0])


def _wrap(angle: float | np.ndarray) -> np.ndarray:
    """Angles [rad] wrapped into [-pi, pi), elementwise."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def _dedupe(xy: np.ndarray, tol: float = 1e-3) -> np.ndarray:
    keep = np.ones(len(xy), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(xy, axis=0), axis=1) > tol
    return xy[keep]


class _Lanelets:
    """Per-file cache of the lanelet network's polygons, centre lines and headings."""

    def __init__(self, network: Any) -> None:
        self.network = network
        self.by_id = {la.lanelet_id: la for la in network.lanelets}
        self.polygon = {}
        self.centre = {}
        for lid, la in self.by_id.items():
            poly = la.polygon.shapely_object
            if not poly.is_valid:
                poly = poly.buffer(0)
            shapely.prepare(poly)
            self.polygon[lid] = poly
            self.centre[lid] = _dedupe(np.asarray(la.center_vertices, dtype=np.float64))

    def heading_at(self, lid: int, x: float, y: float) -> float:
        """Direction [rad] of lanelet ``lid``'s centre line at the point nearest (x, y)."""
        c = self.centre[lid]
        if len(c) < 2:
            return 0.0
        line = shapely.LineString(c)
        arc = float(shapely.line_locate_point(line, shapely.Point(x, y)))
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
        i = int(np.clip(np.searchsorted(cum, arc, side="right") - 1, 0, len(c) - 2))
        return float(_polyline_headings(c[i:i + 2])[0])

    def start_heading(self, lid: int) -> float:
        c = self.centre[lid]
        return float(_polyline_headings(c[:2])[0]) if len(c) >= 2 else 0.0

    def end_heading(self, lid: int) -> float:
        c = self.centre[lid]
        return float(_polyline_headings(c[-2:])[0]) if len(c) >= 2 else 0.0

    def length(self, lid: int) -> float:
        c = self.centre[lid]
        return float(np.sum(np.linalg.norm(np.diff(c, axis=0), axis=1)))

    def width_at_end(self, lid: int, end: int) -> float:
        la = self.by_id[lid]
        return float(np.linalg.norm(np.asarray(la.left_vertices[end]) - np.asarray(la.right_vertices[end])))

    def containing(self, x: float, y: float) -> list[int]:
        return [lid for lid, poly in self.polygon.items() if shapely.contains_xy(poly, x, y)]


class _LanePath:
    """The ego lane: ordered lanelet ids, their polygons and the reference path (arc length s)."""

    def __init__(self, lanelets: _Lanelets, ids: Sequence[int], extension: float) -> None:
        self.ids = tuple(ids)
        pieces = [lanelets.centre[lid] for lid in self.ids]
        xy = _dedupe(np.concatenate(pieces, axis=0))
        if len(xy) < 2:
            raise ValueError(f"ego lane (lanelets {list(self.ids)}) has a centre line shorter than one segment")
        h0, h1 = _polyline_headings(xy[:2])[0], _polyline_headings(xy[-2:])[0]
        before = xy[0] - extension * np.array([math.cos(h0), math.sin(h0)])
        after = xy[-1] + extension * np.array([math.cos(h1), math.sin(h1)])
        self.xy = np.vstack([before, xy, after])
        self.cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.xy, axis=0), axis=1))])
        self.heading = _polyline_headings(self.xy)
        self.line = shapely.LineString(self.xy)
        self.mapped = (float(self.cum[1]), float(self.cum[-2]))  # arc range covered by the lanelets
        self.polygons = [lanelets.polygon[lid] for lid in self.ids]
        self.half_width = (0.5 * lanelets.width_at_end(self.ids[0], 0), 0.5 * lanelets.width_at_end(self.ids[-1], -1))
        # Arc range of every lanelet along the path (for the traffic signs).
        self.span = {}
        arc = self.cum[1]
        for lid in self.ids:
            length = lanelets.length(lid)
            self.span[lid] = (float(arc), float(arc + length))
            arc += length

    def project(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Arc length [m], signed lateral offset [m, left > 0] and path heading [rad] of points (n,)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        arc = np.asarray(shapely.line_locate_point(self.line, shapely.points(x, y)), dtype=np.float64)
        i = np.clip(np.searchsorted(self.cum, arc, side="right") - 1, 0, len(self.heading) - 1)
        h = self.heading[i]
        dx, dy = x - self.xy[i, 0], y - self.xy[i, 1]
        lateral = np.cos(h) * dy - np.sin(h) * dx
        return arc, lateral, h

    def in_lane(self, x: np.ndarray, y: np.ndarray, arc: np.ndarray, lateral: np.ndarray,
                heading_diff: np.ndarray) -> np.ndarray:
        """Whether points (n,) lie in the ego lane (inside a lanelet polygon, or on the extensions
        within half a lane width of the path and roughly along it)."""
        inside = np.zeros(np.shape(x), dtype=bool)
        for poly in self.polygons:
            inside |= shapely.contains_xy(poly, x, y)
        along = np.abs(_wrap(heading_diff)) < _EXTENSION_HEADING
        before = (arc < self.mapped[0]) & (np.abs(lateral) <= self.half_width[0]) & along
        after = (arc > self.mapped[1]) & (np.abs(lateral) <= self.half_width[1]) & along
        return inside | before | after


def _choose(lanelets: _Lanelets, current: int, options: Sequence[int], forward: bool,
            ego_xy: Optional[np.ndarray]) -> int:
    """The successor (forward) or predecessor the ego lane continues with."""
    options = [o for o in options if o in lanelets.by_id]
    if len(options) == 1:
        return options[0]
    if forward and ego_xy is not None and len(ego_xy):
        counts = [int(np.sum(shapely.contains_xy(lanelets.polygon[o], ego_xy[:, 0], ego_xy[:, 1])))
                  for o in options]
        if max(counts) > 0 and counts.count(max(counts)) == 1:
            return options[int(np.argmax(counts))]
    if forward:
        ref = lanelets.end_heading(current)
        turn = [abs(float(_wrap(lanelets.start_heading(o) - ref))) for o in options]
    else:
        ref = lanelets.start_heading(current)
        turn = [abs(float(_wrap(lanelets.end_heading(o) - ref))) for o in options]
    return options[int(np.argmin(turn))]


def _start_lanelet(lanelets: _Lanelets, x: float, y: float, heading: float, where: str) -> int:
    candidates = lanelets.containing(x, y)
    if not candidates:  # just off the road (recording noise): the nearest centre line close by
        point = shapely.Point(x, y)
        dist = {lid: shapely.distance(shapely.LineString(c), point)
                for lid, c in lanelets.centre.items() if len(c) >= 2}
        candidates = [lid for lid, d in dist.items() if d <= _START_SEARCH_M]
        if not candidates:
            raise ValueError(f"{where}: the ego's start ({x:.2f}, {y:.2f}) lies on no lanelet "
                             f"(none within {_START_SEARCH_M:.0f} m)")
    diff = [abs(float(_wrap(lanelets.heading_at(lid, x, y) - heading))) for lid in candidates]
    return candidates[int(np.argmin(diff))]


def _ego_lane(lanelets: _Lanelets, start: int, start_arc: float, reach: float,
              ego_xy: Optional[np.ndarray]) -> list[int]:
    """Lanelet ids of the ego lane: predecessors up to ``reach`` [m] behind the start point, the start
    lanelet, successors up to ``reach`` ahead (fewer where the graph ends)."""
    ids = [start]
    seen = {start}
    ahead = lanelets.length(start) - start_arc
    while ahead < reach:
        succ = [s for s in lanelets.by_id[ids[-1]].successor if s not in seen and s in lanelets.by_id]
        if not succ:
            break
        nxt = _choose(lanelets, ids[-1], succ, True, ego_xy)
        ids.append(nxt)
        seen.add(nxt)
        ahead += lanelets.length(nxt)
    behind = start_arc
    while behind < reach:
        pred = [p for p in lanelets.by_id[ids[0]].predecessor if p not in seen and p in lanelets.by_id]
        if not pred:
            break
        prv = _choose(lanelets, ids[0], pred, False, None)
        ids.insert(0, prv)
        seen.add(prv)
        behind += lanelets.length(prv)
    return ids


# ------------------------------------------------------------------------------------------ recordings
def _number(value: Any) -> float:
    """A state value as a number: a scalar as it is, an uncertain one (commonroad-io ``Interval``,
    ``AngleInterval``) as the middle of its range; NaN where there is none."""
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        return float(value)
    start, end = getattr(value, "start", None), getattr(value, "end", None)
    number = (int, float, np.integer, np.floating)
    if isinstance(start, number) and isinstance(end, number):
        return 0.5 * (float(start) + float(end))
    return math.nan


def _point(value: Any) -> Optional[np.ndarray]:
    """A state position as (2,): a point as it is, an uncertain one (a shape or occupancy) as its
    centre; None where there is none."""
    if value is None:
        return None
    if isinstance(value, (np.ndarray, list, tuple)) and np.shape(value) == (2,):
        return np.asarray(value, dtype=np.float64)
    geometry = getattr(value, "shapely_object", None)
    if geometry is not None and not geometry.is_empty:
        c = geometry.centroid
        return np.array([c.x, c.y])
    center = getattr(value, "center", None)
    if center is not None and np.shape(center) == (2,):
        return np.asarray(center, dtype=np.float64)
    return None


def _step(value: Any) -> Optional[int]:
    """A state's time step: an int, or an interval of one step; None otherwise."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return int(value)
    start, end = getattr(value, "start", None), getattr(value, "end", None)
    if start is not None and start == end and float(start).is_integer():
        return int(start)
    return None


class _Recording:
    """The recorded states of one obstacle as arrays: time step (M,), x, y, heading, speed and
    acceleration (NaN where the file has none)."""

    def __init__(self, obstacle: Any, static: bool = False) -> None:
        self.static = static
        states = [obstacle.initial_state]
        prediction = getattr(obstacle, "prediction", None)
        trajectory = getattr(prediction, "trajectory", None) if prediction is not None else None
        if trajectory is not None:
            states += list(trajectory.state_list)
        by_step = {}
        for st in states:
            step, pos = _step(getattr(st, "time_step", None)), _point(getattr(st, "position", None))
            if step is not None and pos is not None and np.all(np.isfinite(pos)):
                by_step[step] = (st, pos)
        if not by_step:
            raise ValueError(f"obstacle {obstacle.obstacle_id} has no recorded state with a time step and a position")
        steps = sorted(by_step)
        ordered = [by_step[k][0] for k in steps]
        self.obstacle_id = int(obstacle.obstacle_id)
        self.type_name = obstacle.obstacle_type.name
        self.rear, self.front = _shape_extent(obstacle.obstacle_shape)
        self.length = self.front - self.rear
        self.step = np.array(steps, dtype=np.int64)
        self.x = np.array([by_step[k][1][0] for k in steps])
        self.y = np.array([by_step[k][1][1] for k in steps])

        def field(name: str) -> np.ndarray:
            values = np.array([_number(getattr(st, name, None)) for st in ordered])
            return np.where(np.isfinite(values), values, np.nan)

        speed, speed_y, heading = field("velocity"), field("velocity_y"), field("orientation")
        if np.all(np.isfinite(speed_y)) and np.all(np.isfinite(speed)):  # point-mass states: (vx, vy)
            heading = np.where(np.isfinite(heading), heading, np.arctan2(speed_y, speed))
            speed = np.hypot(speed, speed_y)
        self.heading = heading
        self.speed = speed
        self.acceleration = field("acceleration")


def _along_path_speed(path: _LanePath, rec: _Recording, t: np.ndarray, arc: np.ndarray,
                      path_heading: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(speed along the path [m/s] >= 0, heading difference [rad]) of a recording."""
    heading = np.where(np.isfinite(rec.heading), rec.heading, path_heading)
    diff = _wrap(heading - path_heading)
    if np.all(np.isfinite(rec.speed)):
        v = rec.speed * np.cos(diff)
    elif len(t) > 1:
        v = np.gradient(arc, t)
    else:
        v = np.zeros(1)
    return np.maximum(v, 0.0), diff


def _acceleration(rec: _Recording, t: np.ndarray, v: np.ndarray) -> np.ndarray:
    if np.all(np.isfinite(rec.acceleration)):
        return rec.acceleration.copy()
    return np.gradient(v, t) if len(t) > 1 else np.zeros(len(t))


def _continue_track(t: np.ndarray, s: np.ndarray, v: np.ndarray, a: np.ndarray, lane: np.ndarray,
                    dt: float, t_end: float) -> tuple[np.ndarray, ...]:
    """A track continued at its last speed (a = 0, in the ego lane) every ``dt`` [s] up to ``t_end`` [s]."""
    extra = t[-1] + dt * np.arange(1, int(math.floor((t_end - t[-1]) / dt + 1e-6)) + 1)
    return (np.concatenate([t, extra]), np.concatenate([s, s[-1] + v[-1] * (extra - t[-1])]),
            np.concatenate([v, np.full(len(extra), v[-1])]), np.concatenate([a, np.zeros(len(extra))]),
            np.concatenate([lane, np.ones(len(extra), dtype=bool)]))


# ------------------------------------------------------------------------------------------ speed limit
def _max_speed_signs(network: Any, path: _LanePath) -> list[tuple[float, float]]:
    """(arc position [m], limit [m/s]) of the MAX_SPEED signs on the ego lane, sorted by position.

    Sign element ids are country-specific enums (TrafficSignIDGermany, ...); MAX_SPEED has that name
    in every one, so the name is what identifies it across countries."""
    found: dict[float, float] = {}
    for lid in path.ids:
        lanelet = network.find_lanelet_by_id(lid)
        lo, hi = path.span[lid]
        for sign_id in sorted(lanelet.traffic_signs):
            sign = network.find_traffic_sign_by_id(sign_id)
            if sign is None:
                continue
            values = []
            for element in sign.traffic_sign_elements:
                if getattr(element.traffic_sign_element_id, "name", "") != "MAX_SPEED":
                    continue
                try:
                    value = float(element.additional_values[0])
                except (IndexError, TypeError, ValueError):
                    continue
                if math.isfinite(value) and value > 0:
                    values.append(value)
            if not values:
                continue
            at = lo
            if getattr(sign, "position", None) is not None:
                arc = float(path.project(np.array([sign.position[0]]), np.array([sign.position[1]]))[0][0])
                if lo <= arc <= hi:
                    at = arc
            found[at] = min(min(values), found.get(at, math.inf))
    return sorted(found.items())


def _speed_limit(signs: list[tuple[float, float]], ego_arc: float, default: float, v_cap: float,
                 default_text: str) -> tuple[SpeedLimit, str]:
    """The limit in force at the ego's front (``ego_arc``) and the next different one ahead."""
    current, origin = None, default_text
    for at, value in signs:
        if at <= ego_arc + 1e-9:
            current = value
    if current is not None:
        origin = "traffic signs"
    v1 = min(current if current is not None else default, v_cap)
    changes = [(at, min(value, v_cap)) for at, value in signs if at > ego_arc + 1e-9]
    # Fold consecutive equal (capped) limits: the next change is the first different value ahead.
    upcoming, level = [], v1
    for at, value in changes:
        if value != level:
            upcoming.append((at, value))
            level = value
    if not upcoming:
        return SpeedLimit(v1, v1), f"speed limit {v1:.1f} m/s ({origin})"
    s_change, v2 = upcoming[0][0] - ego_arc, upcoming[0][1]
    text = f"speed limit {v1:.1f} -> {v2:.1f} m/s at s={s_change:.0f} m ({origin}; change from traffic signs)"
    if len(upcoming) > 1:
        text += f"; {len(upcoming) - 1} later change(s) not represented"
    return SpeedLimit(v1, v2, s_change), text


# ------------------------------------------------------------------------------------------ scenario
def _last_step(cr: Any, problems: Any) -> int:
    """The last recorded time step: of the dynamic obstacles, or (a file without any) the latest goal
    time of the planning problems."""
    if cr.dynamic_obstacles:
        return max(int(o.prediction.final_time_step) if getattr(o, "prediction", None) is not None
                   else int(o.initial_state.time_step) for o in cr.dynamic_obstacles)
    steps = [0]
    for problem in (problems.planning_problem_dict.values() if problems is not None else ()):
        for state in problem.goal.state_list:
            step = getattr(state, "time_step", None)
            end = getattr(step, "end", step)
            if isinstance(end, (int, float, np.integer, np.floating)) and math.isfinite(end):
                steps.append(int(end))
    return max(steps)


def _check_args(cfg: Optional[OcpConfig], ego_id: Optional[int], default_speed_limit: Optional[float]) -> OcpConfig:
    if cfg is None:
        cfg = OcpConfig()
    elif not isinstance(cfg, OcpConfig):
        raise ValueError(f"cfg must be an OcpConfig or None, got {type(cfg).__name__}")
    if ego_id is not None and (isinstance(ego_id, bool) or not isinstance(ego_id, (int, np.integer))):
        raise ValueError(f"ego_id must be an int (a recorded obstacle id) or None, got {ego_id!r}")
    if default_speed_limit is not None:
        if (isinstance(default_speed_limit, bool) or not isinstance(default_speed_limit, (int, float, np.floating))
                or not math.isfinite(default_speed_limit) or default_speed_limit <= 0):
            raise ValueError(
                f"default_speed_limit must be a finite number > 0 [m/s] or None, got {default_speed_limit!r}")
    return cfg


def _scenario_from_file(path: Path, cfg: OcpConfig, ego_id: Optional[int],
                        default_speed_limit: Optional[float]) -> Scenario:
    cr, problems = _read(path)
    where = str(path)
    dt = float(cr.dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"{where}: time step size must be > 0, got {cr.dt}")
    lanelets = _Lanelets(cr.lanelet_network)

    recordings: list[_Recording] = []
    unreadable: list[int] = []
    # A static obstacle has one recorded state; the continuation below keeps it standing until the end.
    candidates = [(o, False) for o in sorted(cr.dynamic_obstacles, key=lambda o: o.obstacle_id)
                  if o.obstacle_type.name in VEHICLE_TYPES or (ego_id is not None and o.obstacle_id == ego_id)]
    candidates += [(o, True) for o in sorted(cr.static_obstacles, key=lambda o: o.obstacle_id)
                   if o.obstacle_type.name in STATIC_VEHICLE_TYPES]
    for obstacle, static in candidates:
        try:
            recordings.append(_Recording(obstacle, static=static))
        except ValueError as exc:
            if not static and obstacle.obstacle_id == ego_id:
                raise ValueError(f"{where}: recorded vehicle {ego_id} cannot be the ego: {exc}") from None
            logger.warning("%s: obstacle %s skipped: %s", where, obstacle.obstacle_id, exc)
            unreadable.append(int(obstacle.obstacle_id))
    last_step = _last_step(cr, problems)
    duration = last_step * dt
    if duration <= 0:
        raise ValueError(f"{where}: no recorded time span (no dynamic obstacle or planning-problem goal time "
                         f"after time step 0)")

    ego_rec: Optional[_Recording] = None
    if ego_id is None:
        pp_dict = problems.planning_problem_dict if problems is not None else {}
        if not pp_dict:
            ids = [r.obstacle_id for r in recordings if not r.static]
            raise ValueError(f"{where}: no planning problem; pass ego_id, one of the recorded vehicles {ids[:20]}"
                             + (" ..." if len(ids) > 20 else ""))
        pp_id = min(pp_dict)
        state = pp_dict[pp_id].initial_state
        position = _point(getattr(state, "position", None))
        if position is None or not np.all(np.isfinite(position)):
            raise ValueError(f"{where}: planning problem {pp_id} has no initial position")
        ego_x, ego_y = float(position[0]), float(position[1])
        values = [_number(getattr(state, name, None)) for name in ("orientation", "velocity", "acceleration")]
        ego_heading, ego_v, ego_a = (v if math.isfinite(v) else 0.0 for v in values)
        ego_length = DEFAULT_EGO_LENGTH
        ego_front = 0.5 * DEFAULT_EGO_LENGTH
        ego_text = f"ego from planning problem {pp_id}"
    else:
        matches = [r for r in recordings if r.obstacle_id == ego_id and not r.static]
        if not matches:
            ids = [r.obstacle_id for r in recordings if not r.static]
            raise ValueError(f"{where}: ego_id {ego_id} is no recorded vehicle; valid ids: {ids[:30]}"
                             + (" ..." if len(ids) > 30 else ""))
        ego_rec = matches[0]
        recordings = [r for r in recordings if r.obstacle_id != ego_id]
        i0 = 0
        ego_x, ego_y = float(ego_rec.x[i0]), float(ego_rec.y[i0])
        ego_heading = float(ego_rec.heading[i0]) if np.isfinite(ego_rec.heading[i0]) else 0.0
        ego_v = float(ego_rec.speed[i0]) if np.isfinite(ego_rec.speed[i0]) else 0.0
        ego_a = float(ego_rec.acceleration[i0]) if np.isfinite(ego_rec.acceleration[i0]) else 0.0
        ego_length, ego_front = ego_rec.length, ego_rec.front
        ego_text = f"ego replaces recorded vehicle {ego_id} (from t={ego_rec.step[0] * dt:.1f} s)"
    if ego_v < 0:
        raise ValueError(f"{where}: the ego's initial velocity is negative ({ego_v})")

    start = _start_lanelet(lanelets, ego_x, ego_y, ego_heading, where)
    start_line = shapely.LineString(lanelets.centre[start])
    start_arc = float(shapely.line_locate_point(start_line, shapely.Point(ego_x, ego_y)))
    reach = cfg.v_max * (duration + cfg.horizon * cfg.t_d) + 50.0
    ego_xy = np.column_stack([ego_rec.x, ego_rec.y]) if ego_rec is not None else None
    lane_path = _LanePath(lanelets, _ego_lane(lanelets, start, start_arc, reach, ego_xy), extension=reach)

    ego_arc = float(lane_path.project(np.array([ego_x]), np.array([ego_y]))[0][0])
    origin = ego_arc + ego_front  # the ego's front bumper at t = 0 is s = 0

    t0 = (ego_rec.step[0] * dt) if ego_rec is not None else 0.0
    cars: list[TrafficCar] = []
    dropped = continued = standing = 0
    for rec in recordings:
        t = np.zeros(1) if rec.static else rec.step * dt - t0
        arc, lateral, path_heading = lane_path.project(rec.x, rec.y)
        v, diff = _along_path_speed(lane_path, rec, t, arc, path_heading)
        lane = lane_path.in_lane(rec.x, rec.y, arc, lateral, diff)
        keep = t >= -1e-9  # with ego_id, the scenario starts when the ego's recording does
        if not np.any(lane & keep):
            dropped += 1
            continue
        t, s, v, a, lane = (t[keep], arc[keep] + rec.rear - origin, v[keep],
                            _acceleration(rec, t, v)[keep], lane[keep])
        if lane[-1] and t[-1] < duration - t0 - 0.5 * dt:
            t, s, v, a, lane = _continue_track(t, s, v, a, lane, dt, duration - t0)
            standing, continued = (standing + 1, continued) if rec.static else (standing, continued + 1)
        track = RecordedTrack(t=t, s=s, v=v, a=a, in_ego_lane=lane)
        cars.append(TrafficCar(name=f"{rec.type_name.lower()}_{rec.obstacle_id}", s0=float(track.s[0]),
                               v0=float(track.v[0]), length=rec.length,
                               lane="ego" if track.in_ego_lane[0] else "adjacent", track=track))

    ego_track = None
    if ego_rec is not None:
        t = ego_rec.step * dt - t0
        arc, lateral, path_heading = lane_path.project(ego_rec.x, ego_rec.y)
        diff = _wrap(np.where(np.isfinite(ego_rec.heading), ego_rec.heading, path_heading) - path_heading)
        if np.all(np.isfinite(ego_rec.speed)):
            v = np.maximum(ego_rec.speed, 0.0)
        else:
            v = np.maximum(np.gradient(arc, t), 0.0) if len(t) > 1 else np.zeros(1)
        ego_track = RecordedTrack(t=t, s=arc + ego_front - origin, v=v, a=_acceleration(ego_rec, t, v),
                                  in_ego_lane=lane_path.in_lane(ego_rec.x, ego_rec.y, arc, lateral, diff))
        duration = duration - t0
        if duration <= 0:
            raise ValueError(f"{where}: recorded vehicle {ego_id} starts at the end of the recording")

    if default_speed_limit is not None:
        default, default_text = float(default_speed_limit), "default_speed_limit"
    else:
        default = min(cfg.v_max, HIGHWAY_SPEED_LIMIT)
        default_text = f"default min(cfg.v_max, {HIGHWAY_SPEED_LIMIT:.2f} m/s highway limit)"
    limit, limit_text = _speed_limit(_max_speed_signs(cr.lanelet_network, lane_path), origin,
                                     default, cfg.v_max, default_text)

    skipped = f", unreadable obstacles skipped: {unreadable}" if unreadable else ""
    description = (f"CommonRoad {cr.scenario_id} (dt {dt:g} s): {ego_text}; ego lane: lanelets {list(lane_path.ids)}; "
                   f"{len(cars)} recorded non-reactive cars near the ego lane ({standing} standing, {dropped} others "
                   f"dropped, {continued} continued past the end of their recording{skipped}); {limit_text}")
    logger.debug("%s: %s", path, description)
    return Scenario(name=path.stem, kind="commonroad", seed=0, duration_s=float(duration),
                    ego_x0=(0.0, ego_v, ego_a, 0.0), cars=tuple(cars), speed_limit=limit,
                    ego_length=float(ego_length), description=description, source=str(path), ego_track=ego_track)


def recorded_vehicles(path: PathLike, min_duration_s: float = 0.0) -> list[int]:
    """Ids (sorted) of the recorded vehicles of one CommonRoad XML file (dynamic obstacles of
    ``VEHICLE_TYPES`` with a trajectory) whose recording spans at least ``min_duration_s`` [s]: the
    candidates for ``load_commonroad(path, ego_id=...)``, which replays the file with each of them as
    the ego (a real-traffic set many times the size of the planning problems alone). ValueError (one
    line) for a missing or unreadable file, or a negative duration."""
    if isinstance(min_duration_s, bool) or not isinstance(min_duration_s, (int, float)) or not (
            math.isfinite(min_duration_s) and min_duration_s >= 0):
        raise ValueError(f"min_duration_s must be a number >= 0 [s], got {min_duration_s!r}")
    files = _xml_files(path)
    if Path(path).is_dir():
        raise ValueError(f"recorded_vehicles needs one CommonRoad XML file, got the folder {path}")
    cr, _ = _read(files[0])
    dt = float(cr.dt)
    ids = []
    for o in cr.dynamic_obstacles:
        traj = getattr(o.prediction, "trajectory", None) if o.prediction is not None else None
        if o.obstacle_type.name not in VEHICLE_TYPES or traj is None or not traj.state_list:
            continue
        if len(traj.state_list) * dt >= min_duration_s - 1e-9:
            ids.append(int(o.obstacle_id))
    return sorted(ids)


def load_commonroad(path: PathLike, cfg: Optional[OcpConfig] = None, ego_id: Optional[int] = None,
                    default_speed_limit: Optional[float] = None) -> list[Scenario]:
    """Closed-loop scenarios of one CommonRoad XML file (2018b or 2020a) or of every ``*.xml`` file in a
    folder (sorted by name); see the module docstring for the conversion.

    ``cfg``: the OCP constants (``v_max`` [m/s] caps the speed limit and, with the horizon, sets how
    far the ego lane is followed); ``ego_id``: the id of the recorded vehicle the ego replaces (None:
    the ego is the planning problem's); ``default_speed_limit`` [m/s]: the limit where the ego lane has
    no MAX_SPEED sign (None: ``min(cfg.v_max, HIGHWAY_SPEED_LIMIT)``).

    Raises ValueError (one line, naming the file) for a missing path, a folder without XML files, a
    file that is not CommonRoad XML, an ``ego_id`` that is not recorded, or an ego off the road.
    """
    cfg = _check_args(cfg, ego_id, default_speed_limit)
    scenarios = []
    for f in _xml_files(path):
        try:
            scenarios.append(_scenario_from_file(f, cfg, None if ego_id is None else int(ego_id), default_speed_limit))
        except ValueError as exc:
            if str(exc).startswith(str(f)):
                raise
            raise ValueError(f"{f}: {exc}") from None
    return scenarios
