"""Replay a bag offline (no ROS graph): the recorded inputs through any backend in core, into a new bag.

For every recorded ``scenario/ego_state`` (in log order) the planner gets the problem the planner
node would have built: the lead prediction with that stamp (else the latest older one) and the speed
limit published with that step (the k-th speed limit pairs with the k-th ego state when their counts
match, as the scenario player publishes them; otherwise the latest one logged before the ego
state), through the node's own input policies (``InputBuffer``: stale / missing lead). The output
bag has the same layout and topics: every input message copied byte for byte with its log time, new
``planner/plan``, ``planner/controls`` and ``planner/status`` (stamp = the ego stamp, log time just
after the ego state's). Plans and controls are deterministic (same bag, same backend -> same bytes);
only the measured solve and latency times in the statuses differ.
"""
from __future__ import annotations

import bisect
import dataclasses
import time
from pathlib import Path
from typing import Any, Optional

import numpy as np

import msg_adapters as ma
from msg_adapters.topics import (
    CONTROLS_TOPIC,
    DIAGNOSTIC_ARRAY,
    EGO_STATE_TOPIC,
    JOINT_TRAJECTORY,
    LEAD_PREDICTION_TOPIC,
    PLAN_TOPIC,
    PLANNER_STATUS_TOPIC,
    SPEED_LIMIT_TOPIC,
)
from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.planners import available_planners, make_planner
from plannetx_ros.core.runtime.planner import InputBuffer, PlannerRuntimeConfig, braking_fallback
from plannetx_ros.core.types import SpeedLimit

from .bag import custom_data, read_raw
from .bagfile import BagWriter, prepare_output
from .cdr import to_rosbags, typestore
from .provenance import custom_data_from, planner_provenance

OUTPUTS = (PLAN_TOPIC, CONTROLS_TOPIC, PLANNER_STATUS_TOPIC)


@dataclasses.dataclass(frozen=True)
class ReplayResult:
    """What a replay wrote: output path, plans made, input messages copied, braking plans, notes."""

    path: str
    plans: int
    copied: int
    braking: int
    notes: tuple[str, ...]

    def format(self) -> str:
        lines = [f"replayed into {self.path}: {self.plans} plans, {self.copied} input messages copied, "
                 f"{self.braking} braking plans"]
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


def _deser(raw: bytes, typ: str) -> Any:
    return typestore().deserialize_cdr(raw, typ)


