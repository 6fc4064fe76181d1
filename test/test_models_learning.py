"""Models: torch roll-out == core dynamics, fused numpy == torch, each model overfits a tiny set."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.dynamics import discrete_matrices, rollout
from plannetx_ros.core.learning import dataset as ds
from plannetx_ros.core.learning.fast import fast_model
from plannetx_ros.core.learning.models import BC, PlanNetX, PlanNetXEnc, predict, torch_rollout
from plannetx_ros.core.learning.train import TrainConfig, build_for, loss_fn

torch.set_num_threads(1)
CFG = OcpConfig()


@pytest.fixture(scope="module")
def tiny() -> ds.ExpertData:
    return ds.solve_instances(CFG, 32, seed=11)


def test_torch_rollout_equals_core_dynamics(rng):
    a_d, b_d = discrete_matrices(CFG.t_d)
    x0 = rng.normal(size=(5, 4))
    U = rng.normal(size=(5, CFG.horizon)) * 5
    X = torch_rollout(torch.tensor(x0), torch.tensor(U), torch.tensor(np.array(a_d)), torch.tensor(np.array(b_d)))
    for i in range(5):
        np.testing.assert_allclose(X[i].numpy(), rollout(x0[i], U[i], CFG.t_d), rtol=0, atol=1e-12)


@pytest.mark.parametrize("cls", [PlanNetX, PlanNetXEnc])
def test_model_states_are_the_rollout_of_its_controls(cls, tiny):
    torch.manual_seed(0)
    m = cls(CFG, width=32, depth=2).double()
    with torch.no_grad():
        X, U = m(torch.tensor(tiny.x0[:4]), torch.tensor(tiny.P[:4]))
    for i in range(4):
        np.testing.assert_allclose(X[i].numpy(), rollout(tiny.x0[i], U[i].numpy(), CFG.t_d), rtol=0, atol=1e-6)


@pytest.mark.parametrize("make", [lambda: PlanNetX(CFG, 32, 2), lambda: PlanNetX(CFG, 32, 2, lookahead=(1, 5, 30)),
                                  lambda: PlanNetXEnc(CFG, 32, 2, lookahead=(2,)), lambda: BC(CFG, 32, 2)])
def test_fused_numpy_equals_torch(make, tiny):
    torch.manual_seed(1)
    m = make().eval()
    with torch.inference_mode():
        X, U = predict(m, torch.tensor(tiny.x0[:6], dtype=torch.float32), torch.tensor(tiny.P[:6], dtype=torch.float32))
    f = fast_model(m, np.float64)
    for i in range(6):
        Xf, Uf = f.plan(tiny.x0[i], tiny.P[i])
        np.testing.assert_allclose(Uf, U[i].numpy(), rtol=1e-4, atol=1e-3)
        np.testing.assert_allclose(Xf, X[i].numpy(), rtol=1e-4, atol=1e-3)
        assert f.first_control(tiny.x0[i], tiny.P[i]) == pytest.approx(Uf[0], rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("backend", ["plannetx", "plannetx_enc", "plannetx_lu", "bc"])
def test_each_model_overfits_a_tiny_dataset(backend, tiny):
    torch.manual_seed(0)
    tcfg = TrainConfig(model=backend, width=64, depth=2, lookahead=(1, 4, 10) if backend == "plannetx" else ())
    model = build_for(tcfg, CFG)
    f = lambda a: torch.tensor(a, dtype=torch.float32)  # noqa: E731
    x0, P, X, U = f(tiny.x0), f(tiny.P), f(tiny.X), f(tiny.U)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    with torch.no_grad():
        first = float(loss_fn(backend, model, x0, P, X, U, 0.98))
    steps = 120 if backend != "plannetx_enc" else 90
    for _ in range(steps):
        loss = loss_fn(backend, model, x0, P, X, U, 0.98)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        last = float(loss_fn(backend, model, x0, P, X, U, 0.98))
    assert last < first / 10, (backend, first, last)


def test_model_argument_validation():
    with pytest.raises(ValueError, match="lookahead"):
        PlanNetX(CFG, lookahead=(0,))
    with pytest.raises(ValueError, match="TrainConfig.model"):
        TrainConfig(model="resnet")
    with pytest.raises(ValueError, match="TrainConfig.heads"):
        TrainConfig(model="plannetx_enc", emb=30, heads=4)


@pytest.mark.parametrize("width", [48, 80, 128, 200])  # scalars only; a 64-block + rest; two blocks; three + rest
def test_native_kernel_equals_numpy(tiny, width):
    torch.manual_seed(3)
    m = PlanNetX(CFG, width, 3, lookahead=(1, 7)).eval()
    ref = fast_model(m, np.float32)
    nat = fast_model(m, np.float32, native=True)
    if not nat.native:
        pytest.skip("no C compiler: the native kernel falls back to numpy")
    for i in range(4):
        a, b = ref.plan(tiny.x0[i], tiny.P[i]), nat.plan(tiny.x0[i], tiny.P[i])
        np.testing.assert_allclose(b[1], a[1], rtol=1e-4, atol=1e-3)
        np.testing.assert_allclose(b[0], a[0], rtol=1e-4, atol=1e-3)
        assert abs(nat.first_control(tiny.x0[i], tiny.P[i]) - a[1][0]) <= 1e-3 + 1e-4 * abs(a[1][0])


def test_pruning_keeps_the_largest_units(tiny):
    torch.manual_seed(4)
    m = PlanNetX(CFG, 40, 3).eval()
    full, half = fast_model(m, np.float64), fast_model(m, np.float64, keep=0.5)
    assert half.width == 20 and all(w.shape == (20, 20) for w, _ in half.hidden)
    X, U = half.plan(tiny.x0[0], tiny.P[0])
    assert np.all(np.isfinite(X)) and X.shape == full.plan(tiny.x0[0], tiny.P[0])[0].shape


def test_project_control_keeps_the_boxes(rng):
    from plannetx_ros.core.dynamics import box_limits, project_control, step

    c = CFG
    lo, hi = box_limits(c.a_min, c.a_max, c.j_min, c.j_max)
    hits = 0
    for _ in range(400):
        x = np.array([0.0, rng.uniform(0, 36), rng.uniform(-5, 3), rng.uniform(-4, 4)])
        u_raw = rng.normal() * 200
        u = project_control(u_raw, x, c.t_d, lo, hi)
        y = step(x, u, c.t_d)
        assert c.j_min - 1e-9 <= y[3] <= c.j_max + 1e-9  # the jerk box always holds
        assert c.a_min - 1e-9 <= y[2] <= c.a_max + 1e-9  # reachable from inside the boxes (symmetric jerk box)
        free = step(x, u_raw, c.t_d)
        reverses = step(x, 0.0, c.t_d)[1] >= 0 > free[1]
        if np.all((free[2:] >= lo - 1e-12) & (free[2:] <= hi + 1e-12)) and not reverses:
            assert u == u_raw  # nothing to project: unchanged
        else:
            hits += 1
    assert hits > 50  # the draw exercised the clamps


def test_project_control_never_reverses_an_ego_that_would_not_reverse_by_itself(rng):
    """At rest any negative control is raised to 0 (the plan stays at rest); where the free response
    keeps v >= 0 the next speed is >= 0 unless the jerk box (last) wins; where the free response
    itself reverses (momentum), only the a, j clamps apply."""
    from plannetx_ros.core.dynamics import box_limits, discrete_matrices, project_control, step

    c = CFG
    lo, hi = box_limits(c.a_min, c.a_max, c.j_min, c.j_max)
    a_d, b_d = discrete_matrices(c.t_d)

    def boxes_only(u, x):   # the a, j clamps alone, written out
        free = a_d @ x
        for r in (2, 3):
            u = min(max(u, (lo[r - 2] - free[r]) / b_d[r]), (hi[r - 2] - free[r]) / b_d[r])
        return u

    rest = np.array([12.0, 0.0, 0.0, 0.0])
    assert project_control(-1.5, rest, c.t_d, lo, hi) == 0.0
    assert project_control(0.7, rest, c.t_d, lo, hi) == pytest.approx(0.7)
    raised = 0
    for _ in range(2000):
        x = np.array([0.0, rng.uniform(0, 0.5), rng.uniform(-1, 0.5), rng.uniform(-1, 1)])
        u_raw = -abs(rng.normal()) * 100
        u = project_control(u_raw, x, c.t_d, lo, hi)
        y = step(x, u, c.t_d)
        if (a_d @ x)[1] >= 0:
            assert y[1] >= -1e-9 or y[3] >= c.j_max - 1e-9
            assert u_raw <= u <= max(0.0, boxes_only(u_raw, x))   # moved up, never past 0 by the rule
            raised += u > boxes_only(u_raw, x)
        else:
            assert u == boxes_only(u_raw, x)
    assert raised > 30   # the draw exercised the rule


def test_stop_margin_is_the_lowest_speed_of_the_step_and_the_best_stop(rng):
    """dynamics.stop_margin == a dense sampling of v(t) over the applied step, the best stop's step
    (the snap that takes the jerk to j_max) and the release at j_max until a = 0."""
    from plannetx_ros.core.dynamics import cubic_min, stop_margin

    c = CFG
    t = np.linspace(0.0, c.t_d, 4001)
    for _ in range(300):
        x = np.array([0.0, rng.uniform(0, 3), rng.uniform(-5, 1), rng.uniform(-4, 4)])
        u = rng.uniform(-30, 30)
        v1 = x[1] + x[2] * t + x[3] * t ** 2 / 2 + u * t ** 3 / 6
        x1 = rollout(x, [u], c.t_d)[1]
        ub = (c.j_max - x1[3]) / c.t_d
        v2 = x1[1] + x1[2] * t + x1[3] * t ** 2 / 2 + ub * t ** 3 / 6
        x2 = rollout(x1, [ub], c.t_d)[1]
        tr = np.linspace(0.0, max(-x2[2], 0.0) / c.j_max, 4001)  # the release: a from a_2 up to 0
        v3 = x2[1] + x2[2] * tr + c.j_max * tr ** 2 / 2
        want = min(v1.min(), v2.min(), v3.min())
        assert stop_margin(x, u, c.t_d, c.j_max) == pytest.approx(want, abs=1e-6)
        assert stop_margin(x, u, c.t_d, c.j_max) <= want + 1e-12
    assert cubic_min(1.0, -2.0, 1.0, 0.0, 3.0) == pytest.approx(0.0)  # (t - 1)^2: the stationary point


def test_first_stage_projection_keeps_a_stop_without_reversal_possible(rng):
    """At the first stage the projected control is the least one after which the ego can still stop
    without reversing (dynamics.stop_margin >= 0), unless the jerk box caps it; the torch rendering
    agrees. Near-standstill braking states, the network pushing hard backwards."""
    from plannetx_ros.core.dynamics import box_limits, discrete_matrices, project_control, settle_control, stop_margin
    from plannetx_ros.core.learning.models import settle_control_torch

    c = CFG
    lo, hi = box_limits(c.a_min, c.a_max, c.j_min, c.j_max)
    a_d, b_d = discrete_matrices(c.t_d)
    states = np.column_stack([np.zeros(400), rng.uniform(0, 3, 400), rng.uniform(-5, 0.5, 400),
                              rng.uniform(-4, 4, 400)])
    bound = 0
    u_lo = (c.j_min - (states @ np.array(a_d).T)[:, 3]) / c.t_d
    u_hi = (c.j_max - (states @ np.array(a_d).T)[:, 3]) / c.t_d
    for x, lo_u, hi_u in zip(states, u_lo, u_hi):
        u = project_control(-200.0, x, c.t_d, lo, hi, first=True)
        x1 = rollout(x, [u], c.t_d)[1]
        if x1[3] < hi[1] - 1e-9:  # the jerk box did not cap it: the ego can stop without reversing
            assert stop_margin(x, u, c.t_d, c.j_max) >= -1e-9
        if x1[3] < hi[1] - 1e-9 and x1[2] < hi[0] - 1e-9 and u > lo_u + 1e-6:  # the stop bound decided u
            bound += 1
            assert u == pytest.approx(settle_control(x, c.t_d, c.j_max, lo_u, hi_u), abs=1e-8)
            assert stop_margin(x, u - 1e-6, c.t_d, c.j_max) < 0  # the least such control
    assert bound > 40
    with torch.no_grad():
        got = settle_control_torch(torch.tensor(states), torch.tensor(np.array(a_d).T), torch.tensor(np.array(b_d)),
                                   c.t_d, c.j_max, torch.tensor(u_lo), torch.tensor(u_hi)).numpy()
    ref = np.array([settle_control(x, c.t_d, c.j_max, a, b) for x, a, b in zip(states, u_lo, u_hi)])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-8)


@pytest.mark.parametrize("x0", [[0.0, 3.0, -2.0, 0.0], [0.0, 1.5, -2.0, -1.0], [0.0, 0.3, -0.5, 2.0]])  # can stop
def test_receding_first_controls_come_to_rest_without_reversing(x0):
    """A policy that always brakes as hard as it can, applied in receding horizon through the first
    stage's projection, brakes down to a crawl and never reverses within a step (dense sampling of
    v(t)); the later stages' rule alone (first=False) reverses from the same start."""
    from plannetx_ros.core.dynamics import box_limits, project_control

    c = CFG
    lo, hi = box_limits(c.a_min, c.a_max, c.j_min, c.j_max)
    t = np.linspace(0.0, c.t_d, 801)[1:]

    def drive(first: bool) -> float:
        x, low = np.array(x0), np.inf
        for _ in range(60):
            u = project_control(-500.0, x, c.t_d, lo, hi, first=first)
            low = min(low, float(np.min(x[1] + x[2] * t + x[3] * t ** 2 / 2 + u * t ** 3 / 6)))
            x = rollout(x, [u], c.t_d)[1]
        return low, x

    low, x = drive(True)
    assert low >= -1e-9
    assert 0.0 <= x[1] < 0.1  # braked down to a crawl, on the edge of the states that can still stop
    assert drive(False)[0] < -1e-3


