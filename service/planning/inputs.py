"""Control inputs along a plan (Paper II, Sec. 7) and a rigorous feasibility verifier.

Inputs: with f = acc + (0, 0, g), the thrust is a = ||f|| (Eq. (9)) and the thrust direction
f_bar = f / ||f|| is the body z axis (Eq. (11)); Eq. (12) gives (wy, -wx, 0) = R^T f_bar_dot.
With wz = 0 the body frame is carried along by the world angular velocity f_bar x f_bar_dot (it has
no component along f_bar), which is integrated in small exact rotations (Eq. (7)). With a held
heading, the attitude is the one whose body x axis points along the heading projected orthogonal
to f_bar, and wz follows from its derivative.

Verifier: on every piece of the plan where all three jerks are constant, f(t) = f0 + j t is affine,
so ||f|| is convex: its minimum is at the projection of the origin onto the line (clipped to the
piece), its maximum at an end. The body-rate magnitude along the piece is exactly

    sqrt(wx^2 + wy^2) = ||f x f_dot|| / ||f||^2 = ||f0 x j|| / ||f(t)||^2

(f x j = f0 x j is constant), whose maximum is ||f0 x j|| / min ||f||^2. This is exact, and no
larger than the ||j|| / min ||f|| bound. The thrust rate d||f||/dt = f . j / ||f|| is the slope of
a convex function of t, so it rises along the piece and its extremes are at the ends. The verdict
uses only the plan's piecewise-constant jerk and its initial state, not how the plan was made.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from .jit import njit

from .axis import _sample
from .plan import Plan

_E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Verdict:
    """Result of :func:`verify`; ``reasons`` lists every violated condition."""

    feasible: bool
    thrust_min: float
    thrust_max: float
    max_body_rate: float
    max_thrust_rate: float  #: max |d thrust / dt| [m/s^3]
    end_position_error: float
    end_speed: float
    reasons: tuple[str, ...]


RTOL = 1e-9  #: relative slack on the input limits, for rounding
END_TOL = 1e-6  #: [m, m/s, m/s^2] how close to rest on the target a plan must end
#: :func:`violations`' bits
THRUST_LOW, THRUST_HIGH, BODY_RATE, THRUST_RATE, NOT_AT_REST = 1, 2, 4, 8, 16


def verify(plan: Plan, rtol: float = RTOL, end_tol: float = END_TOL) -> Verdict:
    """Check thrust in [a_min, a_max], body rate <= omega_xy_max and thrust rate <= thrust_rate_max
    on every piece, and rest at the end."""
    lim = plan.limits
    figures = _verify_pieces(*plan.pieces, lim.g)
    thrust_min, thrust_max, rate_max, thrust_rate, end_pos, end_speed, _ = figures
    failed = violations(figures, lim.a_min, lim.a_max, lim.omega_xy_max, lim.thrust_rate_max, rtol, end_tol)
    reasons = []
    if failed & THRUST_LOW:
        reasons.append(f"thrust {thrust_min:.6g} below a_min={lim.a_min}")
    if failed & THRUST_HIGH:
        reasons.append(f"thrust {thrust_max:.6g} above a_max={lim.a_max}")
    if failed & BODY_RATE:
        reasons.append(f"body rate {rate_max:.6g} above omega_xy_max={lim.omega_xy_max}")
    if failed & THRUST_RATE:
        reasons.append(f"thrust rate {thrust_rate:.6g} above thrust_rate_max={lim.thrust_rate_max}")
    if failed & NOT_AT_REST:
        reasons.append(f"does not end at rest on target (position error {end_pos:.3g} m, "
                       f"speed {end_speed:.3g} m/s)")
    return Verdict(not reasons, thrust_min, thrust_max, rate_max, thrust_rate, end_pos, end_speed,
                   tuple(reasons))


@njit(cache=True, nogil=True)
def violations(figures, a_min, a_max, omega_xy_max, thrust_rate_max, rtol, end_tol):
    """The limits :func:`_verify_pieces`' figures break, as bits (0: feasible); compiled, so
    that ``verified``'s search (:mod:`.generator`) judges its plans as :func:`verify` does."""
    thrust_min, thrust_max, rate_max, thrust_rate, end_pos, end_speed, end_acc = figures
    failed = 0
    if thrust_min < a_min * (1 - rtol):
        failed |= THRUST_LOW
    if thrust_max > a_max * (1 + rtol):
        failed |= THRUST_HIGH
    if rate_max > omega_xy_max * (1 + rtol):
        failed |= BODY_RATE
    if thrust_rate > thrust_rate_max * (1 + rtol):
        failed |= THRUST_RATE
    if end_pos > end_tol or end_speed > end_tol or end_acc > end_tol:
        failed |= NOT_AT_REST
    return failed


