"""Closed-loop data aggregation (DAgger) end to end on a tiny budget: collect, write, load, train."""
from __future__ import annotations

import json

import numpy as np
import pytest

from plannetx_ros.cli import main
from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.learning import dataset as ds
from plannetx_ros.core.learning.aggregate import AggregateConfig, collect, write_split
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.planners.learned import shipped_checkpoint

CFG = OcpConfig()


def test_config_validation():
    with pytest.raises(ValueError, match="kinds"):
        AggregateConfig(kinds=("nope",))
    # a training kind is accepted when named, and is not among the default (the suite's) kinds
    assert AggregateConfig(kinds=("close_follow",)).kinds == ("close_follow",)
    assert "close_follow" not in AggregateConfig().kinds
    with pytest.raises(ValueError, match="beta"):
        AggregateConfig(beta=1.5)
    with pytest.raises(ValueError, match="n_per_kind"):
        AggregateConfig(n_per_kind=0)


def test_expert_rollout_labels_every_step_and_is_deterministic(tmp_path):
    acfg = AggregateConfig(kinds=("braking", "cut_in"), n_per_kind=1, beta=1.0, rng_seed=3)
    a = collect(None, CFG, acfg)
    b = collect(None, CFG, acfg)
    for k in ("x0", "P", "X", "U"):
        np.testing.assert_array_equal(a[k], b[k])
    n = a["x0"].shape[0]
    assert n > 40 and a["X"].shape == (n, CFG.horizon + 1, 4) and a["U"].shape == (n, CFG.horizon)
    assert np.all(a["x0"][:, 0] == 0.0) and np.all(a["X"][:, 0, 0] == 0.0)   # shifted to s_0 = 0
    np.testing.assert_allclose(a["X"][:, 0], a["x0"])
    # each label is the MPC's plan of its (shifted) problem
    mpc = make_planner("mpc", CFG, warm_start=False)
    from plannetx_ros.core.types import PlanningProblem

    i = n // 2
    P = a["P"][i]
    sc = P[0, 5]
    limit = (P[0, 3], P[0, 4], sc) if np.isfinite(sc) else (P[0, 3], P[0, 3], float("inf"))
    lead = P[:, :3] if P[0, 1] != CFG.v_max or P[0, 0] != ds.NO_LEAD_GAP else None
    plan = mpc.plan(PlanningProblem(a["x0"][i], lead, limit))
    np.testing.assert_allclose(plan.states, a["X"][i], atol=1e-4)
    info = write_split(tmp_path / "agg", a, CFG, acfg, "mpc")
    assert info["instances"] == n
    loaded = ds.load(tmp_path / "agg", CFG)
    assert len(loaded) == n
    both = ds.load(f"{tmp_path / 'agg'},{tmp_path / 'agg'}", CFG)
    assert len(both) == 2 * n
    with pytest.raises(ValueError, match="exists"):
        write_split(tmp_path / "agg", a, CFG, acfg, "mpc")


def test_aggregate_command_and_training_on_it(tmp_path):
    if not shipped_checkpoint("plannetx").exists():
        pytest.skip("no shipped plannetx checkpoint")
    out = tmp_path / "d0"
    assert main(["aggregate", "--out", str(out), "--policy", "plannetx", "--kinds", "braking,speed_limit_up",
                 "--n-per-kind", "1", "--beta", "0.5"]) == 0
    data = ds.load(out, CFG)
    assert len(data) > 20
    man = json.loads((out / "manifest.json").read_text())
    assert man["kind"] == "closed_loop_aggregation" and man["aggregate"]["beta"] == 0.5
    assert main(["aggregate", "--out", str(out), "--n-per-kind", "1"]) == 2   # refuses an existing folder
    from plannetx_ros.core.learning.train import TrainConfig, train

    res = train(TrainConfig(model="plannetx", width=16, depth=1, epochs=3, stop_after=1, w_violation=1.0,
                            out=str(tmp_path / "run"), train_data=f"{out},{out}", val_data=str(out)), CFG)
    assert res["best_epoch"] == 1 and np.isfinite(res["best_val_loss"])
    lines = (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 1   # stop_after ends the run after one epoch of the 3-epoch schedule
    with pytest.raises(ValueError, match="w_violation"):
        TrainConfig(model="bc", w_violation=1.0)