def test_projected_rollouts_stay_at_rest_when_the_network_pushes_backwards(tiny):
    """A network that asks for negative snap at rest: every rendering (torch, numpy, C) keeps the plan
    at rest (the no-reversal rule of dynamics.project_control), as the MPC's plan at rest does."""
    torch.manual_seed(3)
    m = PlanNetX(CFG, 32, 2, lookahead=(1, 7), project=True).eval()
    with torch.no_grad():
        m.policy[-1].weight.zero_()
        m.policy[-1].bias.fill_(-3.0)
    x0 = np.array([5.0, 0.0, 0.0, 0.0])
    P = tiny.P[0].copy()
    with torch.inference_mode():
        X, U = m(torch.tensor(x0[None], dtype=torch.float32), torch.tensor(P[None], dtype=torch.float32))
    assert float(U.abs().max()) == 0.0 and float(X[0, :, 1:].abs().max()) == 0.0
    for f in (fast_model(m, np.float64), fast_model(m, np.float32, native=True)):
        Xf, Uf = f.plan(x0, P)
        assert np.all(Uf == 0.0) and np.all(Xf[:, 1:] == 0.0) and np.all(Xf[:, 0] == 5.0)
        assert f.first_control(x0, P) == 0.0


@pytest.mark.parametrize("bias", [2.0, -2.0])  # into the upper and the lower a, j bounds
@pytest.mark.parametrize("cls", [PlanNetX, PlanNetXEnc])
def test_projected_rollout_renderings_agree(cls, bias, tiny):
    """torch == fused numpy == C kernel == core project_control with the projection on, driven
    into the bounds by a scaled-up output layer."""
    from plannetx_ros.core.dynamics import project_control

    torch.manual_seed(5)
    m = cls(CFG, 48, 2, lookahead=(1, 7), project=True).eval()
    raw = cls(CFG, 48, 2, lookahead=(1, 7), project=False).eval()
    with torch.no_grad():
        m.policy[-1].weight.mul_(5.0)
        m.policy[-1].bias.fill_(bias)
    raw.load_state_dict(m.state_dict())
    x0 = torch.tensor(tiny.x0[:8], dtype=torch.float32)
    P = torch.tensor(tiny.P[:8], dtype=torch.float32)
    with torch.inference_mode():
        X, U = m(x0, P)
        _, U_raw = raw(x0, P)
    lo, hi = m.box
    j = X[:, 1:, 3].numpy()
    assert np.all(j >= CFG.j_min - 1e-4) and np.all(j <= CFG.j_max + 1e-4)
    assert not np.allclose(U[:, 0].numpy(), U_raw[:, 0].numpy())  # the projection was active
    with torch.inference_mode():  # float64 torch for the comparison with the float64 numpy path
        X64, U64 = m.double()(torch.tensor(tiny.x0[:8]), torch.tensor(tiny.P[:8]))
    m.float()
    f64 = fast_model(m, np.float64)
    f32, nat = fast_model(m, np.float32), fast_model(m, np.float32, native=True)
    lo_j, hi_j = np.r_[-np.inf, lo[1]], np.r_[np.inf, hi[1]]
    a_mattered = 0
    for i in range(8):
        u0 = project_control(float(U_raw[i, 0]), tiny.x0[i], CFG.t_d, lo, hi, first=True)
        assert float(U[i, 0]) == pytest.approx(u0, rel=1e-4, abs=1e-3)
        # every stage: the control is the core projection of the raw network output at that state
        pre = f64._pre(tiny.x0[i], tiny.P[i], CFG.horizon)
        for k in range(CFG.horizon):
            xk = X64[i, k].numpy()
            u_raw = f64._control(pre[k], *xk, float(tiny.P[i, 0, 5]))
            want = project_control(u_raw, xk, CFG.t_d, lo, hi, first=k == 0)
            assert float(U64[i, k]) == pytest.approx(want, rel=1e-9, abs=1e-9)
            a_mattered += abs(want - project_control(u_raw, xk, CFG.t_d, lo_j, hi_j, first=k == 0)) > 1e-6
        Xf, Uf = f64.plan(tiny.x0[i], tiny.P[i])
        np.testing.assert_allclose(Uf, U64[i].numpy(), rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(Xf, X64[i].numpy(), rtol=1e-8, atol=1e-8)
        assert f64.first_control(tiny.x0[i], tiny.P[i]) == pytest.approx(Uf[0], rel=1e-9, abs=1e-9)
        if nat.native:  # float32 weights in both (the kernel's accumulation order differs)
            Xr, Ur = f32.plan(tiny.x0[i], tiny.P[i])
            Xn, Un = nat.plan(tiny.x0[i], tiny.P[i])
            np.testing.assert_allclose(Un, Ur, rtol=1e-4, atol=2e-3)
            np.testing.assert_allclose(Xn, Xr, rtol=1e-4, atol=2e-3)
            assert nat.first_control(tiny.x0[i], tiny.P[i]) == pytest.approx(Ur[0], rel=1e-4, abs=2e-3)
    assert a_mattered > 0  # the acceleration bound changed some controls (not only the jerk bound)


def test_train_config_project_field():
    assert TrainConfig(project=True).project is True
    with pytest.raises(ValueError, match="TrainConfig.project"):
        TrainConfig(project="yes")
    with pytest.raises(ValueError, match="TrainConfig.project"):
        TrainConfig(model="bc", project=True)
    assert build_for(TrainConfig(project=True, width=16, depth=1), CFG).project is True


def test_enc_initialised_from_a_policy_plans_exactly_like_it(tiny):
    from plannetx_ros.core.learning.train import init_enc_from_policy

    torch.manual_seed(6)
    src = PlanNetX(CFG, 32, 2, lookahead=(1, 5)).eval()
    enc = PlanNetXEnc(CFG, 32, 2, lookahead=(1, 5)).eval()
    init_enc_from_policy(enc, src, "test")
    x0, P = torch.tensor(tiny.x0[:6]), torch.tensor(tiny.P[:6])
    with torch.no_grad():
        Xa, Ua = src.double()(x0, P)
        Xb, Ub = enc.double()(x0, P)
        assert float(enc.encode(x0, P).abs().max()) > 0  # the encoder is live, only its columns are zero
    np.testing.assert_allclose(Ub.numpy(), Ua.numpy(), rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="lookahead"):
        init_enc_from_policy(PlanNetXEnc(CFG, 32, 2, lookahead=(2,)), src, "test")


def test_a_widened_policy_plans_like_the_narrow_one(tiny):
    """Net2WiderNet: without noise the wider model computes the same plan (to float rounding); with
    the default noise the copies differ and the plan stays close."""
    from plannetx_ros.core.learning.train import init_wider_from_policy

    torch.manual_seed(7)
    src = PlanNetX(CFG, 24, 3, lookahead=(1, 5), project=True).eval().double()
    x0, P = torch.tensor(tiny.x0[:8]), torch.tensor(tiny.P[:8])
    with torch.no_grad():
        Xa, Ua = src(x0, P)
    for noise, tol in ((0.0, 1e-9), (1e-3, 0.5)):
        wide = PlanNetX(CFG, 40, 3, lookahead=(1, 5), project=True).double()
        init_wider_from_policy(wide, src, "test", noise=noise)
        with torch.no_grad():
            Xb, Ub = wide.eval()(x0, P)
        np.testing.assert_allclose(Ub.numpy(), Ua.numpy(), rtol=0, atol=tol * float(Ua.abs().max()))
        if noise:   # no copy equals the unit it was copied from
            new, old = wide.policy[0].weight[24:].detach(), src.policy[0].weight.detach()
            assert float((new[:, None, :] - old[None]).abs().amax(dim=2).min()) > 0
    with pytest.raises(ValueError, match="only the width may grow"):
        init_wider_from_policy(PlanNetX(CFG, 40, 2, lookahead=(1, 5)), src, "test")
    with pytest.raises(ValueError, match="only the width may grow"):
        init_wider_from_policy(PlanNetX(CFG, 16, 3, lookahead=(1, 5)), src, "test")


def test_ema_checkpoint_is_the_average_of_the_raw_weights_and_resumes(tmp_path, tiny):
    from plannetx_ros.core.learning.checkpoint import load_checkpoint
    from plannetx_ros.core.learning.train import train

    with pytest.raises(ValueError, match="TrainConfig.ema"):
        TrainConfig(ema=1.0)
    with pytest.raises(ValueError, match="TrainConfig.ema"):
        TrainConfig(ema=True)
    d = 0.75
    base = dict(model="plannetx", width=16, depth=1, lr=1e-2, batch_size=len(tiny.x0), seed=3, ema=d)
    # one epoch = one optimiser step: the average is d * w0 + (1 - d) * w1
    train(TrainConfig(**base, epochs=1, out=str(tmp_path / "one")), CFG, tiny, tiny)
    torch.manual_seed(3)
    w0 = build_for(TrainConfig(**base), CFG).state_dict()
    w1 = torch.load(tmp_path / "one" / "last.pt", weights_only=False)["model"]
    best = load_checkpoint(tmp_path / "one" / "best.pt", CFG)[0].state_dict()
    params = [k for k, _ in build_for(TrainConfig(**base), CFG).named_parameters()]
    assert params and set(params) < set(w0)
    for k in w0:
        if k in params:
            assert not torch.allclose(w0[k], w1[k]), k  # the step moved every weight
        torch.testing.assert_close(best[k], d * w0[k] + (1 - d) * w1[k], rtol=0, atol=1e-6)
    import json

    rec = json.loads((tmp_path / "one" / "metrics.jsonl").read_text().splitlines()[0])
    assert rec["val_traj_mse_raw"] != rec["val_traj_mse"]
    # stopped after epoch 1 and resumed == trained straight through
    train(TrainConfig(**base, epochs=3, out=str(tmp_path / "straight")), CFG, tiny, tiny)
    train(TrainConfig(**base, epochs=3, out=str(tmp_path / "split"), time_budget_s=1e-9), CFG, tiny, tiny)
    train(TrainConfig(**base, epochs=3, out=str(tmp_path / "split")), CFG, tiny, tiny)
    a = torch.load(tmp_path / "straight" / "last.pt", weights_only=False)
    b = torch.load(tmp_path / "split" / "last.pt", weights_only=False)
    assert a["epoch"] == b["epoch"] == 3
    for k in a["ema"]:
        torch.testing.assert_close(a["ema"][k], b["ema"][k], rtol=0, atol=0)


def test_loss_sampling_is_unbiased_bounded_and_resumes(tmp_path, tiny):
    from plannetx_ros.core.learning.train import sampling_probs, train

    for bad in ({"sampling": "hard"}, {"sampling_mix": 0.0}, {"sampling_mix": 1.5}, {"sampling_mix": True}):
        with pytest.raises(ValueError, match="TrainConfig.sampling"):
            TrainConfig(**bad)
    score = torch.tensor([0.0, 1.0, 3.0, 96.0])
    p = sampling_probs(score, 0.5)
    assert float(p.sum()) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(p.numpy(), 0.5 / 4 + 0.5 * score.double().numpy() / 100.0)
    w = 1.0 / (4 * p)
    assert float(w.max()) <= 1.0 / 0.5 + 1e-12  # weights bounded by 1 / mix
    # importance weights make the weighted mean an unbiased estimate of the plain mean
    loss = torch.tensor([0.5, 2.0, 1.0, 7.0], dtype=torch.float64)
    assert float((p * w * loss).sum()) == pytest.approx(float(loss.mean()), rel=1e-12)
    np.testing.assert_allclose(sampling_probs(torch.zeros(3), 0.5).numpy(), 1 / 3)

    base = dict(model="plannetx", width=16, depth=1, lr=1e-2, batch_size=8, seed=4, sampling="loss", sampling_mix=0.3)
    train(TrainConfig(**base, epochs=3, out=str(tmp_path / "straight")), CFG, tiny, tiny)
    train(TrainConfig(**base, epochs=3, out=str(tmp_path / "split"), time_budget_s=1e-9), CFG, tiny, tiny)
    train(TrainConfig(**base, epochs=3, out=str(tmp_path / "split")), CFG, tiny, tiny)
    a = torch.load(tmp_path / "straight" / "last.pt", weights_only=False)
    b = torch.load(tmp_path / "split" / "last.pt", weights_only=False)
    assert a["epoch"] == b["epoch"] == 3 and a["score"].shape == (len(tiny.x0),)
    torch.testing.assert_close(a["score"], b["score"], rtol=0, atol=0)
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0)
    # the scores are the per-instance losses the last batches saw: positive, finite
    assert bool(torch.isfinite(a["score"]).all()) and float(a["score"].min()) > 0
    # it learns: the loss falls as with uniform batches
    import json

    recs = [json.loads(line) for line in (tmp_path / "straight" / "metrics.jsonl").read_text().splitlines()]
    assert recs[-1]["val_loss"] < recs[0]["val_loss"]