@njit(cache=True, nogil=True)
def _dot(u, v):
    """u . v of two 3-vectors, without BLAS (whose loading would cost the ahead-of-time
    planner 0.2 s of start-up: :mod:`.jit`)."""
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


@njit(cache=True, nogil=True)
def _verify_pieces(initial, durations, jerks, g):
    """The closed forms of the module docstring over every constant-jerk piece of the plan.

    The pieces are cut wherever any axis's jerk may change. All quantities are rotation-invariant
    about the vertical, so the planning frame serves. Returns (min thrust, max thrust, max body
    rate, max |thrust rate|, and the position error, speed and acceleration at the end).
    """
    ends = np.cumsum(durations, axis=1)
    cuts = np.unique(np.concatenate((np.zeros(1), ends.ravel())))
    n = cuts.size - 1
    starts, lengths = cuts[:-1], cuts[1:] - cuts[:-1]
    mids = starts + lengths / 2
    at_start = np.empty((4, n, 3))
    at_mid = np.empty((4, n, 3))
    for i in range(3):
        at_start[:, :, i] = _sample(initial[i, 0], initial[i, 1], initial[i, 2], durations[i], jerks[i], starts)
        at_mid[:, :, i] = _sample(initial[i, 0], initial[i, 1], initial[i, 2], durations[i], jerks[i], mids)
    f_lo, f_hi, rate_hi, thrust_rate_hi = np.inf, 0.0, 0.0, 0.0
    for k in range(n):
        if lengths[k] <= 0.0:
            continue
        f0 = at_start[2, k].copy()
        f0[2] += g
        j = at_mid[3, k]
        jj = _dot(j, j)
        tau = min(max(-_dot(f0, j) / jj, 0.0), lengths[k]) if jj > 0 else 0.0
        closest = f0 + j * tau
        f_min = np.sqrt(_dot(closest, closest))
        f_end = f0 + j * lengths[k]
        f_lo = min(f_lo, f_min)
        f_hi = max(f_hi, np.sqrt(_dot(f0, f0)), np.sqrt(_dot(f_end, f_end)))
        for f in (f0, f_end):
            norm = np.sqrt(_dot(f, f))
            thrust_rate_hi = max(thrust_rate_hi, abs(_dot(f, j)) / norm if norm > 0 else np.sqrt(jj))
        cross = np.array([f0[1] * j[2] - f0[2] * j[1], f0[2] * j[0] - f0[0] * j[2],
                          f0[0] * j[1] - f0[1] * j[0]])
        rate_hi = max(rate_hi, np.sqrt(_dot(cross, cross)) / f_min ** 2 if f_min > 0 else np.inf)
    end = np.empty((4, 1, 3))
    for i in range(3):
        end[:, :, i] = _sample(initial[i, 0], initial[i, 1], initial[i, 2], durations[i], jerks[i],
                               cuts[-1:])
    p, v, a = end[0, 0], end[1, 0], end[2, 0]
    return f_lo, f_hi, rate_hi, thrust_rate_hi, np.sqrt(_dot(p, p)), np.sqrt(_dot(v, v)), np.sqrt(_dot(a, a))


