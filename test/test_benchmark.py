"""`plannetx-ros benchmark` end to end on tiny suites, resume and refusal, and determinism: serial ==
worker processes == Ray."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from plannetx_ros.cli import main
from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.evaluation import trajectory_distance
from plannetx_ros.core.evaluation.runner import Job, JobStore, execute
from plannetx_ros.core.scenarios import synthetic_suite

CFG = OcpConfig()
COMMONROAD = Path(os.environ.get("PLANNETX_COMMONROAD_DATA", "/work/shared/data/commonroad"))


def _strict_json(path: Path):
    def bad(name):
        raise AssertionError(f"{path} holds a bare {name}")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=bad)


def _bench(out: Path, *extra: str) -> int:
    return main(["benchmark", "--out", str(out), "--planners", "mpc,brake", "--limit", "4", "--timing-reps", "2",
                 "--timing-instances", "4", "--worst", "2", *extra])


def test_cli_end_to_end_writes_results_table_and_plots(tmp_path, capsys):
    out = tmp_path / "bench"
    assert _bench(out) == 0
    res = _strict_json(out / "results.json")
    assert res["settings"]["planners"] == ["mpc", "brake"] and res["settings"]["reference"] == "mpc"
    assert {r["scenario"] for r in res["runs"]} == {s.name for s in synthetic_suite(1540, limit=4)}
    assert len(res["runs"]) == 8 and res["jobs_run"] == 8
    # the distance of one run, recomputed from the job files with the one definition
    store = JobStore(out)
    row = next(r for r in res["runs"] if r["planner"] == "brake")
    a, b = (store.read(f"{p}/{row['scenario']}")["trace"] for p in ("mpc", "brake"))
    d = trajectory_distance(np.array([a["s"], a["v"], a["a"]]).T, np.array([b["s"], b["v"], b["a"]]).T)
    assert (row["d_s"], row["d_v"], row["d_a"]) == pytest.approx(d) and d[0] > 0
    agg = res["aggregate"]["brake"]["all"]
    assert agg["scenarios"] == 4 and agg["d_s"] == pytest.approx(np.mean([r["d_s"] for r in res["runs"]
                                                                           if r["planner"] == "brake"]))
    assert res["aggregate"]["mpc"]["all"]["collision_front"] == 0 and res["aggregate"]["mpc"]["all"]["d_s"] is None
    assert set(res["timing"]) == {"mpc", "brake"} and res["timing"]["mpc"]["planning"]["p95_ms"] > 0
    table = (out / "table.md").read_text(encoding="utf-8")
    assert "Avg ‖Δs‖" in table and "MPC (`mpc`)" in table and "6.440" in table and "## Per scenario kind" in table
    import matplotlib.image as mpimg

    pngs = sorted((out / "plots").glob("*.png"))
    names = {p.name for p in pngs}
    assert {"distance_s.png", "planning_time_cdf.png"} <= names and sum(n.startswith("worst_") for n in names) == 2
    for p in pngs:
        img = mpimg.imread(p)
        assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert "Avg ‖Δs‖" in capsys.readouterr().out


def test_refuses_a_folder_that_is_not_a_benchmark_output(tmp_path, capsys):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine", encoding="utf-8")
    assert _bench(foreign) == 2
    assert "is not a benchmark output" in capsys.readouterr().err
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]
    (tmp_path / "file").write_text("x", encoding="utf-8")
    assert _bench(tmp_path / "file") == 2 and "is not a folder" in capsys.readouterr().err


@pytest.mark.slow
def test_resume_after_an_interruption_and_refusal_of_other_settings(tmp_path, capsys):
    out = tmp_path / "bench"
    assert _bench(out, "--timing-reps", "0") == 0
    first = _strict_json(out / "results.json")
    victim = JobStore(out).path("brake/" + first["runs"][-1]["scenario"])
    victim.unlink()                                        # as if interrupted before this job finished
    assert _bench(out, "--timing-reps", "0") == 0
    again = _strict_json(out / "results.json")
    assert again["jobs_run"] == 1 and victim.is_file()
    strip = lambda rows: [{k: v for k, v in r.items() if not k.startswith("plan_time")} for r in rows]  # noqa: E731
    assert strip(again["runs"]) == strip(first["runs"])
    capsys.readouterr()
    # same folder, other settings: refused, nothing touched
    before = sorted(p.name for p in out.iterdir())
    assert _bench(out, "--limit", "3") == 2
    assert "holds a benchmark of other settings (differs in limit, scenario_hash, scenarios)" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == before


@pytest.mark.parametrize("argv, message", [
    (["--planners", "mpc,nope"], "unknown planner 'nope'; valid planners: "),
    (["--reference", "nope"], "unknown planner 'nope'"),
    (["--suite", "/nonexistent/x.xml"], "neither 'synthetic' nor an existing file or folder"),
    (["--workers", "0"], "--workers must be >= 1"),
    (["--limit", "-1"], "--limit must be >= 0"),
])
def test_bad_input_is_one_line(tmp_path, capsys, argv, message):
    assert main(["benchmark", "--out", str(tmp_path / "b"), "--limit", "1", "--planners", "mpc", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "b").exists()


def _records(root: Path, jobs) -> list[dict]:
    store = JobStore(root)
    out = []
    for j in jobs:
        r = store.read(j.key)
        r["metrics"] = {k: v for k, v in r["metrics"].items() if not k.startswith("plan_time")}
        r["trace"].pop("solve_time_s")
        out.append(r)
    return out


def _jobs(planners=("mpc", "plannetx")):
    return [Job(sc, p, CFG) for sc in synthetic_suite(1540, limit=4) for p in planners]


def test_same_seed_same_results_serial(tmp_path):
    jobs = _jobs(("mpc", "brake"))
    assert execute(jobs, JobStore(tmp_path / "a")) == len(jobs)
    assert execute(list(reversed(jobs)), JobStore(tmp_path / "b")) == len(jobs)   # order does not matter
    assert _records(tmp_path / "a", jobs) == _records(tmp_path / "b", jobs)
    assert execute(jobs, JobStore(tmp_path / "a")) == 0                            # all done: nothing reruns


@pytest.mark.slow
def test_serial_equals_worker_processes(tmp_path):
    jobs = _jobs()
    execute(jobs, JobStore(tmp_path / "serial"))
    execute(jobs, JobStore(tmp_path / "pool"), workers=2)
    assert _records(tmp_path / "serial", jobs) == _records(tmp_path / "pool", jobs)


@pytest.mark.slow
def test_serial_equals_ray(tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is an optional extra (pip install '.[ray]'); CI installs it")
    jobs = _jobs()
    execute(jobs, JobStore(tmp_path / "serial"))
    execute(jobs, JobStore(tmp_path / "ray"), workers=2, ray_address="local")
    assert not ray.is_initialized()                     # the local instance it started is shut down
    assert _records(tmp_path / "serial", jobs) == _records(tmp_path / "ray", jobs)


@pytest.mark.slow
@pytest.mark.skipif(not COMMONROAD.is_dir() or not any(COMMONROAD.glob("*.xml")),
                    reason=f"the shared CommonRoad files are not in {COMMONROAD}")
def test_commonroad_folder_as_suite(tmp_path):
    out = tmp_path / "cr"
    assert main(["benchmark", "--suite", str(COMMONROAD), "--out", str(out), "--planners", "mpc,brake", "--limit", "2",
                 "--timing-reps", "0", "--worst", "1"]) == 0
    res = _strict_json(out / "results.json")
    assert len({r["scenario"] for r in res["runs"]}) == 2 and res["settings"]["suite"] == str(COMMONROAD.resolve())
    assert all(r["kind"] == "commonroad" for r in res["runs"])