def test_drop_box_breaking_leaves_out_expert_plans_that_break_a_box(tmp_path, tiny):
    """With drop_box_breaking the training split loses exactly the instances whose expert plan breaks
    a box (here 3, made to brake at -9 m/s^2), and the checkpoint's data identity says so."""
    import dataclasses

    from plannetx_ros.core.learning.checkpoint import read_checkpoint
    from plannetx_ros.core.learning.train import train

    with pytest.raises(ValueError, match="TrainConfig.drop_box_breaking"):
        TrainConfig(drop_box_breaking="yes")
    X = tiny.X.copy()
    X[[1, 4, 7], 5, 2] = -9.0
    broken = dataclasses.replace(tiny, X=X)
    cfg = TrainConfig(model="plannetx", width=16, depth=1, batch_size=8, epochs=1, seed=1,
                      drop_box_breaking=True, out=str(tmp_path / "run"))
    train(cfg, CFG, broken, tiny)
    ident = read_checkpoint(tmp_path / "run" / "best.pt")["dataset"]["train"]
    assert ident["dropped"] == {"box_breaking_expert_plan": 3} and ident["n"] == len(tiny) - 3
    kept = broken.select(np.arange(len(tiny)) % 2 == 0, "even")
    assert len(kept) == (len(tiny) + 1) // 2 and np.array_equal(kept.X, X[::2])
    with pytest.raises(ValueError, match="ExpertData.select"):
        broken.select(np.ones(3, dtype=bool), "bad")


