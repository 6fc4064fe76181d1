"""l1-structured pruning: the shrink is exact, the pruned model is really smaller, runs the same on
the fused native path as in torch, and is a backend that refuses another OcpConfig."""
from __future__ import annotations

import copy
import os

import numpy as np
import pytest
import torch

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.learning import dataset as ds
from plannetx_ros.core.learning.checkpoint import load_checkpoint, make_payload, read_checkpoint, save_checkpoint
from plannetx_ros.core.learning.models import PlanNetX
from plannetx_ros.core.learning.structured_prune import (
    PruneConfig,
    param_count,
    policy_linears,
    policy_params,
    prune_checkpoint,
    prune_to_width,
    width_for,
    width_schedule,
)
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.planners.compressed import shipped_artefact

CFG = OcpConfig()


@pytest.fixture(scope="module")
def data() -> ds.ExpertData:
    return ds.solve_instances(CFG, 48, seed=11)  # real MPC solves


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> str:
    torch.manual_seed(0)
    model = PlanNetX(CFG, width=40, depth=3, lookahead=(1, 4)).eval()
    path = tmp_path_factory.mktemp("src") / "plannetx.pt"
    save_checkpoint(path, make_payload(model, "plannetx", CFG))
    return str(path)


def test_shrink_is_exact_and_layers_are_smaller(data):
    torch.manual_seed(3)
    model = PlanNetX(CFG, width=32, depth=3, lookahead=(2,)).eval()
    masked = copy.deepcopy(model)
    small = prune_to_width(masked, 12, CFG)  # masked now holds the pruned (zeroed) weights
    shapes = [tuple(m.weight.shape) for m in policy_linears(small)]
    assert shapes == [(12, policy_linears(model)[0].in_features), (12, 12), (12, 12), (1, 12)]
    x0 = torch.as_tensor(data.x0[:8], dtype=torch.float32)
    P = torch.as_tensor(data.P[:8], dtype=torch.float32)
    with torch.inference_mode():
        Xm, Um = masked(x0, P)
        Xs, Us = small(x0, P)
        Xo, _ = model(x0, P)
    torch.testing.assert_close(Us, Um, rtol=1e-5, atol=1e-4)
    torch.testing.assert_close(Xs, Xm, rtol=1e-5, atol=1e-4)
    assert float((Xo - Xm).abs().max()) > 1e-3  # pruning did change the model
    # the removed columns are the smallest-l1 ones of the layer that reads them
    w = policy_linears(model)[1].weight.detach()
    kept = torch.nonzero(policy_linears(masked)[1].weight.abs().sum(0) > 0).flatten()
    dropped = sorted(set(range(32)) - set(kept.tolist()))
    assert w[:, dropped].abs().sum(0).max() <= w[:, kept].abs().sum(0).min()


def test_width_for_target_and_schedule():
    n_in = 34
    w = width_for(n_in, 3, int(0.1 * policy_params(n_in, 256, 3)))
    assert policy_params(n_in, w, 3) <= 0.1 * policy_params(n_in, 256, 3) < policy_params(n_in, w + 1, 3)
    sched = width_schedule(256, w, 5)
    assert sched[-1] == w and all(a > b for a, b in zip([256] + sched, sched))


def test_prune_checkpoint_end_to_end(tmp_path, source, data):
    out = tmp_path / "pruned.pt"
    pcfg = PruneConfig(target_removed=0.9, steps=2, epochs_per_step=1, final_epochs=1, batch_size=16, seed=0)
    summary = prune_checkpoint(source, out, pcfg, train_data=data, val_data=data.subset(16))
    src, _ = load_checkpoint(source, CFG)
    pruned, meta = load_checkpoint(out, CFG)
    assert param_count(pruned) <= 0.1 * param_count(src)
    assert summary["removed_fraction"] >= 0.9
    assert pruned.width < src.width and meta["model_args"]["width"] == pruned.width
    assert meta["compression"]["method"] == "l1_structured" and (tmp_path / "pruned.json").exists()
    assert out.stat().st_size < 0.5 * os.path.getsize(source)
    # the backend: fused native roll-out == torch, finite plans, named as pruned
    from plannetx_ros.core.sampling import sample_problem

    rng = np.random.default_rng(4)
    native = make_planner("plannetx_pruned", CFG, checkpoint=out)
    ref = make_planner("plannetx_pruned", CFG, checkpoint=out, engine="torch")
    for _ in range(10):
        problem = sample_problem(rng, CFG)[0]
        a, b = native.plan(problem), ref.plan(problem)
        assert a.status.planner == "plannetx_pruned"
        assert np.all(np.isfinite(a.states)) and np.all(np.isfinite(a.controls))
        np.testing.assert_allclose(a.controls, b.controls, rtol=1e-4, atol=1e-3)
        np.testing.assert_allclose(a.states, b.states, rtol=1e-4, atol=1e-3)
    with pytest.raises(ValueError, match="OcpConfig hash"):
        make_planner("plannetx_pruned", OcpConfig(w_s=0.4), checkpoint=out)
    with pytest.raises(ValueError, match="not an l1-structured pruned"):
        make_planner("plannetx_pruned", CFG, checkpoint=source)


