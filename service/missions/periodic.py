"""Periodic references for learning (Paper IV Secs. 4.3-4.4): figure-eight, circle, two sinusoids.

A :class:`Periodic` reference gives exact position..jerk in the z-up world at any time, with
period ``period``. ``scaled(lam)`` runs it at speed factor lambda: T_lambda = T / lambda
(Eq. (33)), p_lambda(t) = p(lambda t), so derivative n scales by lambda^n.

Feasibility is judged as in Paper IV Eqs. (36)-(37): thrust a = ||p'' + g e3|| within
[a_min, a_max], and the body rates perpendicular to the thrust, ||f x f'|| / ||f||^2 (the exact
rate of the thrust direction, as in :mod:`service.planning.inputs`), within omega_max. With a
constant heading the per-axis rates are at most this norm, so the check is conservative.
"""

from __future__ import annotations

import math
from functools import cached_property, lru_cache
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize_scalar

from protocol.frames import GRAVITY as G


@dataclass(frozen=True)
class InputLimits:
    """Paper IV Sec. 4.3: a_max = 1.8 g, omega_max = 500 deg/s; a_min is not stated there."""

    a_min: float = 1.0
    a_max: float = 1.8 * G
    omega_max: float = math.radians(500.0)


def inputs_along(acc: np.ndarray, jerk: np.ndarray, g: float = G) -> tuple[np.ndarray, np.ndarray]:
    """Thrust (n,) and thrust-direction rate (n,) along a motion with accelerations/jerks (n, 3)."""
    f = acc + np.array([0.0, 0.0, g])
    norm = np.linalg.norm(f, axis=1)
    return norm, np.linalg.norm(np.cross(f, jerk), axis=1) / norm**2


@dataclass(frozen=True)
class Periodic:
    """A periodic reference made of pieces, each ``(duration, sample)`` where ``sample(tau)`` gives
    (pos, vel, acc, jerk) arrays (n, 3) at local times tau in [0, duration]."""

    name: str
    pieces: tuple
    center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    speed: float = 1.0  #: lambda

    @cached_property
    def nominal_period(self) -> float:
        return float(sum(d for d, _ in self.pieces))

    @cached_property
    def _starts(self) -> tuple[float, ...]:
        """Each piece's start in the nominal period, summed in the order :meth:`sample` tests them."""
        starts, start = [], 0.0
        for d, _ in self.pieces:
            starts.append(start)
            start += d
        return tuple(starts)

    def _piece_at(self, phase: float) -> int:
        """The piece a phase in [0, T) falls in: the last whose start it has reached."""
        for k in range(len(self.pieces) - 1, 0, -1):
            if phase >= self._starts[k]:
                return k
        return 0

    @property
    def period(self) -> float:
        """T / lambda (Eq. (33))."""
        return self.nominal_period / self.speed

    def scaled(self, speed: float) -> "Periodic":
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed factor must be > 0, got {speed}")
        return Periodic(self.name, self.pieces, self.center, speed)

    def at(self, center) -> "Periodic":
        return Periodic(self.name, self.pieces, np.asarray(center, dtype=float), self.speed)

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(pos, vel, acc, jerk), each (n, 3), z-up world, at times t (wrapped into the period)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        lam = self.speed
        phase = np.mod(t * lam, self.nominal_period)
        if t.size == 1:  # a tracker's tick: the one piece it is in, sampled alone
            k = self._piece_at(float(phase[0]))
            d, sample = self.pieces[k]
            out = [part * lam**power for power, part in enumerate(sample(np.minimum(phase - self._starts[k], d)))]
        else:
            out = [np.empty((t.size, 3)) for _ in range(4)]
            for k, ((d, sample), start) in enumerate(zip(self.pieces, self._starts)):
                last = k == len(self.pieces) - 1
                here = (phase >= start) & ((phase < start + d) | last)
                if np.any(here):
                    for arr, part, power in zip(out, sample(np.minimum(phase[here] - start, d)), range(4)):
                        arr[here] = part * lam**power
        out[0] = out[0] + self.center
        return tuple(out)

    def inputs(self, samples: int = 2000) -> tuple[np.ndarray, np.ndarray]:
        """Thrust and thrust-direction rate over one period."""
        _, _, acc, jerk = self.sample(np.linspace(0.0, self.period, samples, endpoint=False))
        return inputs_along(acc, jerk)

    def peak_speed(self, samples: int = 2000) -> float:
        _, vel, _, _ = self.sample(np.linspace(0.0, self.period, samples, endpoint=False))
        return float(np.linalg.norm(vel, axis=1).max())


