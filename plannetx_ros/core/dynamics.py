"""The quadruple integrator d^4 s / dt^4 = u, discretised exactly with a zero-order hold.

This module is the single definition of the dynamics: the MPC (numpy and CasADi), the simulator
and the torch roll-out all take ``A_d, B_d`` from :func:`discrete_matrices`.
"""
from __future__ import annotations

import functools
import math

import numpy as np

N_X = 4  # [s, v, a, j]


@functools.lru_cache(maxsize=32)
def _discrete_matrices_cached(t_d: float) -> tuple[np.ndarray, np.ndarray]:
    # Augmented continuous system [[A_c, B_c], [0, 0]] is nilpotent (power 5 vanishes), so its
    # exponential series terminates: the ZOH discretisation below is exact, not truncated.
    m = np.zeros((N_X + 1, N_X + 1))
    for i in range(N_X):
        m[i, i + 1] = 1.0  # s' = v, v' = a, a' = j, j' = u
    term = np.eye(N_X + 1)
    exp = np.eye(N_X + 1)
    for k in range(1, N_X + 2):
        term = term @ (m * t_d) / k
        exp = exp + term
    a_d = exp[:N_X, :N_X].copy()
    b_d = exp[:N_X, N_X].copy()
    a_d.setflags(write=False)
    b_d.setflags(write=False)
    return a_d, b_d


def discrete_matrices(t_d: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH matrices: x_{k+1} = A_d x_k + B_d u_k. Returns A_d (4, 4) and B_d (4,)."""
    if not (math.isfinite(t_d) and t_d > 0):
        raise ValueError(f"t_d must be a finite number > 0, got {t_d}")
    return _discrete_matrices_cached(float(t_d))


def step(x: np.ndarray, u: float, t_d: float) -> np.ndarray:
    """One exact step of length t_d from state x (4,) under constant snap u."""
    a_d, b_d = discrete_matrices(t_d)
    return a_d @ np.asarray(x, dtype=np.float64) + b_d * float(u)


def rollout(x0: np.ndarray, controls: np.ndarray, t_d: float) -> np.ndarray:
    """States (N+1, 4) from x0 (4,) under controls (N,)."""
    a_d, b_d = discrete_matrices(t_d)
    controls = np.asarray(controls, dtype=np.float64).reshape(-1)
    states = np.empty((controls.shape[0] + 1, N_X))
    states[0] = x0
    for k, u in enumerate(controls):
        states[k + 1] = a_d @ states[k] + b_d * u
    return states


def box_limits(a_min: float, a_max: float, j_min: float, j_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds (2,) of the next state's [a, j] used by :func:`project_control`."""
    return np.array([a_min, j_min], dtype=np.float64), np.array([a_max, j_max], dtype=np.float64)


def project_control(u: float, x: np.ndarray, t_d: float, lo: np.ndarray, hi: np.ndarray) -> float:
    """The control u [m/s^4] clamped so that the next state keeps a, j in [lo, hi] (each (2,)).

    The next state is A_d x + B_d u with B_d > 0 in every row, so each bound is an interval of u;
    the acceleration clamp comes first, the jerk clamp last, so the jerk box (reachable from any
    state inside it) always holds afterwards and the acceleration box whenever the jerk box allows
    it (always from inside both boxes when the jerk box is symmetric). Before them, no reversal: where
    the free response keeps the next speed >= 0, u is raised to at least the control that stops there
    (at rest, u >= 0; the plan then stays at rest, as the MPC's does). That bound is <= 0 and binds only
    on a negative control, so it moves u by at most |u|, unlike a general one-step speed bound, which
    through the triple integrator is extremely high-gain (B_d[1] = t_d^3 / 6: it made plans much worse,
    test trajectory MSE 0.0147 -> 0.069); where the free response itself reverses, only the learned
    plan can avoid it. The learned planners use this to keep their plans inside the OCP's hard a, j
    boxes (torch and C renderings in ``learning.models`` and ``learning.fast``).
    """
    a_d, b_d = discrete_matrices(t_d)
    free = a_d @ np.asarray(x, dtype=np.float64)
    if free[1] >= 0.0 and u < -free[1] / b_d[1]:
        u = -free[1] / b_d[1]
    for r in (2, 3):
        low, high = (lo[r - 2] - free[r]) / b_d[r], (hi[r - 2] - free[r]) / b_d[r]
        u = low if u < low else (high if u > high else u)
    return float(u)


def casadi_step(t_d: float):
    """CasADi rendering: a ``casadi.Function('f', [x, u], [x_next])`` built from the same A_d, B_d."""
    import casadi as ca

    a_d, b_d = discrete_matrices(t_d)
    x = ca.SX.sym("x", N_X)
    u = ca.SX.sym("u")
    return ca.Function("f", [x, u], [ca.DM(a_d) @ x + ca.DM(b_d) * u], ["x", "u"], ["x_next"])
