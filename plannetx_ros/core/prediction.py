"""Lead-vehicle forward prediction (paper): constant acceleration for t_acc, then zero; v >= 0."""
from __future__ import annotations

import numpy as np


def predict_lead(s0: float, v0: float, a0: float, horizon: int, t_d: float, t_acc: float) -> np.ndarray:
    """Predicted lead rear [s, v, a] at t_k = k t_d, k = 0..horizon: (horizon+1, 3).

    The lead keeps acceleration a0 for ``t_acc`` seconds, then coasts at constant speed; when a
    braking lead reaches standstill it stays there (speed never below 0). Exact piecewise integration.
    """
    vals = np.array([s0, v0, a0], dtype=np.float64)
    if not np.all(np.isfinite(vals)):
        raise ValueError("lead state: contains NaN or Inf")
    if v0 < 0:
        raise ValueError(f"lead state: speed must be >= 0, got {v0}")
    t = np.arange(horizon + 1) * t_d
    # Time during which the acceleration acts: until t_acc, or until standstill when braking.
    t_active = t_acc
    if a0 < 0:
        t_active = min(t_acc, v0 / -a0)
    ta = np.minimum(t, t_active)
    v_a = v0 + a0 * ta
    s_a = s0 + v0 * ta + 0.5 * a0 * ta ** 2
    v = np.maximum(v_a, 0.0)
    s = s_a + v * (t - ta)
    a = np.where(t < t_active, a0, 0.0)
    return np.stack([s, v, a], axis=1)