def test_a_resumed_run_past_stop_after_trains_no_more_and_writes_its_test_metrics(tmp_path, tiny):
    """A run stopped by stop_after, resumed with the same settings: no further epoch (its weights
    are unchanged) and the best checkpoint carries the test metrics."""
    from plannetx_ros.core.learning.checkpoint import read_checkpoint
    from plannetx_ros.core.learning.train import train

    cfg = TrainConfig(model="plannetx", width=16, depth=1, batch_size=8, epochs=3, stop_after=1, seed=2,
                      out=str(tmp_path / "run"))
    train(cfg, CFG, tiny, tiny)
    before = (tmp_path / "run" / "last.pt").read_bytes()
    summary = train(cfg, CFG, tiny, tiny, test_data=tiny)
    assert (tmp_path / "run" / "last.pt").read_bytes() == before
    assert len((tmp_path / "run" / "metrics.jsonl").read_text().splitlines()) == 1
    assert read_checkpoint(tmp_path / "run" / "best.pt")["metrics"]["test"] == summary["test"]


def test_a_model_first_run_in_inference_mode_still_trains(tiny):
    torch.manual_seed(0)
    m = PlanNetX(CFG, width=16, depth=1)
    x0, P = torch.tensor(tiny.x0[:4], dtype=torch.float32), torch.tensor(tiny.P[:4], dtype=torch.float32)
    X, U = torch.tensor(tiny.X[:4], dtype=torch.float32), torch.tensor(tiny.U[:4], dtype=torch.float32)
    with torch.inference_mode():
        m(x0, P)  # caches the dynamics matrices
    loss = loss_fn("plannetx", m, x0, P, X, U, 0.98)
    loss.backward()
    assert all(p.grad is not None and bool(torch.isfinite(p.grad).all()) for p in m.parameters())
