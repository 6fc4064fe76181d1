"""INT8 static quantization and FP16: real quantized kernels, artefact round trip, finite plans close
to the float model, refusal of another OcpConfig."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.learning import dataset as ds
from plannetx_ros.core.learning.checkpoint import make_payload, save_checkpoint
from plannetx_ros.core.learning.models import PlanNetX
from plannetx_ros.core.learning.quantize import QuantizeConfig, load_compressed, quantize_checkpoint, quantized_engine
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.planners.compressed import shipped_artefact
from plannetx_ros.core.sampling import sample_problem

CFG = OcpConfig()
# Stated tolerances of the shipped artefacts against the float plannetx, over 30 sampled problems
# (training distribution, seed 5): mean over problems of the largest |s| difference along the plan [m].
# Measured with the shipped artefacts: int8 0.057 m, fp16 0.0037 m.
TOL_MEAN_MAX_DS = {"plannetx_int8": 0.25, "plannetx_fp16": 0.02}


@pytest.fixture(scope="module")
def data() -> ds.ExpertData:
    return ds.solve_instances(CFG, 40, seed=12)  # real MPC solves


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> str:
    torch.manual_seed(0)
    model = PlanNetX(CFG, width=32, depth=3, lookahead=(1, 3)).eval()
    path = tmp_path_factory.mktemp("src") / "plannetx.pt"
    save_checkpoint(path, make_payload(model, "plannetx", CFG))
    return str(path)


def _write_split(tmp_path) -> str:
    """A dataset folder the quantizer can load (calibration from disk, as the recipes do)."""
    folder = tmp_path / "split"
    ds.generate(folder, CFG, ds.DatasetConfig(split="val", n_samples=24, shard_size=24, seed=3))
    return str(folder)


@pytest.mark.parametrize("float_layers", [("first", "last"), ()])
def test_int8_round_trip_uses_quantized_kernels(tmp_path, source, data, float_layers):
    calib = _write_split(tmp_path)
    out = tmp_path / "int8.pt"
    qcfg = QuantizeConfig(mode="int8", calib_data=calib, calib_samples=0, float_layers=list(float_layers))
    quantize_checkpoint(source, out, qcfg)
    model, meta = load_compressed(out, CFG)
    from torch.ao.nn import intrinsic, quantized

    mods = list(model.policy)
    assert sum(isinstance(m, intrinsic.quantized.LinearReLU) for m in mods) >= 2
    assert sum(isinstance(m, (quantized.Quantize, quantized.DeQuantize)) for m in mods) == 2
    assert (type(mods[0]) is torch.nn.Linear) == ("first" in float_layers)
    assert (type(mods[-1]) is torch.nn.Linear) == ("last" in float_layers)
    assert meta["compression"]["mode"] == "int8" and meta["ocp_config_hash"] == CFG.config_hash()
    # loaded == written: same plans
    planner = make_planner("plannetx_int8", CFG, checkpoint=out)
    again = make_planner("plannetx_int8", CFG, checkpoint=out)
    problem = sample_problem(np.random.default_rng(1), CFG)[0]
    a, b = planner.plan(problem), again.plan(problem)
    np.testing.assert_array_equal(a.states, b.states)
    assert np.all(np.isfinite(a.states)) and a.status.planner == "plannetx_int8"
    assert np.isfinite(planner.first_control(problem))
    with quantized_engine("x86"), torch.inference_mode():
        X, U = model(torch.as_tensor(data.x0[:4], dtype=torch.float32),
                     torch.as_tensor(data.P[:4], dtype=torch.float32))
    assert torch.isfinite(X).all() and torch.isfinite(U).all()


def test_fp16_weights_are_half(tmp_path, source):
    out = tmp_path / "fp16.pt"
    quantize_checkpoint(source, out, QuantizeConfig(mode="fp16"))
    model, meta = load_compressed(out, CFG)
    assert all(p.dtype == torch.float16 for p in model.policy.parameters())
    planner = make_planner("plannetx_fp16", CFG, checkpoint=out)
    float_planner = make_planner("plannetx", CFG, checkpoint=source, engine="torch")
    problem = sample_problem(np.random.default_rng(2), CFG)[0]
    a, b = planner.plan(problem), float_planner.plan(problem)
    assert np.all(np.isfinite(a.states))
    assert np.max(np.abs(a.states[:, 0] - b.states[:, 0])) < 0.05  # half rounding of a small random policy
    assert planner.first_control(problem) == pytest.approx(a.controls[0], abs=1e-4)


def test_wrong_mode_and_foreign_ocp_refused(tmp_path, source):
    out = tmp_path / "fp16.pt"
    quantize_checkpoint(source, out, QuantizeConfig(mode="fp16"))
    with pytest.raises(ValueError, match="not int8"):
        make_planner("plannetx_int8", CFG, checkpoint=out)
    with pytest.raises(ValueError, match="OcpConfig hash"):
        make_planner("plannetx_fp16", OcpConfig(w_s=0.4), checkpoint=out)
    with pytest.raises(ValueError, match="not a plannetx_ros.compressed"):
        make_planner("plannetx_fp16", CFG, checkpoint=source)


def test_quantize_config_names_the_bad_field():
    with pytest.raises(ValueError, match="float_layers"):
        QuantizeConfig(float_layers=["middle"])
    with pytest.raises(ValueError, match="observer"):
        QuantizeConfig(observer="kl")
    with pytest.raises(ValueError, match="unknown field"):
        QuantizeConfig.from_dict({"bits": 4})


@pytest.mark.parametrize("backend", ["plannetx_int8", "plannetx_fp16"])
def test_shipped_artefacts_plan_close_to_float(backend):
    path = shipped_artefact(backend)
    if not path.exists():
        pytest.skip(f"no shipped artefact at {path}")
    assert path.stat().st_size < 5e6
    from plannetx_ros.core.learning.artefact import file_sha256
    from plannetx_ros.core.planners.learned import shipped_checkpoint

    if file_sha256(shipped_checkpoint("plannetx")) != load_compressed(path)[1]["compression"]["source_sha256"]:
        pytest.skip(f"the shipped plannetx.pt is not the one {path.name} was made from; re-run its recipe")
    torch.set_num_threads(1)
    planner = make_planner(backend, CFG)
    ref = make_planner("plannetx", CFG)
    rng = np.random.default_rng(5)
    diffs = []
    for _ in range(30):
        problem = sample_problem(rng, CFG)[0]
        a, b = planner.plan(problem), ref.plan(problem)
        assert np.all(np.isfinite(a.states)) and np.all(np.isfinite(a.controls))
        diffs.append(np.max(np.abs(a.states[:, 0] - b.states[:, 0])))
    assert float(np.mean(diffs)) < TOL_MEAN_MAX_DS[backend]
    with pytest.raises(ValueError, match="OcpConfig hash"):
        make_planner(backend, OcpConfig(w_s=0.4))


def test_int8_qat_fine_tunes_with_the_training_loop_and_converts(tmp_path, source):
    """Quantization-aware fine-tuning (train.train on fake-quantized layers, observers frozen in the
    last epoch) ends in the same int8 modules as post-training quantization, loads, and plans finitely."""
    calib = _write_split(tmp_path)
    train_split = tmp_path / "train"
    ds.generate(train_split, CFG, ds.DatasetConfig(split="train", n_samples=32, shard_size=32, seed=4))
    out = tmp_path / "qat.pt"
    qcfg = QuantizeConfig(mode="int8", calib_data=calib, calib_samples=0, float_layers=[], qat_epochs=2,
                          qat_train_data=str(train_split), qat_max_train=24, batch_size=8, qat_lr=1e-4,
                          w_violation=1.0)
    summary = quantize_checkpoint(source, out, qcfg)
    model, meta = load_compressed(out, CFG)
    from torch.ao.nn import intrinsic

    assert sum(isinstance(m, intrinsic.quantized.LinearReLU) for m in model.policy) >= 2
    assert meta["compression"]["recipe"]["qat_epochs"] == 2 and summary["mode"] == "int8"
    planner = make_planner("plannetx_int8", CFG, checkpoint=out)
    plan = planner.plan(sample_problem(np.random.default_rng(2), CFG)[0])
    assert np.all(np.isfinite(plan.states)) and plan.status.planner == "plannetx_int8"
    with pytest.raises(ValueError, match="qat_max_train"):
        QuantizeConfig(qat_max_train=-1)
