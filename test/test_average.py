"""Weight averaging of checkpoints (a recipe's ``average`` round): the averaged parameters equal the
weighted sum computed directly, the plan of the average of a model with itself is that model's plan,
mismatched sources and bad weights are refused with one line, and a recipe round averages, skips a done
average and refuses other weights."""
from __future__ import annotations

import numpy as np
import pytest
import torch
import yaml

from plannetx_ros.cli import main
from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.learning.average import average_checkpoints
from plannetx_ros.core.learning.checkpoint import load_checkpoint, make_payload, read_checkpoint, save_checkpoint
from plannetx_ros.core.learning.models import PlanNetX

CFG = OcpConfig()


def _model(path, seed: int, width: int = 8) -> str:
    torch.manual_seed(seed)
    save_checkpoint(path, make_payload(PlanNetX(CFG, width, 1, lookahead=(1, 2), project=True), "plannetx", CFG))
    return str(path)


def test_average_is_the_weighted_sum_of_the_parameters(tmp_path):
    a, b, c = (_model(tmp_path / f"{n}.pt", s) for n, s in (("a", 0), ("b", 1), ("c", 2)))
    metrics = average_checkpoints([a, b, c], [1.0, 2.0, 1.0], tmp_path / "avg.pt")
    sd = [read_checkpoint(p)["state_dict"] for p in (a, b, c)]
    got = read_checkpoint(tmp_path / "avg.pt")
    for key, val in got["state_dict"].items():
        ref = 0.25 * sd[0][key] + 0.5 * sd[1][key] + 0.25 * sd[2][key]
        assert torch.allclose(val, ref, atol=1e-6), key
    assert [r["weight"] for r in metrics["average"]] == [0.25, 0.5, 0.25]
    assert got["metrics"]["average"][1]["path"] == b and len(got["metrics"]["average"][1]["sha256"]) == 64
    assert got["model_args"] == read_checkpoint(a)["model_args"]


def test_average_of_a_model_with_itself_plans_as_the_model(tmp_path):
    a = _model(tmp_path / "a.pt", 3)
    average_checkpoints([a, a], [0.3, 0.7], tmp_path / "avg.pt")
    m0, _ = load_checkpoint(a)
    m1, _ = load_checkpoint(tmp_path / "avg.pt")
    rng = np.random.default_rng(0)
    x0 = torch.tensor(np.c_[np.zeros(16), rng.uniform(0, 30, 16), rng.uniform(-2, 1, 16), np.zeros(16)])
    P = torch.zeros(16, CFG.horizon + 1, 6, dtype=torch.float64)
    P[:, :, 0], P[:, :, 1], P[:, :, 3:5], P[:, :, 5] = 80.0, 20.0, 25.0, float("inf")
    with torch.no_grad():
        X0, _ = m0.double()(x0, P)
        X1, _ = m1.double()(x0, P)
    assert torch.allclose(X0, X1, atol=1e-6)


def test_average_refuses_other_architectures_and_bad_weights(tmp_path):
    a, wide = _model(tmp_path / "a.pt", 0), _model(tmp_path / "w.pt", 0, width=12)
    with pytest.raises(ValueError, match="model_args"):
        average_checkpoints([a, wide], [1, 1], tmp_path / "x.pt")
    with pytest.raises(ValueError, match="one weight per checkpoint"):
        average_checkpoints([a, a], [1], tmp_path / "x.pt")
    with pytest.raises(ValueError, match="not all 0"):
        average_checkpoints([a, a], [1, -1], tmp_path / "x.pt")
    with pytest.raises(ValueError, match="two or more"):
        average_checkpoints([a], [1], tmp_path / "x.pt")
    assert not (tmp_path / "x.pt").exists()


def _recipe(a: str, b: str, weights: list) -> dict:
    return {"rounds": [{"name": "avg", "average": {"checkpoints": [a, b], "weights": weights, "out": "runs/avg.pt"}}],
            "export": "models/avg.pt"}


def test_recipe_average_round_runs_skips_and_refuses(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    a, b = _model(tmp_path / "a.pt", 0), _model(tmp_path / "b.pt", 1)
    path = tmp_path / "r.yaml"
    path.write_text(yaml.safe_dump(_recipe(a, b, [1, 3])), encoding="utf-8")
    assert main(["recipe", str(path), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert out.count(" todo ") == 2 and "x 0.25" in out and "x 0.75" in out
    assert main(["recipe", str(path)]) == 0
    capsys.readouterr()
    assert (tmp_path / "models/avg.pt").read_bytes() == (tmp_path / "runs/avg.pt").read_bytes()
    assert [r["weight"] for r in read_checkpoint(tmp_path / "models/avg.pt")["metrics"]["average"]] == [0.25, 0.75]
    assert main(["recipe", str(path)]) == 0
    assert "== step" not in capsys.readouterr().out   # done: nothing runs again
    # other weights: refused in one line, the average untouched
    before = (tmp_path / "runs/avg.pt").read_bytes()
    path.write_text(yaml.safe_dump(_recipe(a, b, [1, 1])), encoding="utf-8")
    assert main(["recipe", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "refused" in err and "averaged from" in err, err
    # a source whose bytes changed since: refused as well
    path.write_text(yaml.safe_dump(_recipe(a, b, [1, 3])), encoding="utf-8")
    _model(tmp_path / "b.pt", 5)
    assert main(["recipe", str(path)]) == 2
    assert "has changed since it was averaged" in capsys.readouterr().err
    assert (tmp_path / "runs/avg.pt").read_bytes() == before
    # a bad section: one line naming the key
    path.write_text(yaml.safe_dump({"rounds": [{"name": "avg", "average": {"checkpoints": [a], "weights": [1],
                                                                           "out": "runs/x.pt"}}]}), encoding="utf-8")
    assert main(["recipe", str(path), "--dry-run"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "two or more checkpoint paths" in err, err


def test_average_with_a_test_split_records_its_test_metrics(tmp_path):
    assert main(["dataset", "--out", str(tmp_path / "d"), "--splits", "test", "--test", "40", "--shard-size", "40",
                 "--seed", "4"]) == 0
    a, b = _model(tmp_path / "a.pt", 0), _model(tmp_path / "b.pt", 1)
    metrics = average_checkpoints([a, b], [1, 1], tmp_path / "avg.pt", test_data=str(tmp_path / "d/test"))
    got = read_checkpoint(tmp_path / "avg.pt")
    assert got["metrics"]["test"] == metrics["test"] and np.isfinite(metrics["test"]["traj_mse"])
    assert got["dataset"]["test"]["n"] == 40
