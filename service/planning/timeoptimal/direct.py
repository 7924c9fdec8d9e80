"""The direct method: a first minimum-time solution with no user guess (issue 12, step 1).

Multiple shooting with CasADi and IPOPT: ``intervals`` pieces of constant input, each
integrated by two RK4 steps of Eq. (11), the final time free. The starting point is the
straight line between the end points at hover thrust, which needs no knowledge of the maneuver;
the caller tries several end pitches (flips) and keeps the fastest. The solution approximates
the bang-bang and singular arcs on the grid; :mod:`.pmp` reads its structure and refines it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .model import Vehicle2D

INTERVALS = 120
RK4_STEPS = 2


class SolverUnavailable(RuntimeError):
    """CasADi is not installed (it is the ``optimal`` extra)."""


@dataclass(frozen=True)
class DirectSolution:
    """IPOPT's answer in non-dimensional units: T, states at the nodes, inputs per interval."""

    duration: float
    states: np.ndarray  #: (N + 1, 5)
    rates: np.ndarray  #: (N,) u_R per interval
    thrusts: np.ndarray  #: (N,) u_T per interval
    converged: bool
    status: str
    compute_s: float

    @property
    def times(self) -> np.ndarray:
        return np.linspace(0.0, self.duration, len(self.states))


def duration_guess(vehicle: Vehicle2D, start: np.ndarray, end: np.ndarray) -> float:
    """A non-dimensional duration to start from: a bang-bang move of the larger displacement at
    the thrust left beyond gravity, plus the time to turn through the pitch change."""
    lo, hi = vehicle.thrust_bounds
    distance = math.hypot(end[0] - start[0], end[2] - start[2])
    return 2.0 * math.sqrt(distance / (hi - 1.0)) + abs(end[4] - start[4]) + 0.5


def solve_direct(vehicle: Vehicle2D, start: np.ndarray, end: np.ndarray,
                 intervals: int = INTERVALS, max_iter: int = 3000) -> DirectSolution:
    """Minimise T over piecewise-constant inputs between two non-dimensional states."""
    try:
        import casadi as ca
    except ImportError as exc:
        raise SolverUnavailable("the time-optimal solver needs CasADi: pip install 'skylap[optimal]'") from exc
    began = time.perf_counter()
    lo, hi = vehicle.thrust_bounds
    opti = ca.Opti()
    X = opti.variable(5, intervals + 1)
    U = opti.variable(2, intervals)
    T = opti.variable()
    h = T / (intervals * RK4_STEPS)

    def f(x, u):
        return ca.vertcat(x[1], u[1] * ca.sin(x[4]), x[3], u[1] * ca.cos(x[4]) - 1.0, u[0])

    for k in range(intervals):
        x, u = X[:, k], U[:, k]
        for _ in range(RK4_STEPS):
            k1 = f(x, u)
            k2 = f(x + h / 2 * k1, u)
            k3 = f(x + h / 2 * k2, u)
            k4 = f(x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        opti.subject_to(X[:, k + 1] == x)
    opti.subject_to(X[:, 0] == start)
    opti.subject_to(X[:, intervals] == end)
    opti.subject_to(opti.bounded(-1.0, U[0, :], 1.0))
    opti.subject_to(opti.bounded(lo, U[1, :], hi))
    opti.subject_to(T >= 1e-3)
    opti.minimize(T)
    s = np.linspace(0.0, 1.0, intervals + 1)
    opti.set_initial(X, np.outer(start, 1 - s) + np.outer(end, s))
    opti.set_initial(U[1, :], 1.0)
    opti.set_initial(T, duration_guess(vehicle, start, end))
    opti.solver("ipopt", {"print_time": False},
                {"print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": 1e-10})
    try:
        sol = opti.solve()
        value, converged = sol.value, True
        status = sol.stats()["return_status"]
    except RuntimeError:  # not converged: the last iterate, reported as such
        value, converged = opti.debug.value, False
        status = opti.debug.stats()["return_status"]
    return DirectSolution(float(value(T)), np.asarray(value(X)).T.copy(), np.atleast_1d(value(U[0, :])).ravel(),
                          np.atleast_1d(value(U[1, :])).ravel(), converged, status,
                          time.perf_counter() - began)
