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


STOP_BISECTIONS = 40  # halvings of the jerk box's control interval (<= 40 m/s^4 wide): 1e-10 m/s^4


def cubic_min(c0: float, c1: float, c2: float, c3: float, t_end: float) -> float:
    """min over t in [0, t_end] of c0 + c1 t + c2 t^2 + c3 t^3: the ends and the stationary points."""
    ts = [0.0, t_end]
    if c3 != 0.0:
        disc = 4.0 * c2 * c2 - 12.0 * c3 * c1
        if disc >= 0.0:
            r = math.sqrt(disc)
            ts += [(-2.0 * c2 + r) / (6.0 * c3), (-2.0 * c2 - r) / (6.0 * c3)]
    elif c2 != 0.0:
        ts.append(-c1 / (2.0 * c2))
    return min(c0 + t * (c1 + t * (c2 + t * c3)) for t in (min(max(t, 0.0), t_end) for t in ts))


def stop_margin(x: np.ndarray, u: float, t_d: float, j_max: float) -> float:
    """The lowest speed [m/s] of the applied step (snap u from x (4,)) followed by the best stop: one
    step of the snap that takes the jerk to j_max, then j_max until a = 0. >= 0: after u the ego can
    still stop without reversing (continuously, not only at the stages); increases with u."""
    a_d, b_d = discrete_matrices(t_d)
    x = np.asarray(x, dtype=np.float64)
    low = cubic_min(x[1], x[2], x[3] / 2.0, u / 6.0, t_d)
    x1 = a_d @ x + b_d * u
    ub = (j_max - x1[3]) / t_d
    low = min(low, cubic_min(x1[1], x1[2], x1[3] / 2.0, ub / 6.0, t_d))
    x2 = a_d @ x1 + b_d * ub
    return min(low, x2[1] - x2[2] * x2[2] / (2.0 * j_max) if x2[2] < 0.0 else x2[1])


def settle_control(x: np.ndarray, t_d: float, j_max: float, u_lo: float, u_hi: float) -> float:
    """The least control in [u_lo, u_hi] (the jerk box's interval) after which the ego can still stop
    without reversing (:func:`stop_margin` >= 0), by bisection; u_hi where none can, u_lo where all can."""
    if stop_margin(x, u_hi, t_d, j_max) < 0.0:
        return u_hi
    if stop_margin(x, u_lo, t_d, j_max) >= 0.0:
        return u_lo
    for _ in range(STOP_BISECTIONS):
        mid = 0.5 * (u_lo + u_hi)
        if stop_margin(x, mid, t_d, j_max) >= 0.0:
            u_hi = mid
        else:
            u_lo = mid
    return u_hi


def first_stage_floor(x: np.ndarray, t_d: float, lo: np.ndarray, hi: np.ndarray) -> float:
    """The first stage's stop bound of :func:`project_control` for state x (4,): the least control,
    within the jerk box's interval, after which the ego can still stop without reversing."""
    a_d, b_d = discrete_matrices(t_d)
    fj = float(a_d[3] @ np.asarray(x, dtype=np.float64))
    return settle_control(x, t_d, float(hi[1]), (lo[1] - fj) / b_d[3], (hi[1] - fj) / b_d[3])


def project_control(u: float, x: np.ndarray, t_d: float, lo: np.ndarray, hi: np.ndarray,
                    first: bool = False) -> float:
    """The control u [m/s^4] clamped so that the next state keeps a, j in [lo, hi] (each (2,)).

    The next state is A_d x + B_d u with B_d > 0 in every row, so each bound is an interval of u;
    the acceleration clamp comes first, the jerk clamp last, so the jerk box (reachable from any
    state inside it) always holds afterwards and the acceleration box whenever the jerk box allows
    it (always from inside both boxes when the jerk box is symmetric). Before them, no reversal: where
    the free response keeps the next speed >= 0, u is raised to at least the control that stops there
    (at rest, u >= 0; the plan then stays at rest, as the MPC's does). That bound is <= 0 and binds only
    on a negative control, so it moves u by at most |u|, unlike a general one-step speed bound, which
    through the triple integrator is extremely high-gain (B_d[1] = t_d^3 / 6: it made plans much worse,
    test trajectory MSE 0.0147 -> 0.069: an imitated state a little off a standstill jumps to the jerk
    bound). ``first``: the first stage, whose state is the measured x0 rather than an imitation,
    instead keeps the ego able to stop without reversing, within the step and after it
    (:func:`settle_control`, with the jerk bound hi[1]): the applied control never leaves the ego in a
    state from which every control reverses it. A bound on the next stage's speed alone comes too
    late there (a next speed of 0 while still decelerating reverses within the step after). At later
    stages, where the free response itself reverses, only the learned plan can avoid it. The learned
    planners use this to keep their plans inside the OCP's hard a, j boxes (torch and C renderings
    in ``learning.models`` and ``learning.fast``).
    """
    a_d, b_d = discrete_matrices(t_d)
    free = a_d @ np.asarray(x, dtype=np.float64)
    if first:
        if stop_margin(x, u, t_d, float(hi[1])) < 0.0:  # else u is above the (monotone) bound already
            u = max(u, first_stage_floor(x, t_d, lo, hi))
    elif free[1] >= 0.0 and u < -free[1] / b_d[1]:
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