def replay(bag: str | Path, planner: str, out: str | Path, cfg: Optional[OcpConfig] = None,
           runtime: Optional[PlannerRuntimeConfig] = None, overwrite: bool = False,
           frame_id: str = ma.DEFAULT_FRAME) -> ReplayResult:
    """Re-plan the recorded inputs of ``bag`` with backend ``planner``; write the bag ``out``.

    ValueError for an unknown planner, a path that is not a bag, a bag without ego states, or an
    existing ``out`` (unless ``overwrite`` and it is a bag this package wrote).
    """
    cfg = cfg or OcpConfig()
    if planner not in available_planners():
        raise ValueError(f"unknown planner {planner!r}; valid planners: {', '.join(available_planners())}")
    runtime = runtime or PlannerRuntimeConfig(planner=planner)
    src = Path(bag)
    out = Path(out)
    if out.resolve() == src.resolve():
        raise ValueError("--out must differ from the input bag")
    msgs = list(read_raw(src))
    egos = [(t, raw) for topic, _, t, raw in msgs if topic == EGO_STATE_TOPIC]
    if not egos:
        raise ValueError(f"{src} holds no {EGO_STATE_TOPIC} message: nothing to replay")
    notes: list[str] = []
    recorded = custom_data(src).get("plannetx.ocp_hash", "")
    if recorded and cfg.config_hash() not in recorded.split(","):
        notes.append(f"the bag was planned with OcpConfig {recorded}, this replay uses {cfg.config_hash()}")

    # inputs by stamp / order, decoded once
    leads: dict[int, Optional[np.ndarray]] = {}
    for topic, typ, _, raw in msgs:
        if topic == LEAD_PREDICTION_TOPIC:
            try:
                lead, stamp = ma.msg_to_lead(_deser(raw, typ), cfg.horizon, cfg.t_d)
            except ValueError as exc:
                notes.append(f"lead prediction ignored: {exc}")
                continue
            leads[stamp] = lead
    lead_stamps = sorted(leads)
    limits: list[tuple[int, SpeedLimit]] = []
    for topic, typ, t, raw in msgs:
        if topic == SPEED_LIMIT_TOPIC:
            try:
                limits.append((t, ma.msg_to_speed_limit(_deser(raw, typ))))
            except ValueError as exc:
                notes.append(f"speed limit ignored: {exc}")
    paired = len(limits) == len(egos)
    limit_times = [t for t, _ in limits]

    prepare_output(out, overwrite, "output bag")
    p = make_planner(planner, cfg)
    prov = planner_provenance(p, cfg)
    custom = {**custom_data_from({planner: prov}), "plannetx.replay_of": str(src), "plannetx.replay_planner": planner}
    writer = BagWriter(out, custom_data=custom)
    cdr = ma.PlanCdrBuffer(cfg.horizon, cfg.t_d, frame_id)
    inputs = InputBuffer(cfg, runtime)
    copied = plans = braking = 0
    last_stamp: Optional[int] = None
    ego_index = 0
    try:
        for topic, typ, t, raw in msgs:
            if topic in OUTPUTS:
                continue
            writer.add_topic(topic, typ)
            writer.write(topic, t, raw)
            copied += 1
            if topic != EGO_STATE_TOPIC:
                continue
            try:
                x0, stamp = ma.msg_to_state(_deser(raw, typ))
            except ValueError as exc:
                notes.append(f"ego state ignored: {exc}")
                ego_index += 1
                continue
            i = bisect.bisect_right(lead_stamps, stamp) - 1
            if i >= 0:
                inputs.set_lead(leads[lead_stamps[i]], lead_stamps[i])
            if paired:
                limit_t, limit = limits[ego_index]
            else:
                j = bisect.bisect_right(limit_times, t) - 1
                limit_t, limit = limits[j] if j >= 0 else (limits[0] if limits else (None, None))
            if limit is not None:
                inputs.set_limit(limit, limit_t * 1e-9)
            ego_index += 1
            if last_stamp is not None and stamp < last_stamp:
                p.reset()  # time went back (a new scenario): forget warm starts, as the node does
            last_stamp = stamp
            t0 = time.perf_counter()
            decision = inputs.decide(x0, stamp, (limit_t if limit is not None else t) * 1e-9)
            if decision.problem is None:
                plan = braking_fallback(cfg, x0, planner, decision.reason, fallback=False)
            else:
                try:
                    plan = p.plan(decision.problem)
                except Exception as exc:  # noqa: BLE001 - a backend failure gets the node's braking plan
                    plan = braking_fallback(cfg, x0, planner, f"backend raised {type(exc).__name__}: {exc}")
            if not (np.all(np.isfinite(plan.states)) and np.all(np.isfinite(plan.controls))):
                plan = braking_fallback(cfg, x0, planner, "backend returned NaN/Inf")
            braking += plan.status.solver_status == "braking"
            traj, ctrl = cdr.fill(plan, stamp)
            extra = dict(decision.report)
            extra.update(event="plan", plans=plans + 1, latency_s=time.perf_counter() - t0, replay=True, **prov)
            status = to_rosbags(ma.status_to_msg(plan.status, stamp, planner, extra), DIAGNOSTIC_ARRAY)
            for k, (top, typ_, data) in enumerate(((PLAN_TOPIC, JOINT_TRAJECTORY, traj),
                                                   (CONTROLS_TOPIC, JOINT_TRAJECTORY, ctrl),
                                                   (PLANNER_STATUS_TOPIC, DIAGNOSTIC_ARRAY,
                                                    bytes(typestore().serialize_cdr(status, DIAGNOSTIC_ARRAY))))):
                writer.add_topic(top, typ_)
                writer.write(top, t + 1 + k, data)
            plans += 1
    finally:
        writer.close()
    return ReplayResult(str(out), plans, copied, braking, tuple(dict.fromkeys(notes)))
