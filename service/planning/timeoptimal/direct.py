"""The direct method: a first minimum-time solution with no user guess (issue 12, step 1).

Multiple shooting with CasADi and IPOPT: ``intervals`` pieces of constant input, each
integrated by two RK4 steps of Eq. (11), the final time free. Built as one mapped step function
over plain bounds (0.1 s a solve here; CasADi's ``Opti`` helper took 1-2 s for the same NLP). The starting point is the
straight line between the end points at hover thrust, which needs no knowledge of the maneuver;
the caller tries several end pitches (flips) and keeps the fastest. The solution approximates
the bang-bang and singular arcs on the grid; :mod:`.pmp` reads its structure and refines it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .model import Vehicle2D

INTERVALS = 120
RK4_STEPS = 2


class SolverUnavailable(RuntimeError):
    """CasADi is not installed (it is the ``optimal`` extra)."""


@dataclass(frozen=True)
class DirectSolution:
    """IPOPT's answer in non-dimensional units: T, states at the nodes, inputs per interval
    (converged or not: the certificate, not IPOPT's status, says whether it is optimal)."""

    duration: float
    states: np.ndarray  #: (N + 1, 5)
    rates: np.ndarray  #: (N,) u_R per interval
    thrusts: np.ndarray  #: (N,) u_T per interval

    @property
    def times(self) -> np.ndarray:
        return np.linspace(0.0, self.duration, len(self.states))


def duration_guess(vehicle: Vehicle2D, start: np.ndarray, end: np.ndarray) -> float:
    """A non-dimensional duration to start from: a bang-bang move of the larger displacement at
    the thrust left beyond gravity, plus the time to turn through the pitch change."""
    hi = vehicle.thrust_bounds[1]
    distance = math.hypot(end[0] - start[0], end[2] - start[2])
    return 2.0 * math.sqrt(distance / (hi - 1.0)) + abs(end[4] - start[4]) + 0.5


def require_casadi() -> None:
    try:
        import casadi  # noqa: F401
    except ImportError as exc:
        raise SolverUnavailable("the time-optimal solver needs CasADi: pip install 'skylap[optimal]'") from exc


def shooting(f, x, u, h, intervals: int):
    """``RK4_STEPS`` RK4 steps of ``x' = f(x, u)`` over ``RK4_STEPS h``, mapped over ``intervals``
    shooting intervals: a CasADi Function of (states, inputs, step sizes), one column each."""
    import casadi as ca

    step = x
    for _ in range(RK4_STEPS):
        k1 = f(step, u)
        k2 = f(step + h / 2 * k1, u)
        k3 = f(step + h / 2 * k2, u)
        k4 = f(step + h * k3, u)
        step = step + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("shoot", [x, u, h], [step]).map(intervals)


@lru_cache(maxsize=4)
def _solver(intervals: int):
    """The NLP, built once per grid: a mapped RK4 step per interval, states, inputs and T the
    unknowns, the end points parameters."""
    import casadi as ca

    x, u, h = ca.SX.sym("x", 5), ca.SX.sym("u", 2), ca.SX.sym("h")

    def f(x, u):  # Eq. (11)
        return ca.vertcat(x[1], u[1] * ca.sin(x[4]), x[3], u[1] * ca.cos(x[4]) - 1.0, u[0])

    shoot = shooting(f, x, u, h, intervals)
    X, U, T = ca.MX.sym("X", 5, intervals + 1), ca.MX.sym("U", 2, intervals), ca.MX.sym("T")
    start, end = ca.MX.sym("start", 5), ca.MX.sym("end", 5)
    h_all = ca.repmat(T / (intervals * RK4_STEPS), 1, intervals)
    gaps = ca.vertcat(ca.vec(shoot(X[:, :intervals], U, h_all) - X[:, 1:]), X[:, 0] - start,
                      X[:, intervals] - end)
    nlp = {"x": ca.vertcat(ca.vec(X), ca.vec(U), T), "f": T, "g": gaps, "p": ca.vertcat(start, end)}
    return ca.nlpsol("minimum_time", "ipopt", nlp,
                     {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10,
                                                     "max_iter": 3000}})


def solve_direct(vehicle: Vehicle2D, start: np.ndarray, end: np.ndarray,
                 intervals: int = INTERVALS) -> DirectSolution:
    """Minimise T over piecewise-constant inputs between two non-dimensional states."""
    require_casadi()
    lo, hi = vehicle.thrust_bounds
    solver = _solver(intervals)
    n_states = 5 * (intervals + 1)
    s = np.linspace(0.0, 1.0, intervals + 1)
    guess = np.concatenate([(np.outer(start, 1 - s) + np.outer(end, s)).ravel(order="F"),
                            np.tile([0.0, 1.0], intervals), [duration_guess(vehicle, start, end)]])
    lower, upper = np.full(guess.size, -np.inf), np.full(guess.size, np.inf)
    lower[n_states:-1:2], upper[n_states:-1:2] = -1.0, 1.0  # u_R, Eq. (12)
    lower[n_states + 1:-1:2], upper[n_states + 1:-1:2] = lo, hi  # u_T
    lower[-1] = 1e-3
    result = solver(x0=guess, lbx=lower, ubx=upper, lbg=0.0, ubg=0.0, p=np.concatenate([start, end]))
    w = np.asarray(result["x"]).ravel()
    inputs = w[n_states:-1].reshape(intervals, 2)
    return DirectSolution(float(w[-1]), w[:n_states].reshape(intervals + 1, 5), inputs[:, 0].copy(),
                          inputs[:, 1].copy())
