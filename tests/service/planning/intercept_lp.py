"""An independent check of the 1-D interception: the problem discretised in jerk and solved as
linear programs (scipy's HiGHS). Piecewise-constant jerk on a grid is a restriction of the
continuous problem, so the LP can only do worse than the true optimum: its reachable interval
lies inside the exact one, and its shortest time to rest is no shorter."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

#: HiGHS's feasibility tolerances tightened from 1e-7: at the defaults they, not the step, set
#: the reachable interval's gap beyond about 400 steps (2e-5 relative at 800 and 1600 steps).
TIGHT = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}


def _maps(steps: list[float]):
    """p, v, a at every node as affine maps of the jerks: (const (n+1, 3) for x0 = e_k...)"""
    n = len(steps)
    P, V, A = np.zeros((n + 1, n)), np.zeros((n + 1, n)), np.zeros((n + 1, n))
    free = np.zeros((n + 1, 3, 3))  # the initial state's contribution: rows p, v, a; cols p0, v0, a0
    free[0] = np.eye(3)
    t = 0.0
    for k, dt in enumerate(steps):
        Phi = np.array([[1, dt, dt * dt / 2], [0, 1, dt], [0, 0, 1]])
        Gam = np.array([dt ** 3 / 6, dt * dt / 2, dt])
        free[k + 1] = Phi @ free[k]
        prev = np.vstack([P[k], V[k], A[k]])
        nxt = Phi @ prev
        nxt[:, k] += Gam
        P[k + 1], V[k + 1], A[k + 1] = nxt
        t += dt
    return free, P, V, A


def reachable_lp(p0, v0, a0, jerk, lower, upper, t_hat, n=400) -> tuple[float, float]:
    """min and max of the position at t̂ over jerks |u| <= J, lower <= acc <= upper (constant)."""
    free, P, V, A = _maps([t_hat / n] * n)
    x0 = np.array([p0, v0, a0])
    acc_free = free[:, 2] @ x0
    A_ub = np.vstack([A[1:], -A[1:]])
    b_ub = np.concatenate([upper - acc_free[1:], acc_free[1:] - lower])
    out = []
    for sign in (1.0, -1.0):
        res = linprog(sign * P[-1], A_ub=A_ub, b_ub=b_ub, bounds=[(-jerk, jerk)] * n, method="highs",
                      options=TIGHT)
        out.append(float(free[-1, 0] @ x0 + P[-1] @ res.x))
    return out[0], out[1]


def feasible_lp(p0, v0, a0, jerk, lower, upper, t_hat, q_hat, t_rest, n1=120, n2=120) -> bool:
    """Whether some jerk passes q̂ at t̂ and rests (v = a = 0) at ``t_rest`` (> t̂)."""
    steps = [t_hat / n1] * n1 + [(t_rest - t_hat) / n2] * n2
    free, P, V, A = _maps(steps)
    x0 = np.array([p0, v0, a0])
    acc_free = free[:, 2] @ x0
    A_ub = np.vstack([A[1:], -A[1:]])
    b_ub = np.concatenate([upper - acc_free[1:], acc_free[1:] - lower])
    A_eq = np.vstack([P[n1], V[-1], A[-1]])
    b_eq = np.array([q_hat - free[n1, 0] @ x0, -free[-1, 1] @ x0, -free[-1, 2] @ x0])
    res = linprog(np.zeros(len(steps)), A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq,
                  bounds=[(-jerk, jerk)] * len(steps), method="highs")
    return res.status == 0


def shortest_rest_lp(p0, v0, a0, jerk, lower, upper, t_hat, q_hat, t_max, tol=1e-3) -> float:
    """The shortest LP-feasible time to rest, by bisection over t_rest in (t̂, t_max]."""
    lo, hi = t_hat, t_max
    if not feasible_lp(p0, v0, a0, jerk, lower, upper, t_hat, q_hat, hi):
        return np.inf
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        if feasible_lp(p0, v0, a0, jerk, lower, upper, t_hat, q_hat, mid):
            hi = mid
        else:
            lo = mid
    return hi