@dataclass(frozen=True)
class Inputs:
    """Inputs at sample times: thrust (n,) m/s^2, body rates FLU (n, 3) rad/s, attitude (n, 3, 3)."""

    t: np.ndarray
    thrust: np.ndarray
    rates: np.ndarray
    attitude: np.ndarray


def _thrust_direction(plan: Plan, t):
    _, _, acc, jerk = plan.sample(t)
    f = acc + plan.limits.g * _E3
    norm = np.linalg.norm(f, axis=1)
    fbar = f / norm[:, None]
    fbar_dot = (jerk - fbar * np.sum(fbar * jerk, axis=1)[:, None]) / norm[:, None]
    return norm, fbar, fbar_dot


def _rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector u to unit vector v (Rodrigues)."""
    axis = np.cross(u, v)
    s, c = np.linalg.norm(axis), float(u @ v)
    if s < 1e-15:
        return np.eye(3)
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def tilt_attitude(fbar: np.ndarray) -> np.ndarray:
    """Zero-yaw attitude with body z along ``fbar``: the smallest rotation from the vertical."""
    return _rotation_between(_E3, fbar / np.linalg.norm(fbar))


def heading_attitude(fbar: np.ndarray, heading: float) -> np.ndarray:
    """Attitude with body z along ``fbar`` and body x along the heading projected orthogonal to it."""
    x_c = np.array([np.cos(heading), np.sin(heading), 0.0])
    y_b = np.cross(fbar, x_c)
    y_b /= np.linalg.norm(y_b)
    return np.column_stack([np.cross(y_b, fbar), y_b, fbar])


def plan_inputs(plan: Plan, t, heading: float | None = None, attitude0: np.ndarray | None = None,
                step: float = 1e-3) -> Inputs:
    """Thrust, body rates and attitude at times ``t`` (sorted, >= 0).

    ``heading=None``: wz = 0, attitude integrated from ``attitude0`` (default: the zero-yaw tilt
    of the initial thrust direction). Otherwise the heading (radians, z-up world) is held.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    thrust, fbar, fbar_dot = _thrust_direction(plan, t)
    if heading is not None:
        R = np.array([heading_attitude(fb, heading) for fb in fbar])
        # wz from the derivative of the body x axis (central difference of the exact attitude).
        h = 1e-6
        _, fb_p, _ = _thrust_direction(plan, t + h)
        _, fb_m, _ = _thrust_direction(plan, np.maximum(t - h, 0.0))
        x_dot = np.array([(heading_attitude(p, heading)[:, 0] - heading_attitude(m, heading)[:, 0])
                          for p, m in zip(fb_p, fb_m)]) / (t + h - np.maximum(t - h, 0.0))[:, None]
        wx = -np.sum(R[:, :, 1] * fbar_dot, axis=1)
        wy = np.sum(R[:, :, 0] * fbar_dot, axis=1)
        wz = np.sum(x_dot * R[:, :, 1], axis=1)
        return Inputs(t, thrust, np.stack([wx, wy, wz], axis=1), R)
    # wz = 0: carry the attitude along the thrust direction in small exact rotations.
    _, fb0, _ = _thrust_direction(plan, [0.0])
    R = tilt_attitude(fb0[0]) if attitude0 is None else np.asarray(attitude0, dtype=float)
    fine = np.unique(np.concatenate([np.arange(0.0, t.max() + step, step), t]))
    _, fb_fine, _ = _thrust_direction(plan, fine)
    at_sample = np.searchsorted(fine, t)  # sorted: fills Rs in order as the integration passes
    Rs = np.empty((len(t), 3, 3))
    j = 0
    for k in range(len(fine)):
        if k > 0:
            R = _rotation_between(fb_fine[k - 1], fb_fine[k]) @ R
        while j < len(t) and at_sample[j] == k:
            Rs[j] = R
            j += 1
    omega_world = np.cross(fbar, fbar_dot)
    rates = np.einsum("nji,nj->ni", Rs, omega_world)
    return Inputs(t, thrust, rates, Rs)
