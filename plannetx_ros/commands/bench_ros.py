"""`plannetx-ros bench ros` and `bench logger` (old spelling `bench-ros latency|logger`): ROS figures for BENCHMARKS.md.

latency: a planner process (console script, own domain); this process publishes lead prediction,
speed limit and ego state at ``--rate`` Hz (inputs sampled from the paper's distribution, seeded)
and measures wall time from publishing ``scenario/ego_state`` to receiving ``planner/plan``, per
backend (switched with the ``planner`` parameter), against the backend's own solve_time_s from
planner/status. ``--floor`` also runs a bare rclpy relay (``_relay.py``: no planning, no parameter
services, the planner's executor, the same three inputs received and dropped) on its own topics
through the whole run and sends it an ego state half a period after each of the planner's, so both
see ``--rate`` Hz on the same machine at the same moments (this shared machine's speed drifts within
minutes: a floor measured once at the start does not hold for the last backend). Per backend: its
added latency over the relay, (latency - own solve) minus the relay's latency, at the median and at
p99 (issue 15's target: at most 1.0 and 2.0 ms).

logger: an mcap_logger process records 4 interface topics that this process publishes at ``--rate``
messages/s in total for ``--duration`` s; after SIGINT the bag is read back with rosbags and
compared with what was sent (loss) and the sustained rate (throughput).
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Optional

import numpy as np

from ._jsonio import dumps

TARGET_MEDIAN_MS, TARGET_P99_MS = 1.0, 2.0  # issue 15: the planner's added latency over the bare relay


def _q(a: list[float], q: float) -> float:
    return float(np.quantile(np.asarray(a), q)) if a else float("nan")


FLOOR_NAMESPACE = "/plannetx_floor"  # the relay's topics: beside the planner's, never answering its inputs


def _stats(lat: list[float], st: list[float], inside: list[float]) -> dict[str, float]:
    over = [a - b for a, b in zip(lat, st)]
    work = [a - b for a, b in zip(inside, st)]  # inside the node, ego received -> plan published, minus own solve
    return {"n": len(lat), "node_work_median_ms": 1e3 * _q(work, 0.5), "node_work_p99_ms": 1e3 * _q(work, 0.99),
            "latency_median_ms": 1e3 * _q(lat, 0.5), "latency_p99_ms": 1e3 * _q(lat, 0.99),
            "solve_median_ms": 1e3 * _q(st, 0.5), "solve_p99_ms": 1e3 * _q(st, 0.99),
            "overhead_median_ms": 1e3 * _q(over, 0.5), "overhead_p99_ms": 1e3 * _q(over, 0.99),
            "in_node_median_ms": 1e3 * _q(inside, 0.5), "in_node_p99_ms": 1e3 * _q(inside, 0.99),
            "p99_latency_minus_p99_solve_ms": 1e3 * (_q(lat, 0.99) - _q(st, 0.99))}


def latency(args: argparse.Namespace) -> dict[str, Any]:
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory

    import msg_adapters as ma
    from msg_adapters.topics import (
        EGO_STATE,
        EGO_STATE_TOPIC,
        LEAD_PREDICTION,
        LEAD_PREDICTION_TOPIC,
        PLAN,
        PLAN_TOPIC,
        PLANNER_STATUS,
        PLANNER_STATUS_TOPIC,
        SPEED_LIMIT,
        SPEED_LIMIT_TOPIC,
        interface_qos,
    )

    from ..core.config import OcpConfig
    from ..core.planners import available_planners
    from ..core.sampling import sample_problem
    from ._ros_client import RosClient
    from .launch import NodeGroup, ros_env

    cfg = OcpConfig()
    names = [n for n in args.planners.split(",") if n] or [n for n in ("mpc", "brake", "mpc_casadi", "plannetx")
                                                              if n in available_planners()]
    if args.planners == "all":
        names = list(available_planners())
    for n in names:
        if n not in available_planners():
            raise ValueError(f"--planners: unknown planner {n!r}; valid: {', '.join(available_planners())} (or all)")
    rng = np.random.default_rng(args.seed)
    problems = [sample_problem(rng, cfg)[0] for _ in range(args.count)]
    group = NodeGroup(args.domain_id, log_dir=Path(args.log_dir) if args.log_dir else None)
    client = RosClient(args.domain_id, "bench_latency")
    q = interface_qos(10)
    # per side ("planner" / "floor"): stamp -> plan received (perf_counter s), own solve time, in-node latency
    recv: dict[str, dict[int, float]] = {"planner": {}, "floor": {}}
    solve: dict[str, dict[int, float]] = {"planner": {}, "floor": {}}
    internal: dict[str, dict[int, float]] = {"planner": {}, "floor": {}}

    def on_plan(side: str) -> Any:
        return lambda m: recv[side].setdefault(ma.msg_stamp_ns(m), time.perf_counter())

    def on_status(side: str) -> Any:
        def cb(m: Any) -> None:
            v, stamp = ma.msg_to_status(m)
            if v.get("event") == "plan":
                solve[side][stamp] = float(v["solve_time_s"])
                internal[side][stamp] = float(v.get("latency_s", "nan"))
        return cb

    subs = {}
    for side, ns in (("planner", ""), ("floor", FLOOR_NAMESPACE)):
        plan_topic = f"{ns}/{PLAN}" if ns else PLAN_TOPIC
        status_topic = f"{ns}/{PLANNER_STATUS}" if ns else PLANNER_STATUS_TOPIC
        subs[side] = (client.node.create_subscription(JointTrajectory, plan_topic, on_plan(side), q),
                      client.node.create_subscription(DiagnosticArray, status_topic, on_status(side), q))
    pub_ego = client.node.create_publisher(JointTrajectory, EGO_STATE_TOPIC, q)
    pub_floor = client.node.create_publisher(JointTrajectory, f"{FLOOR_NAMESPACE}/{EGO_STATE}", q)
    pub_lead = client.node.create_publisher(JointTrajectory, LEAD_PREDICTION_TOPIC, q)
    pub_lim = client.node.create_publisher(Float64MultiArray, SPEED_LIMIT_TOPIC, q)
    pubs = {"planner": (pub_lead, pub_lim, pub_ego),
            "floor": (client.node.create_publisher(JointTrajectory, f"{FLOOR_NAMESPACE}/{LEAD_PREDICTION}", q),
                      client.node.create_publisher(Float64MultiArray, f"{FLOOR_NAMESPACE}/{SPEED_LIMIT}", q),
                      pub_floor)}
    from ._calib import describe, machine_speed

    results: dict[str, Any] = {"machine_speed": machine_speed(), "rate_hz": args.rate, "floor": bool(args.floor)}
    print(describe(results["machine_speed"]), flush=True)
    stamp = 0

    def ask(side: str, prob: Any) -> Optional[tuple[float, float, float]]:
        """One ego state to ``side``; (latency, own solve, in-node latency) in s, or None if unanswered."""
        nonlocal stamp
        stamp += 20_000_000
        lead, lim, pub = pubs[side]
        lead.publish(ma.lead_to_msg(prob.lead, stamp, cfg.t_d))
        lim.publish(ma.speed_limit_to_msg(prob.speed_limit))
        msg = ma.state_to_msg(prob.x0, stamp)
        t_pub = time.perf_counter()
        pub.publish(msg)
        client.spin_until(lambda s=stamp: s in recv[side] and s in solve[side], timeout=5.0)
        if stamp not in recv[side] or stamp not in solve[side]:
            return None
        return recv[side][stamp] - t_pub, solve[side][stamp], internal[side].get(stamp, float("nan"))

    def wait_until(t: float) -> None:
        while time.perf_counter() < t:
            client.executor.spin_once(timeout_sec=max(0.0, t - time.perf_counter()))

    def measure(name: str) -> None:
        # each period: the planner's ego state (with its lead prediction and speed limit), then, half a
        # period later, the relay's: both see --rate Hz and the same machine, interleaved message by message
        period = 1.0 / args.rate
        got: dict[str, tuple[list[float], list[float], list[float]]] = {"planner": ([], [], []), "floor": ([], [], [])}
        lost = {"planner": 0, "floor": 0}
        t_next = time.perf_counter()
        for i, prob in enumerate([problems[0]] * args.warmup + problems):
            for side in ("planner", "floor") if args.floor else ("planner",):
                r = ask(side, prob)
                if i >= args.warmup:
                    if r is None:
                        lost[side] += 1
                    else:
                        for acc, v in zip(got[side], r):
                            acc.append(v)
                t_next += period / 2 if args.floor else period
                wait_until(t_next)
        res = _stats(*got["planner"])
        res["lost"] = lost["planner"]
        line = (f"{name:15s} n={res['n']:4d} latency median {res['latency_median_ms']:.3f} ms, "
                f"p99 {res['latency_p99_ms']:.3f} ms | own solve median {res['solve_median_ms']:.3f} ms | "
                f"latency - own solve median {res['overhead_median_ms']:.3f} ms, p99 {res['overhead_p99_ms']:.3f} ms")
        if args.floor:
            fl = _stats(*got["floor"])
            fl["lost"] = lost["floor"]
            res["floor"] = fl
            res["added_median_ms"] = res["overhead_median_ms"] - fl["latency_median_ms"]
            res["added_p99_ms"] = res["overhead_p99_ms"] - fl["latency_p99_ms"]
            res["target_met"] = bool(res["added_median_ms"] <= TARGET_MEDIAN_MS and res["added_p99_ms"] <= TARGET_P99_MS
                                     and res["lost"] == 0)
            line += (f" | relay median {fl['latency_median_ms']:.3f} ms, p99 {fl['latency_p99_ms']:.3f} ms | "
                     f"added over the relay median {res['added_median_ms']:.3f} ms, p99 {res['added_p99_ms']:.3f} ms"
                     f" | in-node work beyond the solve median {res['node_work_median_ms']:.3f} ms (relay "
                     f"{fl['node_work_median_ms']:.3f} ms)")
        results[name] = res
        print(line, flush=True)

    relay: Optional[subprocess.Popen] = None
    try:
        if args.floor:
            # the transport floor: a bare rclpy relay on its own topics, alive through the whole run
            relay = subprocess.Popen([sys.executable, "-m", "plannetx_ros.commands._relay", "--namespace",
                                      FLOOR_NAMESPACE, "--executor", args.floor_executor],
                                     env=ros_env(args.domain_id), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            if not client.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs["floor"])
                                     and all(s.get_publisher_count() > 0 for s in subs["floor"]), 60.0):
                raise RuntimeError("the relay did not connect within 60 s")
        group.start("planner", {"planner": names[0], "preload_planners": names})
        if not client.spin_until(lambda: pub_ego.get_subscription_count() > 0 and pub_lead.get_subscription_count() > 0
                                 and all(s.get_publisher_count() > 0 for s in subs["planner"]), 120.0):
            raise RuntimeError("the planner did not connect within 120 s")
        client.param_client(timeout=60.0)
        for name in names:
            ok, reason = client.set_planner(name, timeout=120.0)
            if not ok:
                print(f"{name}: skipped ({reason})")
                continue
            measure(name)
    finally:
        group.stop()
        if relay is not None:
            relay.send_signal(signal.SIGINT)
            try:
                relay.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                relay.kill()
                relay.wait()
        client.close()
    if args.floor:
        measured = [n for n in names if n in results]
        print(f"added latency over the relay (target: median <= {TARGET_MEDIAN_MS:g} ms, p99 <= {TARGET_P99_MS:g} ms, "
              f"no plan lost), {args.rate:g} Hz:")
        for n in measured:
            r = results[n]
            print(f"  {n:15s} median {r['added_median_ms']:7.3f} ms  p99 {r['added_p99_ms']:7.3f} ms  "
                  f"{'met' if r['target_met'] else 'NOT met'}")
        results["target_met"] = bool(measured) and all(results[n]["target_met"] for n in measured)
    return results


def logger(args: argparse.Namespace) -> dict[str, Any]:
    import tempfile

    from diagnostic_msgs.msg import DiagnosticArray
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    from trajectory_msgs.msg import JointTrajectory

    import msg_adapters as ma
    from msg_adapters.topics import (
        EGO_STATE_TOPIC,
        LEAD_PREDICTION_TOPIC,
        PLAN_TOPIC,
        PLANNER_STATUS_TOPIC,
        interface_qos,
    )

    from ..core.config import OcpConfig
    from ..core.planners import make_planner
    from ..core.prediction import predict_lead
    from ..core.types import PlanningProblem
    from ._ros_client import RosClient
    from .launch import NodeGroup

    cfg = OcpConfig()
    bag = Path(args.bag) if args.bag else Path(tempfile.mkdtemp(prefix="plannetx_bench_")) / "bag"
    lead = predict_lead(40.0, 20.0, -1.0, cfg.horizon, cfg.t_d, cfg.t_acc)
    plan = make_planner("brake", cfg).plan(PlanningProblem(np.array([0.0, 20.0, 0.0, 0.0]), lead))
    topics = {EGO_STATE_TOPIC: JointTrajectory, LEAD_PREDICTION_TOPIC: JointTrajectory,
              PLAN_TOPIC: JointTrajectory, PLANNER_STATUS_TOPIC: DiagnosticArray}
    group = NodeGroup(args.domain_id, log_dir=Path(args.log_dir) if args.log_dir else None)
    client = RosClient(args.domain_id, "bench_logger")
    q = interface_qos(1000)
    pubs = {t: client.node.create_publisher(c, t, q) for t, c in topics.items()}
    sent = {t: 0 for t in topics}
    try:
        proc = group.start("mcap_logger", {"output": str(bag), "topics": list(topics), "status_period_s": 1.0})
        if not client.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 60.0):
            raise ValueError("logger did not subscribe")
        names = list(topics)
        period = 1.0 / args.rate
        n_total = int(args.duration * args.rate)
        t0 = time.perf_counter()
        for i in range(n_total):
            topic = names[i % len(names)]
            stamp = i * 1_000_000
            if topic == EGO_STATE_TOPIC:
                msg = ma.state_to_msg([float(i), 20.0, 0.0, 0.0], stamp)
            elif topic == LEAD_PREDICTION_TOPIC:
                msg = ma.lead_to_msg(lead, stamp, cfg.t_d)
            elif topic == PLAN_TOPIC:
                msg = ma.plan_to_msgs(plan, stamp, cfg.t_d)[0]
            else:
                msg = ma.status_to_msg(plan.status, stamp, "brake", {"plans": i})
            pubs[topic].publish(msg)
            sent[topic] += 1
            t_next = t0 + (i + 1) * period
            while True:
                left = t_next - time.perf_counter()
                if left <= 0:
                    break
                time.sleep(min(left, 0.0005))
        t_send = time.perf_counter() - t0
        # let the logger take everything queued, then stop it like a user would
        client.spin_until(lambda: False, timeout=0.5)
        proc.send_signal(signal.SIGINT)
        proc.wait(60)
    finally:
        group.stop()
        client.close()
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        got = {c.topic: 0 for c in r.connections}
        times = []
        size = 0
        for c, t, raw in r.messages():
            got[c.topic] += 1
            times.append(t)
            size += len(raw)
    span = (max(times) - min(times)) * 1e-9 if times else float("nan")
    res = {"sent": sum(sent.values()), "recorded": sum(got.values()), "lost": sum(sent.values()) - sum(got.values()),
           "per_topic": {t: {"sent": sent[t], "recorded": got.get(t, 0)} for t in topics},
           "send_rate_hz": sum(sent.values()) / t_send, "recorded_rate_hz": sum(got.values()) / span,
           "payload_mb": size / 1e6, "payload_mb_per_s": size / 1e6 / span, "bag": str(bag)}
    print(f"sent {res['sent']} in {t_send:.1f} s ({res['send_rate_hz']:.0f} msg/s), recorded {res['recorded']}, "
          f"lost {res['lost']}; recorded rate {res['recorded_rate_hz']:.0f} msg/s, {res['payload_mb_per_s']:.2f} MB/s")
    return res


def _common(x: argparse.ArgumentParser) -> None:
    x.add_argument("--domain-id", type=int, default=int(os.environ.get("PLANNETX_BENCH_DOMAIN", "58")),
                   help="ROS domain of the benchmark's nodes (default %(default)s, $PLANNETX_BENCH_DOMAIN)")
    x.add_argument("--json", default="", help="also write the results to this new JSON file (default: none)")
    x.add_argument("--overwrite", action="store_true", help="replace an existing --json file")
    x.add_argument("--log-dir", default="", help="folder for the node processes' logs (default: none)")


def register_latency(a: argparse.ArgumentParser) -> None:
    """Options of ``bench ros`` (``ego_state`` -> ``plan`` latency across processes)."""
    a.add_argument("--planners", default="", help="comma-separated backends, or all (default: mpc, brake, "
                   "mpc_casadi, plannetx where registered)")
    a.add_argument("--rate", type=float, default=50.0, help="ego states per second (default %(default)s)")
    a.add_argument("--count", type=int, default=500, help="measured messages per backend (default %(default)s)")
    a.add_argument("--warmup", type=int, default=20, help="unmeasured messages first (default %(default)s)")
    a.add_argument("--seed", type=int, default=0, help="seed of the sampled inputs (default %(default)s)")
    a.add_argument("--floor", action="store_true",
                   help="also measure a bare rclpy relay (no planning, no parameter services) the same way, "
                        "alternating with the planner message by message: the floor that rclpy, Fast DDS and this "
                        "machine put under every backend, and each backend's added latency over it")
    a.add_argument("--floor-executor", choices=("direct", "single"), default="direct",
                   help="the relay's executor: direct (the planner's default) or rclpy's SingleThreadedExecutor "
                        "(default %(default)s)")
    _common(a)
    a.set_defaults(func=run, which="latency")


def register_logger(b: argparse.ArgumentParser) -> None:
    """Options of ``bench logger`` (the mcap_logger's loss and throughput)."""
    b.add_argument("--rate", type=float, default=1000.0,
                   help="messages/s in total across 4 topics (default %(default)s)")
    b.add_argument("--duration", type=float, default=60.0, help="seconds of publishing (default %(default)s)")
    b.add_argument("--bag", default="", help="bag folder to write (default: a new temporary folder)")
    _common(b)
    b.set_defaults(func=run, which="logger")


def register(p: argparse.ArgumentParser) -> None:
    """``bench-ros latency|logger``: the old spelling of ``bench ros`` and ``bench logger``."""
    sub = p.add_subparsers(dest="which", required=True)
    register_latency(sub.add_parser("latency", help="ego_state -> plan latency across processes, per backend"))
    register_logger(sub.add_parser("logger", help="logger loss and throughput"))
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.json and Path(args.json).exists() and not args.overwrite:
        raise ValueError(f"--json: {args.json} already exists (pass --overwrite to replace it)")
    res = latency(args) if args.which == "latency" else logger(args)
    if args.json:
        Path(args.json).write_text(dumps(res, indent=2))
    return 0
