"""Open-loop metrics (the paper's Table 1) of a model on expert data.

trajectory MSE: mean over instances, stages k = 1..N and the 4 state components of
  (x_hat_k - x*_k)^2 in SI units (m, m/s, m/s^2, m/s^3), undiscounted;
policy MSE: mean over instances of (u_hat_0 - u*_0)^2 [m^2/s^8].
Per-component trajectory MSEs (``traj_mse_s`` ...) are reported too.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch

from .dataset import ExpertData
from .models import predict

# The paper's Table 1 (open-loop performance, test set), for side-by-side reporting.
PAPER_TABLE1 = {
    "bc": {"policy_mse": 0.66, "traj_mse": None},
    "plannetx": {"policy_mse": 107.68, "traj_mse": 0.01},
    "plannetx_enc": {"policy_mse": 96.72, "traj_mse": 0.02},
    "plannetx_lu": {"policy_mse": 9.37, "traj_mse": 0.84},
}


def evaluate_arrays(X_hat: np.ndarray, U_hat: np.ndarray, X: np.ndarray, U: np.ndarray) -> dict[str, Any]:
    """Metrics from predicted X_hat (M, N+1, 4), U_hat (M, N) and expert X, U."""
    err = (np.asarray(X_hat[:, 1:], np.float64) - X[:, 1:]) ** 2
    out = {"n": int(X.shape[0]), "traj_mse": float(err.mean()),
           "policy_mse": float(np.mean((np.asarray(U_hat[:, 0], np.float64) - U[:, 0]) ** 2)),
           "control_mse": float(np.mean((np.asarray(U_hat, np.float64) - U) ** 2))}
    for i, name in enumerate("svaj"):
        out[f"traj_mse_{name}"] = float(err[:, :, i].mean())
    out["traj_mse_p95_instance"] = float(np.quantile(err.mean(axis=(1, 2)), 0.95))
    return out


def evaluate_model(model: torch.nn.Module, data: ExpertData, batch: int = 2048) -> dict[str, Any]:
    """Roll the model out on every instance (no autograd) and compute the metrics."""
    xs, us = [], []
    dtype = next(model.parameters()).dtype
    with torch.inference_mode():
        for i in range(0, len(data), batch):
            x0 = torch.as_tensor(data.x0[i:i + batch], dtype=dtype)
            P = torch.as_tensor(data.P[i:i + batch], dtype=dtype)
            Xh, Uh = predict(model, x0, P)
            xs.append(Xh.double().numpy())
            us.append(Uh.double().numpy())
    return evaluate_arrays(np.concatenate(xs), np.concatenate(us), data.X, data.U)
