"""Minimum-time maneuvers in 3-D (the thesis' outlook): Paper II's model by the direct method.

The vehicle is a point mass with mass-normalised thrust f along the unit vector b (the body z
axis), p'' = f b - g e_z, and b turns with the body rates: b' = w x b with |(p, q)| <= omega,
i.e. |w| <= omega for the part of w that turns b (the yaw rate does not). Non-dimensional as in
Paper I (gravity 1, rate bound 1). Multiple shooting with CasADi and IPOPT, as :mod:`.direct`.

What the minimum principle says is checked where it is known, with the costates read off the
NLP's multipliers of the shooting constraints (which approximate p(t) up to a common scale):
H = 1 + p.f constant and zero once scaled; the thrust at its upper bound where
Phi_T = p_v . b < 0 and at its lower where Phi_T > 0; the turn rate at its bound, turning b
along -(b x p_b), wherever b x p_b is not zero. The answer is the direct method's, on its grid:
unlike the 2-D solver's it is not refined, so it is reported with these residuals and never as
certified.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .direct import RK4_STEPS, require_casadi, shooting
from .model import Vehicle2D

INTERVALS = 80
GRAZING = 0.05  #: a switching function below this fraction of its largest value is not judged


@dataclass(frozen=True)
class Spatial:
    """A 3-D maneuver in SI units (z-up world) with its optimality residuals."""

    duration: float  #: [s]
    converged: bool
    status: str
    t: np.ndarray  #: (N + 1,) [s]
    position: np.ndarray  #: (N + 1, 3) [m]
    velocity: np.ndarray  #: (N + 1, 3) [m/s]
    thrust_axis: np.ndarray  #: (N + 1, 3) unit
    thrust: np.ndarray  #: (N,) [m/s^2]
    turn_rate: np.ndarray  #: (N, 3) [rad/s], the part of the body rate that turns the thrust axis
    hamiltonian_spread: float  #: (max - min) / |mean| of p.f over the intervals
    thrust_law: float  #: fraction of the judged intervals whose thrust breaks Phi_T's sign
    rate_law: float  #: largest 1 - cos(angle) between the turn and -(b x p_b), where judged
    generator_duration: float  #: [s] the Paper II plan it started from
    compute_s: float

    def summary(self) -> dict:
        return {"duration": self.duration, "certified": False, "method": "3-D direct (not refined)",
                "converged": self.converged, "status": self.status,
                "optimality": {"hamiltonian_spread": self.hamiltonian_spread, "thrust_law": self.thrust_law,
                               "rate_law": self.rate_law},
                "generator_duration": self.generator_duration, "compute_s": self.compute_s}


@lru_cache(maxsize=2)
def _solver(intervals: int):
    import casadi as ca

    x, u, h = ca.SX.sym("x", 9), ca.SX.sym("u", 4), ca.SX.sym("h")

    def f(x, u):
        b, w = x[6:9], u[1:4]
        return ca.vertcat(x[3:6], u[0] * b - ca.DM([0, 0, 1]), ca.cross(w, b))

    shoot = shooting(f, x, u, h, intervals)
    rhs = ca.Function("rhs", [x, u], [f(x, u)])
    X, U, T = ca.MX.sym("X", 9, intervals + 1), ca.MX.sym("U", 4, intervals), ca.MX.sym("T")
    start, end = ca.MX.sym("start", 9), ca.MX.sym("end", 9)
    gaps = ca.vec(shoot(X[:, :intervals], U, ca.repmat(T / (intervals * RK4_STEPS), 1, intervals)) - X[:, 1:])
    turn = ca.vec(ca.sum1(U[1:4, :] ** 2))  # |w|^2 <= 1
    # the axis keeps its length under w x b, so only its horizontal part is fixed at the end
    # (all three components would be a rank-deficient constraint), and it must point up
    g = ca.vertcat(gaps, X[:, 0] - start, X[:8, intervals] - end[:8], turn, X[8, intervals])
    nlp = {"x": ca.vertcat(ca.vec(X), ca.vec(U), T), "f": T, "g": g, "p": ca.vertcat(start, end)}
    solver = ca.nlpsol("minimum_time_3d", "ipopt", nlp,
                       {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-9,
                                                       "max_iter": 3000}})
    return solver, rhs


def solve_spatial(vehicle: Vehicle2D, position0, position1, velocity0=(0.0, 0.0, 0.0),
                  acceleration0=(0.0, 0.0, 0.0), intervals: int = INTERVALS) -> Spatial:
    """The minimum time from a state (z-up world, SI; the thrust axis that of the kinematic
    acceleration ``acceleration0``, hover by default) to rest at ``position1``.

    The direct method starts from the Paper II generator's plan of the same move, sampled on
    the grid: a feasible trajectory, so no user guess is needed.
    """
    require_casadi()
    from ..decoupling import VehicleLimits
    from ..generator import Generator, InitialState

    values = [np.asarray(v, float) for v in (position0, position1, velocity0, acceleration0)]
    if any(v.shape != (3,) or not np.all(np.isfinite(v)) for v in values):
        raise ValueError("positions, velocity and acceleration must be 3 finite numbers each")
    began = time.perf_counter()
    limits = VehicleLimits(a_min=vehicle.a_min, a_max=vehicle.a_max, omega_xy_max=vehicle.omega_max, g=vehicle.g)
    plan = Generator(limits).plan(InitialState(values[0], values[2], values[3]), values[1])
    t = np.linspace(0.0, plan.duration, intervals + 1)
    pos, vel, acc, jerk = plan.sample(t)
    force = acc + np.array([0.0, 0.0, vehicle.g])
    f = np.linalg.norm(force, axis=1)
    axis = force / f[:, None]
    axis_rate = (jerk - np.einsum("ij,ij->i", jerk, axis)[:, None] * axis) / f[:, None]
    turn = np.cross(axis, axis_rate)  # w with w x b = b'
    L, tu = vehicle.length_unit, vehicle.time_unit
    path = np.hstack([pos / L, vel * tu / L, axis])
    mid = 0.5 * (turn[1:] + turn[:-1]) * tu
    inputs = np.hstack([(0.5 * (f[1:] + f[:-1]) / vehicle.g)[:, None], mid])
    start, end = path[0], np.concatenate([values[1] / L, np.zeros(3), [0.0, 0.0, 1.0]])
    lo, hi = vehicle.thrust_bounds
    solver, rhs = _solver(intervals)
    n_states = 9 * (intervals + 1)
    guess = np.concatenate([path.ravel(), inputs.ravel(), [plan.duration / tu]])
    lower, upper = np.full(guess.size, -np.inf), np.full(guess.size, np.inf)
    lower[n_states:-1:4], upper[n_states:-1:4] = lo, hi
    lower[-1] = 1e-3
    n_gaps = 9 * (intervals + 2) - 1
    lbg = np.concatenate([np.zeros(n_gaps), np.full(intervals, -np.inf), [0.0]])
    ubg = np.concatenate([np.zeros(n_gaps), np.ones(intervals), [np.inf]])
    result = solver(x0=guess, lbx=lower, ubx=upper, lbg=lbg, ubg=ubg, p=np.concatenate([start, end]))
    stats = solver.stats()
    w = np.asarray(result["x"]).ravel()
    T = float(w[-1])
    X = w[:n_states].reshape(intervals + 1, 9)
    U = w[n_states:-1].reshape(intervals, 4)
    costates = np.asarray(result["lam_g"]).ravel()[:9 * intervals].reshape(intervals, 9)  # p(t_{k+1})
    spread, thrust_law, rate_law = _optimality(X, U, costates, rhs, (lo, hi))
    return Spatial(T * tu, bool(stats["success"]), str(stats["return_status"]), np.linspace(0, T * tu, intervals + 1),
                   X[:, :3] * L, X[:, 3:6] * L / tu, X[:, 6:9], U[:, 0] * vehicle.g, U[:, 1:4] / tu,
                   spread, thrust_law, rate_law, plan.duration, time.perf_counter() - began)


def _optimality(X, U, costates, rhs, thrust_bounds) -> tuple[float, float, float]:
    """The minimum principle's residuals on the direct solution (module docstring)."""
    pf = np.array([float(costates[k] @ np.asarray(rhs(X[k + 1], U[k])).ravel()) for k in range(len(U))])
    mean = float(np.mean(pf))
    spread = float((pf.max() - pf.min()) / abs(mean)) if mean else math.inf
    p = costates * (-1.0 / mean) if mean else costates  # H = 1 + p.f = 0
    b = X[1:, 6:9]
    phi_t = np.einsum("ij,ij->i", p[:, 3:6], b)
    lo, hi = thrust_bounds
    judged = np.abs(phi_t) > GRAZING * np.max(np.abs(phi_t))
    at_high = U[:, 0] > 0.5 * (lo + hi)
    wrong = judged & (at_high != (phi_t < 0))
    thrust_law = float(np.sum(wrong) / max(np.sum(judged), 1))
    steer = -np.cross(b, p[:, 6:9])
    size = np.linalg.norm(steer, axis=1)
    turn = U[:, 1:4] - np.einsum("ij,ij->i", U[:, 1:4], b)[:, None] * b  # the part that turns b
    judged = size > GRAZING * np.max(size)
    cos = np.einsum("ij,ij->i", turn[judged], steer[judged]) / (
        np.linalg.norm(turn[judged], axis=1) * size[judged] + 1e-300)
    rate_law = float(np.max(1.0 - cos)) if np.any(judged) else 0.0
    return spread, thrust_law, rate_law