def test_prune_config_names_the_bad_field():
    with pytest.raises(ValueError, match="target_removed"):
        PruneConfig(target_removed=1.5)
    with pytest.raises(ValueError, match="unknown field"):
        PruneConfig.from_dict({"stepz": 3})


def test_shipped_pruned_artefact_is_small():
    path = shipped_artefact("plannetx_pruned")
    if not path.exists():
        pytest.skip(f"no shipped artefact at {path}")
    meta = read_checkpoint(path)
    comp = meta["compression"]
    assert comp["removed_fraction"] >= 0.9 and comp["width"] < comp["source_width"]
    assert path.stat().st_size < 5e6


def test_prune_steps_resume_from_their_run_folders(tmp_path, source, data):
    """With a work_dir each step's fine-tuning is a train.train run folder: a second run of the same
    recipe finds every step complete and makes the same model without training again."""
    pcfg = PruneConfig(target_removed=0.9, steps=2, epochs_per_step=1, final_epochs=1, batch_size=16, seed=0,
                       work_dir=str(tmp_path / "steps"))
    first = prune_checkpoint(source, tmp_path / "a.pt", pcfg, train_data=data, val_data=data.subset(16))
    folders = sorted(p.name for p in (tmp_path / "steps").iterdir())
    assert folders == [f"step{i}_w{w}" for i, w in enumerate(first["widths"], start=1)]
    assert all((tmp_path / "steps" / f / "best.pt").exists() for f in folders)
    epochs: list[dict] = []
    prune_checkpoint(source, tmp_path / "b.pt", pcfg, train_data=data, val_data=data.subset(16),
                     on_epoch=epochs.append)
    assert epochs == []  # nothing left to train
    a, _ = load_checkpoint(tmp_path / "a.pt", CFG)
    b, _ = load_checkpoint(tmp_path / "b.pt", CFG)
    for (ka, va), (kb, vb) in zip(a.state_dict().items(), b.state_dict().items()):
        assert ka == kb and torch.equal(va, vb)


def test_train_refuses_a_given_model_of_other_arguments(tmp_path, data):
    from plannetx_ros.core.learning.train import TrainConfig, train

    tcfg = TrainConfig(model="plannetx", width=12, depth=3, lookahead=(2,), epochs=1, batch_size=16,
                       out=str(tmp_path / "run"))
    with pytest.raises(ValueError, match="does not match the training config"):
        train(tcfg, CFG, train_data=data, val_data=data.subset(8),
              model=PlanNetX(CFG, width=10, depth=3, lookahead=(2,)))
    with pytest.raises(ValueError, match="PruneConfig.sampling"):
        PruneConfig(sampling="random")


def test_prune_stages_chain_and_name_the_parent(tmp_path, source):
    """Two stages (prune, then fine-tune only) in one call on a real data folder: the result is the
    second stage's, its record names the first and the unpruned parent; a step folder refuses to
    resume from another starting model."""
    import dataclasses

    from plannetx_ros.core.learning.artefact import file_sha256
    from plannetx_ros.core.learning.structured_prune import prune_stages

    folder = tmp_path / "data"
    ds.generate(folder, CFG, ds.DatasetConfig(split="train", n_samples=40, shard_size=40, seed=5))
    one = PruneConfig(train_data=str(folder), val_data=str(folder), max_val=16, target_removed=0.9, steps=2,
                      epochs_per_step=1, final_epochs=1, batch_size=16, work_dir=str(tmp_path / "s1"))
    two = dataclasses.replace(one, steps=1, epochs_per_step=0, final_epochs=1, lr=1e-4, seed=1,
                              work_dir=str(tmp_path / "s2"))
    summary = prune_stages(source, tmp_path / "out.pt", [one, two], CFG)
    assert len(summary["stages"]) == 2 and (tmp_path / "s1" / "result.pt").exists()
    comp = read_checkpoint(tmp_path / "out.pt")["compression"]
    assert comp["parent_sha256"] == file_sha256(source)
    assert comp["source_sha256"] == file_sha256(tmp_path / "s1" / "result.pt")
    assert comp["source_compression"]["source_sha256"] == file_sha256(source)
    assert comp["widths"] == [summary["stages"][0]["widths"][-1]]  # stage 2 removes nothing more
    with pytest.raises(ValueError, match="another starting model"):
        prune_checkpoint(source, tmp_path / "x.pt", two, CFG)
