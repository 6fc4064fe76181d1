"""ONNX export: the graph passes onnx.checker, onnxruntime runs it and matches torch, the metadata
round trip, the plannetx_onnx backend, the export-onnx command, refusal of another OcpConfig."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import onnx
import pytest
import torch

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.learning.checkpoint import load_checkpoint, make_payload, save_checkpoint
from plannetx_ros.core.learning.models import PlanNetX
from plannetx_ros.core.learning.onnx_export import (
    check_onnx_config,
    compare_with_torch,
    export_onnx,
    ort_session,
    read_metadata,
    reference_model,
    rollout_feed,
    sample_inputs,
)
from plannetx_ros.core.planners import make_planner
from plannetx_ros.core.planners.compressed import shipped_artefact
from plannetx_ros.core.sampling import sample_problem

CFG = OcpConfig()


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> str:
    torch.manual_seed(0)
    model = PlanNetX(CFG, width=32, depth=2, lookahead=(1, 5)).eval()
    path = tmp_path_factory.mktemp("src") / "plannetx.pt"
    save_checkpoint(path, make_payload(model, "plannetx", CFG))
    return str(path)


@pytest.fixture(scope="module")
def rollout64(source, tmp_path_factory) -> str:
    out = tmp_path_factory.mktemp("onnx") / "rollout.onnx"
    export_onnx(source, out, what="rollout", dtype="float64")
    return str(out)


def test_rollout_graph_checks_and_matches_torch(source, rollout64):
    onnx.checker.check_model(onnx.load(rollout64), full_check=True)
    x0, P = sample_inputs(CFG, 16, np.random.default_rng(0))
    X, U = ort_session(rollout64).run(None, {"x0": x0, "P": P})
    model = reference_model(load_checkpoint(source, CFG)[0], "float64")
    with torch.no_grad():
        Xt, Ut = model(torch.as_tensor(x0), torch.as_tensor(P))
    assert X.shape == (16, CFG.horizon + 1, 4) and U.shape == (16, CFG.horizon)
    np.testing.assert_allclose(X, Xt.numpy(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(U, Ut.numpy(), rtol=0, atol=1e-9)


def test_first_stage_stop_bound_is_an_input_of_the_graph(tmp_path):
    """The first stage's stop-without-reversal bound (a bisection) enters the exported roll-out as its
    u0_min input, computed in C by the caller: near-standstill braking inputs, where it binds, plan
    as in torch."""
    torch.manual_seed(2)
    model = PlanNetX(CFG, width=32, depth=2, lookahead=(1, 5), project=True).eval()
    with torch.no_grad():
        model.policy[-1].bias.fill_(-3.0)  # the network brakes hard
    src = tmp_path / "projected.pt"
    save_checkpoint(src, make_payload(model, "plannetx", CFG))
    out = tmp_path / "projected.onnx"
    export_onnx(str(src), out, what="rollout", dtype="float64")
    x0, P = sample_inputs(CFG, 32, np.random.default_rng(2))
    x0[:, 1] = np.linspace(0.05, 1.5, 32)
    x0[:, 2] = np.linspace(-3.0, -0.2, 32)
    sess = ort_session(str(out))
    assert [i.name for i in sess.get_inputs()] == ["x0", "P", "u0_min"]
    X, U = sess.run(None, rollout_feed(sess, CFG, x0, P))
    ref = reference_model(load_checkpoint(str(src), CFG)[0], "float64")
    with torch.no_grad():
        Xt, Ut = ref(torch.as_tensor(x0), torch.as_tensor(P))
        raw = ref.policy(torch.cat([ref.stage_features(torch.as_tensor(x0), torch.as_tensor(P)[:, 0], 0),
                                    ref.lookahead_features(torch.as_tensor(x0), torch.as_tensor(P), 0)], dim=1))
    assert np.any(Ut[:, 0].numpy() > raw[:, 0].numpy() * ref.u_scale + 1e-6)  # the bound raised some u_0
    np.testing.assert_allclose(X, Xt.numpy(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(U, Ut.numpy(), rtol=0, atol=1e-9)


def test_metadata_round_trip(source, rollout64):
    meta = read_metadata(rollout64)
    _, ck = load_checkpoint(source, CFG)
    for key in ("model_class", "model_args", "normalizer", "ocp_config", "ocp_config_hash", "backend"):
        assert meta[key] == ck[key], key
    assert meta["what"] == "rollout" and meta["dtype"] == "float64" and meta["horizon"] == CFG.horizon
    assert meta["u_scale"] == pytest.approx(load_checkpoint(source, CFG)[0].u_scale)
    assert meta["features"][-4:] == ["gap_1", "v_lead_1", "gap_5", "v_lead_5"]


@pytest.mark.slow
@pytest.mark.parametrize("dtype,tol", [("mixed", 1e-3), ("float32", 1e-2)])
def test_policy_and_low_precision_graphs(tmp_path, source, dtype, tol):
    out = tmp_path / f"{dtype}.onnx"
    export_onnx(source, out, what="rollout", dtype=dtype)
    diff = compare_with_torch(source, out, n=16)
    assert diff["X"] < tol and diff["U"] < tol
    pol = tmp_path / "policy.onnx"
    export_onnx(source, pol, what="policy", dtype="float32")
    assert compare_with_torch(source, pol, n=16)["y"] < 1e-5
    assert read_metadata(pol)["what"] == "policy"


def test_backend_equals_torch_and_refuses_another_ocp(source, rollout64):
    planner = make_planner("plannetx_onnx", CFG, checkpoint=rollout64)
    model = reference_model(load_checkpoint(source, CFG)[0], "float64")
    rng = np.random.default_rng(3)
    for _ in range(5):
        problem = sample_problem(rng, CFG)[0]
        plan = planner.plan(problem)
        assert plan.status.planner == "plannetx_onnx"
        x0, P = planner._inputs(planner._canonical(problem))
        with torch.no_grad():
            Xt, Ut = model(torch.as_tensor(x0[None]), torch.as_tensor(P[None]))
        np.testing.assert_allclose(plan.controls, Ut[0].numpy(), rtol=0, atol=1e-9)
        assert planner.first_control(problem) == pytest.approx(plan.controls[0], abs=1e-12)
    with pytest.raises(ValueError, match="OcpConfig hash"):
        make_planner("plannetx_onnx", OcpConfig(w_s=0.4), checkpoint=rollout64)
    with pytest.raises(ValueError, match="OcpConfig hash"):
        check_onnx_config(rollout64, OcpConfig(horizon=20))


def test_policy_graph_is_not_a_planner(tmp_path, source):
    pol = tmp_path / "policy.onnx"
    export_onnx(source, pol, what="policy", dtype="float32")
    with pytest.raises(ValueError, match="policy"):
        make_planner("plannetx_onnx", CFG, checkpoint=pol)


@pytest.mark.slow
def test_export_onnx_command(tmp_path, source):
    out = tmp_path / "cmd.onnx"
    cmd = [sys.executable, "-m", "plannetx_ros.cli", "export-onnx", source, str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout[res.stdout.index("{"):])
    assert report["onnx_vs_torch_max_abs"]["X"] < 1e-9 and out.exists()
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 2 and "exists" in again.stderr and "Traceback" not in again.stderr
    foreign = tmp_path / "foreign.onnx"
    foreign.write_bytes(b"not onnx")
    res = subprocess.run(cmd[:-1] + [str(foreign), "--overwrite"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "not a readable ONNX file" in res.stderr and foreign.read_bytes() == b"not onnx"


def test_shipped_onnx_equals_torch_within_1e5():
    path = shipped_artefact("plannetx_onnx")
    if not path.exists():
        pytest.skip(f"no shipped artefact at {path}")
    assert path.stat().st_size < 5e6
    meta = read_metadata(path)
    assert meta["ocp_config_hash"] == CFG.config_hash()
    from plannetx_ros.core.learning.artefact import file_sha256
    from plannetx_ros.core.planners.learned import shipped_checkpoint

    if file_sha256(shipped_checkpoint("plannetx")) != meta["source_sha256"]:
        pytest.skip("the shipped plannetx.pt is not the one this ONNX file was exported from; re-export it")
    diff = compare_with_torch(shipped_checkpoint("plannetx"), path, n=32)
    assert diff["X"] < 1e-5 and diff["U"] < 1e-5