# -- building blocks --------------------------------------------------------------------------


def _arc(center_xy, radius: float, angle0: float, turn: float, duration: float):
    """Constant-speed arc: angle = angle0 + turn * tau / duration (turn signed, radians)."""
    w = turn / duration
    cx, cy = center_xy

    def sample(tau):
        radial, tangent = np.zeros((tau.size, 3)), np.zeros((tau.size, 3))  # (c, s, 0), (-s, c, 0)
        th = angle0 + w * tau
        radial[:, 0] = tangent[:, 1] = np.cos(th)
        radial[:, 1] = np.sin(th)
        tangent[:, 0] = -radial[:, 1]
        return (radius * radial + (cx, cy, 0.0), radius * w * tangent, -radius * w**2 * radial,
                -radius * w**3 * tangent)

    return duration, sample


def _spline(start, end, duration: float):
    """7th-order polynomial per axis matching (p, v, a, j) at both ends; ``start``/``end`` are
    (4, 3) arrays of position..jerk."""
    T = duration
    # Rows: p, v, a, j at 0 and at T, for c0..c7 of p(t) = sum c_n t^n.
    A = np.zeros((8, 8))
    for d in range(4):
        A[d, d] = math.factorial(d)
        for n in range(d, 8):
            A[4 + d, n] = math.factorial(n) / math.factorial(n - d) * T ** (n - d)
    coeffs = np.linalg.solve(A, np.vstack([start, end]))  # (8, 3)
    # Row n - d of derivative d's coefficients: c_n n! / (n - d)!, the factor of tau^(n - d).
    derivatives = [coeffs[d:] * np.array([math.factorial(n) / math.factorial(n - d) for n in range(d, 8)])[:, None]
                   for d in range(4)]

    def sample(tau):
        powers = tau[:, None] ** np.arange(8.0)
        return tuple(powers[:, :8 - d] @ derivatives[d] for d in range(4))

    return duration, sample


def _state(piece, tau: float) -> np.ndarray:
    return np.vstack([part[0] for part in piece[1](np.array([tau]))])


def fastest_circle_time(radius: float, limits: InputLimits, turn: float = math.pi) -> float:
    """Fastest constant-speed arc: thrust sqrt(g^2 + (v^2/R)^2) <= a_max; the thrust direction
    turns at w sin(tilt) <= omega_max (w = v / R). Both fall with the duration; bisect."""
    def feasible(duration):
        w = turn / duration
        centripetal = radius * w * w
        thrust = math.hypot(G, centripetal)
        return thrust <= limits.a_max and w * centripetal / thrust <= limits.omega_max

    lo, hi = 1e-3, 100.0
    for _ in range(100):
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if feasible(mid) else (mid, hi)
    return hi


