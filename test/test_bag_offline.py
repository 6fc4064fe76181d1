"""Bags without a ROS graph: the writer (CRCs by an independent reader, splits, QoS), recovery after a
truncation, one-line errors for broken paths, refusal to overwrite, replay determinism, and compare
checked against a hand computation."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

import msg_adapters as ma
from msg_adapters.topics import (
    CONTROLS_TOPIC,
    DIAGNOSTIC_ARRAY,
    EGO_STATE_TOPIC,
    FLOAT64_MULTI_ARRAY,
    JOINT_TRAJECTORY,
    LEAD_PREDICTION_TOPIC,
    PLAN_TOPIC,
    PLANNER_STATUS_TOPIC,
    SPEED_LIMIT_TOPIC,
)
from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.scenarios import parse_scenario
from plannetx_ros.core.sim.closed_loop import ClosedLoopSim
from plannetx_ros.core.types import Plan, PlanStatus
from plannetx_ros.offline import bag_info, check_bag, load_run
from plannetx_ros.offline.bagfile import MARKER, BagWriter, validate_mcap
from plannetx_ros.offline.cdr import to_cdr

TS = get_typestore(Stores.ROS2_JAZZY)
CLI = [sys.executable, "-m", "plannetx_ros.cli"]
CFG = OcpConfig()


def _ego_cdr(x, stamp):
    return to_cdr(ma.state_to_msg(x, stamp), JOINT_TRAJECTORY)


def write_closed_loop_bag(path: Path, scenario: str = "cut_in_1", planner: str = "mpc", steps: int = 15,
                          plans: bool = True, step_ns: int = 50_000_000) -> Path:
    """A bag as the three nodes record it: the core simulator driven by ``planner`` (inputs, plans,
    controls, statuses; the steps' log times ``step_ns`` apart)."""
    sc = parse_scenario(scenario, None, CFG)
    sim = ClosedLoopSim(sc, CFG)
    p = make_planner(planner, CFG)
    buf = ma.PlanCdrBuffer(CFG.horizon, CFG.t_d)
    t = 1_000_000_000
    with BagWriter(path) as w:
        for topic, typ in ((LEAD_PREDICTION_TOPIC, JOINT_TRAJECTORY), (SPEED_LIMIT_TOPIC, FLOAT64_MULTI_ARRAY),
                           (EGO_STATE_TOPIC, JOINT_TRAJECTORY), (PLAN_TOPIC, JOINT_TRAJECTORY),
                           (CONTROLS_TOPIC, JOINT_TRAJECTORY), (PLANNER_STATUS_TOPIC, DIAGNOSTIC_ARRAY)):
            w.add_topic(topic, typ)
        for k in range(steps + 1):
            obs = sim.observe()
            stamp = k * int(CFG.t_d * 1e9)
            w.write(LEAD_PREDICTION_TOPIC, t, to_cdr(ma.lead_to_msg(obs.lead, stamp, CFG.t_d), JOINT_TRAJECTORY))
            w.write(SPEED_LIMIT_TOPIC, t + 1, to_cdr(ma.speed_limit_to_msg(obs.speed_limit), FLOAT64_MULTI_ARRAY))
            w.write(EGO_STATE_TOPIC, t + 2, _ego_cdr(obs.x0, stamp))
            plan = p.plan(obs.problem())
            if plans:
                traj, ctrl = buf.fill(plan, stamp)
                w.write(PLAN_TOPIC, t + 3, traj)
                w.write(CONTROLS_TOPIC, t + 4, ctrl)
                w.write(PLANNER_STATUS_TOPIC, t + 5, to_cdr(ma.status_to_msg(plan.status, stamp, planner,
                                                                             {"event": "plan"}), DIAGNOSTIC_ARRAY))
            t += step_ns
            if k < steps:
                sim.step(float(plan.controls[0]))
    return path


def _float_cdr(i: int) -> bytes:
    return to_cdr(ma.speed_limit_to_msg((float(i + 1), float(i + 1), math.inf)), FLOAT64_MULTI_ARRAY)


def test_writer_crcs_validate_with_mcap_and_rosbags_reads_qos_and_splits(tmp_path):
    bag = tmp_path / "b"
    qos = [{"history": "keep_last", "depth": 7, "reliability": "best_effort", "durability": "transient_local",
            "deadline": {"sec": 0, "nsec": 0}, "lifespan": {"sec": 0, "nsec": 0}, "liveliness": "automatic",
            "liveliness_lease_duration": {"sec": 0, "nsec": 0}, "avoid_ros_namespace_conventions": False}]
    with BagWriter(bag, max_bag_size=20_000, custom_data={"k": "v"}) as w:
        w.add_topic(SPEED_LIMIT_TOPIC, FLOAT64_MULTI_ARRAY, qos)
        for i in range(1000):
            w.write(SPEED_LIMIT_TOPIC, 10 ** 9 + i * 10 ** 7, _float_cdr(i))
    files = sorted(bag.glob("*.mcap"))
    assert len(files) >= 3  # split by size
    # every chunk CRC and the data-section CRC are set and validated by mcap's own reader
    assert sum(validate_mcap(f) for f in files) == 1000
    for f in files:
        with open(f, "rb") as fh:
            chunks = [r for r in StreamReader(fh, emit_chunks=True).records if type(r).__name__ == "Chunk"]
        assert chunks and all(c.uncompressed_crc != 0 and c.compression == "zstd" for c in chunks)
        with open(f, "rb") as fh:
            summary = make_reader(fh).get_summary()
        assert summary.statistics.message_count > 0
        (ch,) = summary.channels.values()
        assert yaml.safe_load(ch.metadata["offered_qos_profiles"])[0]["depth"] == 7
        assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
        assert summary.schemas[ch.schema_id].encoding == "ros2msg"
    with AnyReader([bag], default_typestore=TS) as r:
        (conn,) = r.connections
        assert conn.ext.offered_qos_profiles[0].depth == 7
        vals = [r.deserialize(raw, c.msgtype).data[0] for c, _, raw in r.messages()]
    assert vals == [float(i + 1) for i in range(1000)]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["custom_data"] == {"k": "v"} and meta["message_count"] == 1000
    assert meta["relative_file_paths"] == [f.name for f in sorted(files, key=lambda p: int(p.stem.rsplit("_", 1)[1]))]


def test_split_by_duration(tmp_path):
    with BagWriter(tmp_path / "d", max_bag_duration_s=1.0) as w:
        w.add_topic(SPEED_LIMIT_TOPIC, FLOAT64_MULTI_ARRAY)
        for i in range(50):  # 4.9 s of messages
            w.write(SPEED_LIMIT_TOPIC, i * 100_000_000, _float_cdr(i))
    assert len(list((tmp_path / "d").glob("*.mcap"))) == 5
    assert bag_info(tmp_path / "d").total == 50


def test_truncated_bag_is_reported_in_one_line_and_reindexed(tmp_path):
    bag = tmp_path / "k"
    w = BagWriter(bag, chunk_size=4096)
    w.add_topic(SPEED_LIMIT_TOPIC, FLOAT64_MULTI_ARRAY)
    for i in range(500):
        w.write(SPEED_LIMIT_TOPIC, 10 ** 9 + i, _float_cdr(i))
    w.flush()
    for i in range(500, 520):  # in the open chunk: what a SIGKILL loses
        w.write(SPEED_LIMIT_TOPIC, 10 ** 9 + i, _float_cdr(i))
    (f,) = bag.glob("*.mcap")  # the writer is never closed (as after SIGKILL): no summary, no metadata.yaml
    with open(f, "r+b") as fh:  # and a partly written last chunk
        fh.seek(0, 2)
        fh.write(b"\x06" + (500).to_bytes(8, "little") + b"\x00" * 40)
    for path in (bag, f):
        out = subprocess.run(CLI + ["bag-info", str(path)], capture_output=True, text=True, timeout=120)
        assert out.returncode == 2 and "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1
        assert "bag-reindex" in out.stderr
    out = subprocess.run(CLI + ["bag-reindex", str(bag)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert (bag / (f.name + ".damaged")).exists()  # the original is kept, never deleted
    assert validate_mcap(f) == 500
    with AnyReader([bag], default_typestore=TS) as r:
        vals = [r.deserialize(raw, c.msgtype).data[0] for c, _, raw in r.messages()]
    assert vals == [float(i + 1) for i in range(500)]
    assert check_bag(bag) == bag


@pytest.mark.parametrize("make", ["missing", "file", "empty_dir", "garbage_mcap", "bad_yaml"])
def test_bag_info_on_a_broken_or_non_bag_path_says_what_is_wrong(tmp_path, make):
    p = tmp_path / "x"
    if make == "file":
        p.write_text("hello")
    elif make == "empty_dir":
        p.mkdir()
    elif make == "garbage_mcap":
        p.mkdir()
        (p / "x_0.mcap").write_bytes(b"not an mcap file at all")
        (p / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": {
            "relative_file_paths": ["x_0.mcap"]}}))
    elif make == "bad_yaml":
        write_closed_loop_bag(p, steps=2)
        (p / "metadata.yaml").write_text("just: [text")
    out = subprocess.run(CLI + ["bag-info", str(p)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and str(p) in out.stderr


def test_outputs_are_never_overwritten_unless_written_by_us(tmp_path):
    src = write_closed_loop_bag(tmp_path / "src", steps=3)
    mine = tmp_path / "user"
    mine.mkdir()
    (mine / "notes.txt").write_text("precious")
    for cmd in (["replay", str(src), "--planner", "brake", "--out", str(mine)],
                ["replay", str(src), "--planner", "brake", "--out", str(mine), "--overwrite"],
                ["compare", str(src), "--out", str(mine), "--no-plots"],
                ["compare", str(src), "--out", str(mine), "--no-plots", "--overwrite"],
                ["demo-nodes", "--out", str(mine)], ["demo-nodes", "--out", str(mine), "--overwrite"],
                ["demo-nodes", "--out", "."]):
        out = subprocess.run(CLI + cmd, capture_output=True, text=True, timeout=120, cwd=tmp_path)
        assert out.returncode == 2 and "error:" in out.stderr and "Traceback" not in out.stderr, (cmd, out.stderr)
    assert (mine / "notes.txt").read_text() == "precious" and sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["src", "user"]
    # what a command wrote itself it may replace with --overwrite, and only that
    rep = tmp_path / "rep"
    for extra in ([], ["--overwrite"]):
        out = subprocess.run(CLI + ["replay", str(src), "--planner", "brake", "--out", str(rep)] + extra,
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
    assert (rep / MARKER).exists() and load_run(rep).backends() == ["brake"] * 4


def test_replay_is_deterministic_and_equals_the_recorded_planner(tmp_path):
    src = write_closed_loop_bag(tmp_path / "src", planner="mpc", steps=12)
    outs = []
    for i in range(2):
        out = subprocess.run(CLI + ["replay", str(src), "--planner", "mpc", "--out", str(tmp_path / f"r{i}")],
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        outs.append(tmp_path / f"r{i}")

    def raw(bag, topic):
        with AnyReader([bag], default_typestore=TS) as r:
            return [bytes(x) for c, _, x in r.messages(connections=[c for c in r.connections if c.topic == topic])]

    for topic in (PLAN_TOPIC, CONTROLS_TOPIC):
        assert raw(outs[0], topic) == raw(outs[1], topic) == raw(src, topic)  # byte for byte
    for topic in (EGO_STATE_TOPIC, LEAD_PREDICTION_TOPIC, SPEED_LIMIT_TOPIC):
        assert raw(outs[0], topic) == raw(src, topic)  # inputs copied
    run = load_run(outs[0])
    assert sorted(run.plans) == sorted(run.ego) and len(run.plans) == 13
    timing = {"solve_time_s", "latency_s", "speed_limit_age_s"}
    s0 = [{k: v for k, v in run.status[s].items() if k not in timing} for s in sorted(run.status)]
    r1 = load_run(outs[1])
    assert s0 == [{k: v for k, v in r1.status[s].items() if k not in timing} for s in sorted(r1.status)]
    assert run.status[0]["ocp_hash"] == CFG.config_hash()
    prov = json.loads(run.custom["plannetx.backends"])
    assert prov["mpc"]["ocp_hash"] == CFG.config_hash()


def test_replay_through_a_learned_backend_records_its_checkpoint_hash(tmp_path):
    from plannetx_ros.core.planners.learned import shipped_checkpoint
    from plannetx_ros.offline.provenance import file_hash

    src = write_closed_loop_bag(tmp_path / "src", planner="brake", steps=4, plans=False)
    from plannetx_ros.offline.replay import replay

    res = replay(src, "plannetx", tmp_path / "out")
    assert res.plans == 5
    run = load_run(tmp_path / "out")
    assert {v["checkpoint_hash"] for v in run.status.values()} == {file_hash(shipped_checkpoint("plannetx"))}
    assert "plannetx" in bag_info(tmp_path / "out").format()


def _plan(x0, s_off, u0, n):
    states = np.zeros((n + 1, 4))
    states[:, 0] = x0[0] + s_off + np.arange(n + 1)
    states[0] = x0
    controls = np.full(n, u0)
    return Plan(states, controls, PlanStatus(planner="p", success=True, solver_status="ok", solve_time_s=0.0))


def test_compare_numbers_match_a_hand_computation(tmp_path):
    """Two known bags: plan B = plan A + 2 m in s at stages 1..N, u0 differs by 3, driven s differs by 1."""
    n, td = CFG.horizon, CFG.t_d
    buf = ma.PlanCdrBuffer(n, td)
    solve = {"a": [0.001, 0.002, 0.003, 0.004], "b": [0.010, 0.020, 0.030, 0.040]}
    for name, s_off, u0, ds in (("a", 0.0, 1.0, 0.0), ("b", 2.0, 4.0, 1.0)):
        with BagWriter(tmp_path / name) as w:
            for topic, typ in ((EGO_STATE_TOPIC, JOINT_TRAJECTORY), (PLAN_TOPIC, JOINT_TRAJECTORY),
                               (CONTROLS_TOPIC, JOINT_TRAJECTORY), (PLANNER_STATUS_TOPIC, DIAGNOSTIC_ARRAY)):
                w.add_topic(topic, typ)
            for k in range(4):
                stamp = k * int(td * 1e9)
                x = np.array([10.0 * k + ds, 10.0, 0.0, 0.0])
                w.write(EGO_STATE_TOPIC, 10 ** 9 + 10 * k, _ego_cdr(x, stamp))
                plan = _plan(np.array([10.0 * k, 10.0, 0.0, 0.0]), s_off, u0, n)
                traj, ctrl = buf.fill(plan, stamp)
                w.write(PLAN_TOPIC, 10 ** 9 + 10 * k + 1, traj)
                w.write(CONTROLS_TOPIC, 10 ** 9 + 10 * k + 2, ctrl)
                st = PlanStatus(planner=name, success=k != 2, solver_status="ok" if k != 2 else "failed",
                                solve_time_s=solve[name][k], fallback_used=name == "b" and k == 3)
                w.write(PLANNER_STATUS_TOPIC, 10 ** 9 + 10 * k + 3,
                        to_cdr(ma.status_to_msg(st, stamp, name, {"event": "plan"}), DIAGNOSTIC_ARRAY))
    out = tmp_path / "cmp"
    res = subprocess.run(CLI + ["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    rep = json.loads((out / "report.json").read_text())
    (pair,) = rep["pairs"]
    ol = pair["open_loop"]
    # trajectory MSE: s differs by 2 at stages 1..N, v, a, j equal -> s: 4, mean over 4 components: 1
    assert pair["common_plans"] == 4
    assert ol["traj_mse_s"] == pytest.approx(4.0) and ol["traj_mse"] == pytest.approx(1.0)
    assert ol["traj_mse_v"] == ol["traj_mse_a"] == ol["traj_mse_j"] == 0.0
    assert ol["policy_mse"] == pytest.approx(9.0)
    assert pair["first_control"]["mean_abs"] == pytest.approx(3.0) == pair["first_control"]["max_abs"]
    # driven: ego s differs by 1 m at every common stamp, v and a equal
    assert pair["driven"] == {"steps": 4, "d_s": pytest.approx(1.0), "d_v": 0.0, "d_a": 0.0}
    a, b = rep["bags"]
    assert a["planning_time"]["median_ms"] == pytest.approx(2.5) and b["planning_time"]["max_ms"] == pytest.approx(40.0)
    assert a["planning_time"]["mean_ms"] == pytest.approx(2.5) and b["planning_time"]["p95_ms"] == pytest.approx(38.5)
    assert a["non_success"] == b["non_success"] == 1 and (a["fallbacks"], b["fallbacks"]) == (0, 1)
    assert a["solver_status"] == {"ok": 3, "failed": 1} and a["backends"] == {"a": 4}
    # driven metrics: the one definition (core.evaluation.metrics) over the ego states
    assert a["closed_loop"]["steps"] == 3 and a["closed_loop"]["v_max"] == 10.0
    for f in ("report.md", "trajectories.png", "gap.png", "plan_fan.png", "planning_time_cdf.png"):
        assert (out / f).stat().st_size > 0
    md = (out / "report.md").read_text()
    assert "| a | b | 4 | 1.000 |" in md


def test_launch_finds_its_params_in_a_colcon_install_and_refuses_to_start_without(tmp_path, monkeypatch):
    from plannetx_ros.commands import launch

    monkeypatch.delenv("PLANNETX_PARAMS_DIR", raising=False)
    monkeypatch.setattr(launch, "__file__", str(tmp_path / "nowhere" / "plannetx_ros" / "commands" / "launch.py"))
    monkeypatch.setattr(launch.sys, "prefix", str(tmp_path / "pyprefix"))
    install = tmp_path / "install" / "plannetx_ros"  # colcon's layout: <install>/<pkg>/share/...
    (install / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (install / "share" / "ament_index" / "resource_index" / "packages" / "plannetx_ros").write_text("")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(install))
    with pytest.raises(ValueError, match="no params folder with ocp.yaml found"):
        launch.params_dir()
    params = install / "share" / "plannetx_ros" / "params"
    params.mkdir(parents=True)
    (params / "ocp.yaml").write_text("{}\n")
    assert launch.params_dir() == params
    out = subprocess.run(CLI + ["launch", "--no-logger"], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PLANNETX_PARAMS_DIR": str(tmp_path / "empty")})
    assert out.returncode == 2 and "holds no ocp.yaml" in out.stderr and "Traceback" not in out.stderr
