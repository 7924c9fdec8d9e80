"""Constraint-aware learning (issue 16): each iteration's correction is the one that minimises
the predicted error subject to the predicted thrust and tilt rate staying within the airframe's
limits, after the optimisation-based ILC of Schoellig, Mueller and D'Andrea (Autonomous Robots
33, 2012), who pose the update as a convex program.

Prediction, on the same closed-loop model G the unconstrained law (Paper IV Eq. (19)) inverts:
a change dU_k of the set point's coefficient k moves the vehicle by G(k W) dU_k. What is bounded
is a force f along the lap (the thrust is |f + g e_z|, the tilt rate |f x f'| / |f + g e_z|^2),
predicted from the reference, the measured error's series and dU:

* the tracking law's command (``command`` given; what :class:`service.laps.LapRunner` uses):
  Eq. (5), stiffness (u - e) - damping (velocity), so f changes by
  (diag(1/tau^2) (I - G_k) - j k W diag(2 zeta/tau) G_k) dU_k. It is the command that saturates,
  leading the path by the attitude loop's lag;
* or the path itself: the reference's acceleration plus the error's, plus the rotor drag k_r
  times the velocity, changing by ((j k W)^2 + k_r j k W) G_k dU_k. Bounding it never bound in
  flight (README); it stays for that comparison.

The program (a QP, solved by OSQP: sparse, warm-startable, made for exactly this size):

* minimise the predicted mean-square error sum_k w_k |mu_k Y_k + G_k dU_k|^2 (w_0 = 1, w_k = 1/2
  by Parseval): without active constraints its solution is the unconstrained law's,
  dU_k = -mu_k G_k^-1 Y_k;
* subject to, at ``samples`` points along the lap, the thrust along the current thrust direction
  n within [thrust_min, thrust_max] and the force's rate across it along four directions 45 deg
  apart within +-rate_max |f| cos(22.5 deg) (an octagon inside the rate's circle), each shrunk
  by ``margin`` for the feedback. Where the lap already flies beyond a bound, the bound is its
  current value: the update may not push further into saturation, so dU = 0 is always feasible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse

from protocol.frames import GRAVITY

from .ilc import FourierILC


@dataclass(frozen=True)
class InputLimits:
    """What the learnt lap must leave the vehicle: mass-normalised thrust [m/s^2], tilt rate
    [rad/s], and the fraction of each kept free for the feedback."""

    thrust_min: float
    thrust_max: float
    rate_max: float
    margin: float = 0.05
    drag: float = 0.0  #: rotor drag k_r [1/s] the thrust overcomes along the path (the path's bounds only)
    samples: int = 200  #: constraint points along the lap

    def __post_init__(self) -> None:
        if not (0 <= self.thrust_min < self.thrust_max and self.rate_max > 0 and 0 <= self.margin < 0.5
                and self.samples >= 8):
            raise ValueError(f"input limits need 0 <= thrust_min < thrust_max, rate_max > 0, margin in "
                             f"[0, 0.5) and samples >= 8, got {self}")


@dataclass(frozen=True)
class ConstrainedStep:
    """What one constrained update predicted: the lap's peak thrust and tilt rate with the
    unconstrained law's correction and with the constrained one, and how many bounds bind."""

    unconstrained_thrust_max: float
    unconstrained_rate_max: float
    thrust_max: float
    rate_max: float
    active: int
    status: str
    #: the bounded acceleration (the command's or the path's; (n, 3) z-up) predicted with the
    #: constrained correction
    acceleration: np.ndarray | None = field(default=None, repr=False, compare=False)


