"""Checkpoints: round trip, self-description, refusal for another OcpConfig or a foreign file."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.learning.checkpoint import load_checkpoint, make_payload, read_checkpoint, save_checkpoint
from plannetx_ros.core.learning.models import BC, PlanNetX, PlanNetXEnc, predict
from plannetx_ros.core.planners import make_planner

CFG = OcpConfig()


@pytest.mark.parametrize("backend,make", [("plannetx", lambda: PlanNetX(CFG, 16, 2, lookahead=(1, 3))),
                                          ("plannetx_enc", lambda: PlanNetXEnc(CFG, 16, 1)),
                                          ("bc", lambda: BC(CFG, 16, 1))])
def test_round_trip_and_metadata(tmp_path, backend, make, rng):
    torch.manual_seed(0)
    model = make().eval()
    path = save_checkpoint(tmp_path / f"{backend}.pt", make_payload(
        model, backend, CFG, dataset={"train": {"n": 3}}, train_config={"lr": 1e-3},
        metrics={"val": {"traj_mse": 1.0}}))
    loaded, meta = load_checkpoint(path, CFG)
    x0 = torch.tensor(np.array([[0.0, 20.0, 0.5, -0.2]]), dtype=torch.float32)
    P = torch.tensor(np.tile([50.0, 15.0, 0.0, 30.0, 30.0, np.inf], (CFG.horizon + 1, 1))[None], dtype=torch.float32)
    with torch.inference_mode():
        a, b = predict(model, x0, P), predict(loaded, x0, P)
    torch.testing.assert_close(a, b)
    for key in ("model_class", "model_args", "normalizer", "ocp_config", "ocp_config_hash", "dataset",
                "train_config", "metrics"):
        assert key in meta
    assert meta["ocp_config_hash"] == CFG.config_hash() and meta["backend"] == backend
    assert (tmp_path / f"{backend}.json").exists()
    planner = make_planner(backend, CFG, checkpoint=path)
    assert planner.plan(_problem()).states.shape == (CFG.horizon + 1, 4)


def _problem():
    from plannetx_ros.core.sampling import sample_problem

    return sample_problem(np.random.default_rng(5), CFG)[0]


def test_refuses_other_ocp_config_and_foreign_files(tmp_path):
    path = save_checkpoint(tmp_path / "m.pt", make_payload(PlanNetX(CFG, 8, 1), "plannetx", CFG))
    other = OcpConfig(w_s=0.5)
    with pytest.raises(ValueError, match="OcpConfig hash"):
        load_checkpoint(path, other)
    with pytest.raises(ValueError, match="OcpConfig hash"):
        make_planner("plannetx", other, checkpoint=path)
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="unreadable|not a"):
        read_checkpoint(tmp_path / "junk.pt")
    with pytest.raises(ValueError, match="does not exist|no checkpoint"):
        make_planner("plannetx", CFG, checkpoint=tmp_path / "missing.pt")
    with pytest.raises(ValueError, match="unknown option"):
        make_planner("plannetx", CFG, checkpoint=path, warm_start=True)