def _fastest_spline(start, end, limits: InputLimits, lo: float = 0.05, hi: float = 20.0) -> float:
    """Shortest duration, on a 1 ms grid refined by bisection, whose spline keeps the inputs in
    bounds everywhere; scanned upward first because feasibility need not be monotone."""
    def feasible(duration):
        _, sample = _spline(start, end, duration)
        tau = np.linspace(0.0, duration, 400)

        def extreme(values, fn):
            """The sampled extreme, refined by a bounded search between its neighbours."""
            k = int(np.argmax(values))
            lo, hi = tau[max(k - 1, 0)], tau[min(k + 1, len(tau) - 1)]
            best = minimize_scalar(lambda x: -fn(x), bounds=(lo, hi), method="bounded",
                                   options={"xatol": 1e-10})
            return max(values[k], -best.fun)

        def at(x):
            _, _, a, j = sample(np.array([x]))
            return inputs_along(a, j)

        _, _, acc, jerk = sample(tau)
        thrust, rate = inputs_along(acc, jerk)
        tol = 1 + 1e-9  # the arcs run at the thrust limit exactly; their ends are shared
        return (-extreme(-thrust, lambda x: -at(x)[0][0]) * tol >= limits.a_min
                and extreme(thrust, lambda x: at(x)[0][0]) <= limits.a_max * tol
                and extreme(rate, lambda x: at(x)[1][0]) <= limits.omega_max * tol)

    t = lo
    while t < hi and not feasible(t):
        t *= 1.02
    if t >= hi:
        raise ValueError("no feasible connecting spline: the limits are too tight")
    a, b = t / 1.02, t
    for _ in range(30):
        mid = (a + b) / 2
        a, b = (a, mid) if feasible(mid) else (mid, b)
    return b


# -- missions ---------------------------------------------------------------------------------


@lru_cache(maxsize=8)  # the design searches spline durations: about a second
def figure_eight(L: float = 4.0, radius: float = 0.75, limits: InputLimits | None = None) -> Periodic:
    """Paper IV Sec. 4.3: half-circles of radius R_s about (0, 0) and (L, 0), joined by two
    crossing 7th-order splines, each piece as fast as the input limits allow.

    Counter-clockwise about the first point (left half), spline from (0, -R) to (L, R),
    clockwise about the second (right half), spline from (L, -R) back to (0, R).
    """
    limits = limits or InputLimits()
    if not (L > 2 * radius > 0):
        raise ValueError(f"need L > 2 R_s > 0, got L={L}, R_s={radius}")
    tc = fastest_circle_time(radius, limits)
    left = _arc((0.0, 0.0), radius, math.pi / 2, math.pi, tc)  # (0, R) -> (0, -R) via (-R, 0)
    right = _arc((L, 0.0), radius, math.pi / 2, -math.pi, tc)  # (L, R) -> (L, -R) via (L + R, 0)
    ts1 = _fastest_spline(_state(left, tc), _state(right, 0.0), limits)
    ts2 = _fastest_spline(_state(right, tc), _state(left, 0.0), limits)
    pieces = (left, _spline(_state(left, tc), _state(right, 0.0), ts1),
              right, _spline(_state(right, tc), _state(left, 0.0), ts2))
    return Periodic("figure8", pieces)


def circle(radius: float = 1.5, period: float = 3.0) -> Periodic:
    """A horizontal circle about the origin, counter-clockwise, starting at (R, 0)."""
    if not (radius > 0 and period > 0):
        raise ValueError("circle radius and period must be > 0")
    return Periodic("circle", (_arc((0.0, 0.0), radius, 0.0, 2 * math.pi, period),))


def sinusoid(a1: float = 1.5, a2: float = 1.0, period: float = 5.0) -> Periodic:
    """Paper IV Eqs. (47)-(48): p1 = A1 sin(2 pi t / T), p2 = A2 sin(4 pi t / T)."""
    w = 2 * math.pi / period

    def sample(tau):
        out = []
        for d in range(4):
            part = np.zeros((tau.size, 3))
            part[:, 0] = a1 * w**d * np.sin(w * tau + d * math.pi / 2)
            part[:, 1] = a2 * (2 * w) ** d * np.sin(2 * w * tau + d * math.pi / 2)
            out.append(part)
        return tuple(out)

    return Periodic("sinusoid", ((period, sample),))


MISSIONS = {"figure8": figure_eight, "circle": circle, "sinusoid": sinusoid}