def inputs_along(acc: np.ndarray, jerk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Thrust |f| [m/s^2] and tilt rate |f x f'| / |f|^2 [rad/s] of a path's accelerations and jerks
    (n, 3) z-up."""
    f = acc + np.array([0.0, 0.0, GRAVITY])
    norm = np.linalg.norm(f, axis=1)
    return norm, np.linalg.norm(np.cross(f, jerk), axis=1) / norm**2


def _perpendiculars(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (m, 3) across each unit vector of n (m, 3)."""
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    b1 = np.cross(n, helper)
    b1 /= np.linalg.norm(b1, axis=1, keepdims=True)
    return b1, np.cross(n, b1)


class ConstrainedLearning:
    """Builds and solves the update's QP for one learner (module docstring)."""

    def __init__(self, limits: InputLimits):
        import osqp  # an extra: only constrained learning needs it

        self.limits = limits
        self._osqp = osqp
        self.steps: list[ConstrainedStep] = []

    def update(self, ilc: FourierILC, Y: np.ndarray, reference: tuple[np.ndarray, np.ndarray, np.ndarray],
               phase: np.ndarray, command=None) -> np.ndarray:
        """The correction's change dU (N + 1, 3) for the error coefficients Y, given the
        reference's velocity, acceleration and jerk at speed (each (n, 3)) at the nominal phases
        ``phase`` (n,) [s] where the bounds are held.

        ``command``: the tracking law's :class:`service.control.position.TrackingGains`. Then the
        bounds hold the law's commanded acceleration (Paper IV Eq. (5)) rather than the path's:
        the command is what saturates, leading the path by the attitude loop's lag."""
        N, lim = ilc.order, self.limits
        mu = ilc.step_sizes(Y)
        omega = np.array([ilc.omega(k) for k in range(N + 1)])
        G = np.array([ilc.model.response(w) for w in omega])  # (N + 1, 3, 3)
        W = 2 * math.pi / ilc.period
        rotation = np.exp(1j * np.outer(phase, np.arange(N + 1) * W))  # (n, N + 1)

        def series(coefficients, derivative):
            return np.real(rotation @ (coefficients * ((1j * omega) ** derivative)[:, None]))

        ref_vel, ref_acc, ref_jerk = reference
        if command is None:  # the path: the reference plus the error, and the drag the thrust overcomes
            force = ref_acc + series(Y, 2) + lim.drag * (ref_vel + series(Y, 1))
            force_rate = ref_jerk + series(Y, 3) + lim.drag * (ref_acc + series(Y, 2))
            maps = [((1j * w) ** 2 + lim.drag * 1j * w) * G[k] for k, w in enumerate(omega)]
        else:  # Eq. (5): (set point - position) / tau^2 - 2 zeta / tau (velocity - feed-forward)
            stiffness = 1 / np.array([command.tau_xy, command.tau_xy, command.tau_z]) ** 2
            damping = 2 * np.array([command.zeta_xy, command.zeta_xy, command.zeta_z]) \
                / np.array([command.tau_xy, command.tau_xy, command.tau_z])
            U = ilc.coefficients
            force = stiffness * (series(U, 0) - series(Y, 0)) - damping * series(Y, 1)
            force_rate = stiffness * (series(U, 1) - series(Y, 1)) - damping * series(Y, 2)
            if command.feed_forward:
                force, force_rate = force + ref_acc, force_rate + ref_jerk
            else:
                force, force_rate = force - damping * ref_vel, force_rate - damping * ref_acc
            maps = [np.diag(stiffness) @ (np.eye(3) - G[k]) - 1j * w * np.diag(damping) @ G[k]
                    for k, w in enumerate(omega)]
        # variables z: Re dU_0 (3), then Re dU_k, Im dU_k (3 each) for k = 1..N
        n_z = 3 + 6 * N
        objective, target = [], []
        force_map = np.zeros((len(phase), 3, n_z))  #: the force and its rate as linear in z
        force_rate_map = np.zeros((len(phase), 3, n_z))
        for k in range(N + 1):
            cols = slice(0, 3) if k == 0 else slice(3 + 6 * (k - 1), 3 + 6 * k)
            weight = 1.0 if k == 0 else math.sqrt(0.5)
            rows = np.zeros((3 if k == 0 else 6, n_z))
            if k == 0:
                rows[:, cols] = G[0].real
                target.append(-weight * mu[0] * Y[0].real)
            else:
                rows[:, cols] = np.block([[G[k].real, -G[k].imag], [G[k].imag, G[k].real]])
                target.append(-weight * mu[k] * np.r_[Y[k].real, Y[k].imag])
            objective.append(weight * rows)
            for derivative, mapping in ((0, force_map), (1, force_rate_map)):
                H = ((1j * omega[k]) ** derivative) * rotation[:, k, None, None] * maps[k]  # (n, 3, 3)
                if k == 0:
                    mapping[:, :, cols] += H.real
                else:
                    mapping[:, :, cols] += np.concatenate([H.real, -H.imag], axis=2)
        M, b = np.vstack(objective), np.concatenate(target)
        f = force + np.array([0.0, 0.0, GRAVITY])
        thrust = np.linalg.norm(f, axis=1)
        n = f / thrust[:, None]
        b1, b2 = _perpendiculars(n)
        rate_room = lim.rate_max * (1 - lim.margin) * thrust * math.cos(math.pi / 8)
        rows, lower, upper = [], [], []
        rows.append(np.einsum("ni,nij->nj", n, force_map))
        lower.append(np.minimum(lim.thrust_min * (1 + lim.margin), thrust) - thrust)
        upper.append(np.maximum(lim.thrust_max * (1 - lim.margin), thrust) - thrust)
        for direction in (b1, b2, (b1 + b2) / math.sqrt(2), (b1 - b2) / math.sqrt(2)):
            now = np.einsum("ni,ni->n", direction, force_rate)
            rows.append(np.einsum("ni,nij->nj", direction, force_rate_map))
            lower.append(np.minimum(-rate_room, now) - now)
            upper.append(np.maximum(rate_room, now) - now)
        A, low, high = np.vstack(rows), np.concatenate(lower), np.concatenate(upper)
        unconstrained = np.linalg.lstsq(M, b, rcond=None)[0]
        z, status = self._solve(M, b, A, low, high, unconstrained)

        def peaks(z_):
            t_, r_ = inputs_along(force + force_map @ z_, force_rate + force_rate_map @ z_)
            return float(t_.max()), float(r_.max())

        value = A @ z
        active = int(np.sum((high - value < 1e-6) | (value - low < 1e-6)))
        self.steps.append(ConstrainedStep(*peaks(unconstrained), *peaks(z), active, status, force + force_map @ z))
        dU = np.zeros((N + 1, 3), dtype=complex)
        dU[0] = z[:3]
        for k in range(1, N + 1):
            block = z[3 + 6 * (k - 1):3 + 6 * k]
            dU[k] = block[:3] + 1j * block[3:]
        return dU

    def _solve(self, M, b, A, low, high, start, rounds: int = 4) -> tuple[np.ndarray, str]:
        """min |M z - b|^2 with low <= A z <= high. Most of the lap's bounds are far from binding:
        the QP holds those the unconstrained step uses more than half the room of, then adds any
        the solution breaks (an active set grown in a few rounds; each round is one OSQP solve,
        far cheaper than all the bounds at once). z = 0 when it does not solve: the update learns
        nothing rather than saturate."""
        room = np.where(A @ start >= 0, high, -low)
        held = np.abs(A @ start) > 0.5 * np.maximum(room, 1e-12)
        status = "unconstrained"
        z = start
        for _ in range(rounds):
            broken = (A @ z > high + 1e-6) | (A @ z < low - 1e-6)
            if not broken.any():
                return z, status
            held |= broken
            solver = self._osqp.OSQP()
            solver.setup(P=scipy.sparse.csc_matrix(2 * M.T @ M), q=-2 * M.T @ b,
                         A=scipy.sparse.csc_matrix(A[held]), l=low[held], u=high[held], verbose=False,
                         eps_abs=1e-6, eps_rel=1e-6, max_iter=4000, polishing=True)
            solved = solver.solve(raise_error=False)
            status = str(solved.info.status)
            if "solved" not in status or solved.x is None or not np.all(np.isfinite(solved.x)):
                return np.zeros_like(start), status
            z = solved.x
        broken = (A @ z > high + 1e-6) | (A @ z < low - 1e-6)
        return (z, status) if not broken.any() else (np.zeros_like(start), f"{status}, bounds still broken")
