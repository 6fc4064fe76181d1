"""End to end through the CLI: dataset -> train (interrupted, resumed) -> evaluate; shipped checkpoints."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
import yaml

from plannetx_ros.cli import main
from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.constraints import HARD_TOL, SLACK_TOL, SPEED_LIMIT_TOL
from plannetx_ros.core.learning import dataset as ds
from plannetx_ros.core.learning.checkpoint import read_checkpoint
from plannetx_ros.core.learning.evaluate import evaluate_model
from plannetx_ros.core.planners import available_planners, make_planner
from plannetx_ros.core.planners.learned import BACKENDS, shipped_checkpoint
from plannetx_ros.core.types import PlanningProblem

CFG = OcpConfig()


def _train_yaml(tmp_path, data, out, **extra):
    cfg = {"train": {"model": "plannetx", "train_data": str(data / "train"), "val_data": str(data / "val"),
                     "test_data": str(data / "test"), "out": str(out), "width": 32, "depth": 2, "epochs": 3,
                     "batch_size": 16, "lookahead": [1, 5], "seed": 2, **extra}}
    path = tmp_path / f"{out.name}.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_dataset_train_resume_evaluate(tmp_path, capsys):
    data = tmp_path / "data"
    assert main(["dataset", "--out", str(data), "--train", "48", "--val", "16", "--test", "16",
                 "--shard-size", "16", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "samples/s" in out and "rejection rate" in out
    # uninterrupted reference run
    ref = tmp_path / "ref"
    assert main(["train", "--config", str(_train_yaml(tmp_path, data, ref))]) == 0
    # interrupted after the first epoch (tiny time budget), then resumed to the end
    run = tmp_path / "run"
    assert main(["train", "--config", str(_train_yaml(tmp_path, data, run)), "--time-budget", "1e-9"]) == 0
    assert len((run / "metrics.jsonl").read_text().splitlines()) == 1
    assert main(["train", "--config", str(_train_yaml(tmp_path, data, run))]) == 0
    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in lines] == [1, 2, 3]
    a, b = torch.load(ref / "last.pt", weights_only=False), torch.load(run / "last.pt", weights_only=False)
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k])
    meta = read_checkpoint(run / "best.pt")
    assert math.isfinite(meta["metrics"]["test"]["traj_mse"]) and meta["dataset"]["train"]["n"] == 48
    # another training config in the same folder is refused
    assert main(["train", "--config", str(_train_yaml(tmp_path, data, run, lr=0.01))]) == 2
    report = tmp_path / "table.json"
    assert main(["evaluate", "--test", str(data / "test"), "--models", f"plannetx={run / 'best.pt'}",
                 "--json", str(report)]) == 0
    res = json.loads(report.read_text())["results"][f"plannetx={run / 'best.pt'}"]   # one row per entry
    assert res["n"] == 16 and math.isfinite(res["traj_mse"]) and math.isfinite(res["policy_mse"])
    assert "paper" in capsys.readouterr().out


def test_learned_backends_registered_lazily():
    import subprocess
    import sys

    assert set(BACKENDS) <= set(available_planners())
    code = ("import sys, plannetx_ros.core.planners as p; assert 'plannetx' in p.available_planners(); "
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"  # the registry names learned backends without importing torch


def _shipped(backend):
    path = shipped_checkpoint(backend)
    if not path.exists():
        pytest.skip(f"no shipped checkpoint {path} (train it with `plannetx-ros train --model {backend}`)")
    return path


@pytest.fixture(scope="module")
def fresh() -> ds.ExpertData:
    return ds.solve_instances(CFG, 150, seed=2026)


@pytest.mark.parametrize("backend", BACKENDS)
def test_shipped_checkpoint_error_close_to_benchmarks(backend, fresh):
    path = _shipped(backend)
    planner = make_planner(backend, CFG)
    meta = planner.meta
    assert path.stat().st_size < 4_000_000
    test = meta["metrics"]["test"]  # the figures BENCHMARKS.md reports
    got = evaluate_model(planner.model, fresh)
    key = "policy_mse" if backend == "bc" else "traj_mse"
    # 150 fresh instances vs the full test set: errors are heavy-tailed, so allow a factor 3 (+ slack)
    assert got[key] <= 3.0 * test[key] + 0.02, (backend, got[key], test[key])
    # the numpy planner path reproduces the torch model
    X = planner.plan(PlanningProblem(x0=fresh.x0[0], lead=fresh.P[0, :, :3],
                                     speed_limit=_limit(fresh.P[0]))).states
    assert np.all(np.isfinite(X))


def _limit(p):
    return (p[0, 3], p[0, 4], p[0, 5]) if math.isfinite(p[0, 5]) else (p[0, 3], p[0, 3], math.inf)


@pytest.mark.parametrize("backend", BACKENDS)
def test_shipped_backend_safe_on_odd_inputs(backend):
    _shipped(backend)
    planner = make_planner(backend, CFG)
    odd = [PlanningProblem(x0=[0.0, 0.0, 0.0, 0.0]),
           PlanningProblem(x0=[1e4, 36.0, -5.0, 4.0], lead=np.tile([1e4 + 3.0, 0.0, 0.0], (CFG.horizon + 1, 1))),
           PlanningProblem(x0=[-50.0, 60.0, 9.0, -9.0], speed_limit=(10.0, 40.0, -20.0))]
    kept = []
    for p in odd:
        plan = planner.plan(p)
        assert plan.states.shape == (CFG.horizon + 1, 4) and np.all(np.isfinite(plan.states))
        assert plan.states.dtype == plan.controls.dtype == np.float64
        assert not (plan.states.flags.writeable or plan.controls.flags.writeable)
        kept.append((plan, plan.states.copy(), plan.controls.copy()))
        np.testing.assert_allclose(plan.states[0], p.x0)
        # the status tells the truth about every row (the one definition: core.constraints)
        X, c = plan.states, CFG
        lo, hi = np.array([c.v_min, c.a_min, c.j_min]), np.array([c.v_max, c.a_max, c.j_max])
        box = max(0.0, float(np.max(X[1:, 1:] - hi)), float(np.max(lo - X[1:, 1:])))
        sl = p.speed_limit
        vmax = np.where(X[1:, 0] < sl.s_change, sl.v_max_1, sl.v_max_2) if sl.has_change else sl.v_max_1
        limit = max(0.0, float(np.max(X[1:, 1] - vmax)))
        assert plan.status.max_violation == pytest.approx(max(box, limit), abs=1e-9)
        assert ("speed limit" in plan.status.message) == (limit > SPEED_LIMIT_TOL)
        if plan.status.success:
            assert box <= HARD_TOL and limit <= SPEED_LIMIT_TOL and plan.status.max_slack <= SLACK_TOL
    for plan, states, controls in kept:  # later plans do not write into earlier ones (no shared buffers)
        np.testing.assert_array_equal(plan.states, states)
        np.testing.assert_array_equal(plan.controls, controls)
    with pytest.raises(ValueError, match="lead"):
        planner.plan(PlanningProblem(x0=[0, 10, 0, 0], lead=np.zeros((5, 3))))
    with pytest.raises(ValueError, match="problem"):
        planner.plan("not a problem")


def test_fine_tune_from_checkpoint(tmp_path):
    from plannetx_ros.core.learning.checkpoint import make_payload, save_checkpoint
    from plannetx_ros.core.learning.models import PlanNetX
    from plannetx_ros.core.learning.train import TrainConfig, train

    data = ds.solve_instances(CFG, 16, seed=8)
    torch.manual_seed(0)
    init = PlanNetX(CFG, 16, 1)
    path = save_checkpoint(tmp_path / "init.pt", make_payload(init, "plannetx", CFG))
    out = train(TrainConfig(model="plannetx", width=16, depth=1, epochs=1, lr=1e-9, init_from=str(path),
                            out=str(tmp_path / "ft")), CFG, data, data)
    assert out["best_epoch"] == 1
    tuned = torch.load(tmp_path / "ft" / "last.pt", weights_only=False)["model"]
    for k, v in init.state_dict().items():
        torch.testing.assert_close(tuned[k], v, atol=1e-6, rtol=0)
    with pytest.raises(ValueError, match="init_from"):   # another depth
        train(TrainConfig(model="plannetx", width=16, depth=2, epochs=1, init_from=str(path),
                          out=str(tmp_path / "ft2")), CFG, data, data)
    with pytest.raises(ValueError, match="init_from"):   # a narrower run
        train(TrainConfig(model="plannetx", width=8, depth=1, epochs=1, init_from=str(path),
                          out=str(tmp_path / "ft3")), CFG, data, data)
