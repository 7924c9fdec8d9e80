"""Time-optimal rest-to-origin motion of one jerk-limited triple integrator (Paper II, Sec. 5.1-5.2).

The state is (w, w', w''), the input the jerk u with |u| <= J, and the acceleration stays between a
lower and an upper bound that may ramp linearly from their initial value to a steady value (the
time-varying bounds of Eqs. (36)-(39)). The minimum principle (Eqs. (50)-(59)) gives at most five
sections: bang, boundary arc, opposite bang, boundary arc, bang. Written for the case where the
first bang raises the acceleration (sign +1; the other sign is solved on the mirrored problem):

* ``rise``: jerk +J until the acceleration meets the upper bound, then ride it (sections 1-2), up to
  the switch time ``s``;
* ``fall``: jerk -J from ``s`` until the acceleration meets the lower bound, then ride it
  (sections 3-4), up to ``t4``;
* ``final``: jerk +J until the acceleration is zero, at ``tf`` (section 5).

``t4`` follows in closed form from the final velocity condition (the "natural velocity"
v - a^2 / (2J) is monotone along the fall), so the whole profile is a function of ``s`` alone; its final
position is monotone in ``s`` and its root is found by a bracketed Illinois iteration to
floating-point tolerance. Every problem of a batch is solved at once in numpy, which is what the
3-D generator's optimisation and the batch API use.

Preconditions (checked by :func:`solve`): J > 0, the steady bounds satisfy lower < 0 < upper, the
bounds never cross zero (lower(t) <= 0 <= upper(t)), a ramping upper bound falls no faster than J
and a ramping lower bound rises no faster than J, and the initial acceleration lies within the
initial bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from .jit import njit

#: Phase names of the seven constant-jerk pieces a profile is stored in.
PIECES = ("rise", "ride_upper_ramp", "ride_upper", "fall", "ride_lower_ramp", "ride_lower", "final")


@dataclass(frozen=True)
class AccelBound:
    """An acceleration bound that ramps linearly from ``start`` to ``steady`` over ``ramp_time``
    seconds and stays at ``steady`` afterwards (Paper II, Eq. (37)). ``ramp_time = 0`` is a
    constant bound, and ``start`` is then ignored."""

    start: float
    steady: float
    ramp_time: float = 0.0

    @staticmethod
    def constant(value: float) -> "AccelBound":
        return AccelBound(value, value, 0.0)

    def at(self, t):
        """The bound's value at time(s) ``t`` >= 0."""
        if self.ramp_time <= 0.0:
            return np.full_like(np.asarray(t, dtype=float), self.steady)
        frac = np.minimum(np.asarray(t, dtype=float) / self.ramp_time, 1.0)
        return self.start + (self.steady - self.start) * frac


@dataclass(frozen=True)
class AxisProblem:
    """From (p0, v0, a0) to rest at the origin under |jerk| <= ``jerk`` and ``lower`` <= acc <= ``upper``."""

    p0: float
    v0: float
    a0: float
    jerk: float
    lower: AccelBound
    upper: AccelBound


@dataclass(frozen=True)
class AxisProfile:
    """A solved axis: seven constant-jerk pieces (named in :data:`PIECES`) from the initial state.

    ``sign`` is the sign of the first bang; ``t1``..``t4``, ``tf`` are the section ends of
    Paper II Sec. 5.1 (t1 end of first bang, t2 end of first boundary arc, t3 end of the opposite
    bang, t4 end of the second boundary arc, tf end), absolute from the start.
    """

    p0: float
    v0: float
    a0: float
    sign: int
    durations: tuple[float, ...]
    jerks: tuple[float, ...]

    @property
    def tf(self) -> float:
        return float(sum(self.durations))

    @property
    def section_times(self) -> tuple[float, float, float, float, float]:
        """(t1, t2, t3, t4, tf) of Paper II Sec. 5.1."""
        ends = np.cumsum(self.durations)
        return (float(ends[0]), float(ends[2]), float(ends[3]), float(ends[5]), float(ends[6]))

    def switch_times(self) -> list[float]:
        """Absolute times where the jerk changes, excluding 0 and the end."""
        out: list[float] = []
        t, last = 0.0, None
        for d, j in zip(self.durations, self.jerks):
            if d <= 0.0:
                continue
            if last is not None and j != last:
                out.append(t)
            t += d
            last = j
        return out

    def segments(self) -> list[tuple[float, float]]:
        """(duration, jerk) of the pieces of nonzero duration, in order."""
        return [(d, j) for d, j in zip(self.durations, self.jerks) if d > 0.0]

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Exact (p, v, a, j) at time(s) ``t``; after ``tf`` the axis rests at the origin."""
        return sample_segments(self.p0, self.v0, self.a0, self.segments(), t)


def sample_segments(p0: float, v0: float, a0: float, segments, t):
    """Exact state of a piecewise-constant-jerk motion at times ``t`` (held at rest beyond its end)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    durations = np.array([d for d, _ in segments], dtype=float)
    jerks = np.array([j for _, j in segments], dtype=float)
    out = _sample(p0, v0, a0, durations, jerks, t.ravel())
    return tuple(row.reshape(t.shape) for row in out)


@njit(cache=True, nogil=True)
def _sample(p0, v0, a0, durations, jerks, t):
    out = np.empty((4, t.size))
    for i in range(t.size):
        start, ps, vs, as_, jk = 0.0, p0, v0, a0, 0.0
        tau = t[i]
        for k in range(durations.size):
            d = durations[k]
            if d <= 0.0:
                continue  # an empty piece (the profiles name all seven)
            if tau <= start + d:
                jk = jerks[k]
                tau -= start
                break
            ps, vs, as_ = _advance(ps, vs, as_, jerks[k], d)
            start += d
        else:
            tau, jk = 0.0, 0.0  # beyond the end: at rest where the motion ended
        out[0, i] = ps + vs * tau + as_ * tau * tau / 2 + jk * tau**3 / 6
        out[1, i] = vs + as_ * tau + jk * tau * tau / 2
        out[2, i] = as_ + jk * tau
        out[3, i] = jk
    return out


@njit(cache=True, nogil=True)
def _advance(p, v, a, j, d):
    """State after ``d`` seconds of constant jerk ``j`` (scalars or arrays)."""
    return (p + v * d + a * d * d / 2 + j * d**3 / 6, v + a * d + j * d * d / 2, a + j * d)


# ---------------------------------------------------------------------------------------------
# Batch solver. Every array below has shape (n,), one entry per problem.


@dataclass
class AxisBatch:
    """n axis problems as arrays (the vectorised form of :class:`AxisProblem`)."""

    p0: np.ndarray
    v0: np.ndarray
    a0: np.ndarray
    jerk: np.ndarray
    lo_start: np.ndarray
    lo_steady: np.ndarray
    lo_ramp: np.ndarray
    hi_start: np.ndarray
    hi_steady: np.ndarray
    hi_ramp: np.ndarray

    @staticmethod
    def of(problems: list[AxisProblem]) -> "AxisBatch":
        def col(f):
            return np.array([f(q) for q in problems], dtype=float)

        return AxisBatch(
            col(lambda q: q.p0), col(lambda q: q.v0), col(lambda q: q.a0), col(lambda q: q.jerk),
            col(lambda q: q.lower.start), col(lambda q: q.lower.steady),
            col(lambda q: q.lower.ramp_time), col(lambda q: q.upper.start),
            col(lambda q: q.upper.steady), col(lambda q: q.upper.ramp_time),
        )



@dataclass
class BatchSolution:
    """Solutions of an :class:`AxisBatch`: ``sign`` (n,), ``durations`` and ``jerks`` (n, 7)."""

    sign: np.ndarray
    durations: np.ndarray
    jerks: np.ndarray

    @property
    def tf(self) -> np.ndarray:
        return self.durations.sum(axis=1)

    def profile(self, batch: AxisBatch, i: int) -> AxisProfile:
        return AxisProfile(float(batch.p0[i]), float(batch.v0[i]), float(batch.a0[i]),
                           int(self.sign[i]), tuple(map(float, self.durations[i])),
                           tuple(map(float, self.jerks[i])))


_JIT = dict(cache=True, nogil=True, error_model="numpy")


@njit(**_JIT)
def _ramp_slope(start, steady, ramp):
    return (steady - start) / ramp if ramp > 0.0 else 0.0


@njit(**_JIT)
def _profile_for_switch(p0, v0, a0, J, lo0, loB, Tl, hi0, hiB, Th, s, dur, jerk):
    """Fill the sign-+1 profile that switches from rising to falling at time ``s``.

    Writes the seven piece durations and jerks into ``dur`` and ``jerk`` and returns
    (final position, valid); ``valid`` is False while the natural velocity at ``s`` is negative
    (a fall from there cannot stop the axis).
    """
    # Sections 1-2: jerk +J until the upper bound is met, then ride it (ramp, then steady).
    c = _ramp_slope(hi0, hiB, Th)
    t_touch = max((hiB - a0) / J, 0.0)
    if Th > 0.0 and J > c:
        on_ramp = (hi0 - a0) / (J - c)
        if 0.0 <= on_ramp <= Th:
            t_touch = on_ramp
    dur[0] = min(t_touch, s)
    dur[1] = max(min(Th, s) - t_touch, 0.0)
    dur[2] = max(s - max(t_touch, Th), 0.0)
    jerk[0], jerk[1], jerk[2] = J, c, 0.0
    p, v, a = p0, v0, a0
    for k in range(3):
        p, v, a = _advance(p, v, a, jerk[k], dur[k])
    valid = v + a * abs(a) / (2.0 * J) >= 0.0

    # Sections 3-4: jerk -J until the lower bound is met, then ride it (ramp, then steady).
    cl = _ramp_slope(lo0, loB, Tl)
    touch = max(s + (a - loB) / J, s)
    if s < Tl:
        if J + cl > 0.0:
            on_ramp = s + (a - (lo0 + cl * s)) / (J + cl)
            if on_ramp <= Tl:
                touch = on_ramp
    fall_d = touch - s
    ramp_d = max(Tl - touch, 0.0)
    # t4: where v - a^2/(2J) reaches zero; it decreases monotonically along the fall.
    tau = (a + np.sqrt(max(a * a / 2.0 + J * v, 0.0))) / J
    take_fall, take_ramp, take_steady = min(tau, fall_d), 0.0, 0.0
    p, v, a = _advance(p, v, a, -J, take_fall)
    if tau > fall_d:
        C = v - a * a / (2.0 * J)
        B = a * (1.0 - cl / J)
        A = 0.5 * cl * (1.0 - cl / J)
        if C + B * ramp_d + A * ramp_d * ramp_d <= 0.0:
            take_ramp = _decreasing_quadratic_root(C, B, A, ramp_d)
        else:
            take_ramp = ramp_d
        p, v, a = _advance(p, v, a, cl, take_ramp)
        if take_ramp >= ramp_d:
            C = v - a * a / (2.0 * J)
            take_steady = max(-C / a, 0.0) if a < 0.0 else 0.0
            p, v, a = _advance(p, v, a, 0.0, take_steady)
    dur[3], dur[4], dur[5] = take_fall, take_ramp, take_steady
    jerk[3], jerk[4], jerk[5] = -J, cl, 0.0
    # Section 5: jerk +J until the acceleration is zero.
    dur[6] = max(-a, 0.0) / J
    jerk[6] = J
    p, v, a = _advance(p, v, a, J, dur[6])
    return p, valid


@njit(**_JIT)
def _decreasing_quadratic_root(C, B, A, width):
    """Root in [0, width] of C + B tau + A tau^2, which decreases there from C >= 0 to <= 0."""
    disc = np.sqrt(max(B * B - 4.0 * A * C, 0.0))
    q = -0.5 * (B - disc)  # B <= 0 on a decreasing piece: the stable form of the roots
    r = C / q if q != 0.0 else 0.0
    if not (0.0 <= r <= width) and A != 0.0:
        r = q / A
    return min(max(r, 0.0), width)


@njit(**_JIT)
def _solve_one(p0, v0, a0, J, lo0, loB, Tl, hi0, hiB, Th, rtol, dur, jerk):
    """Solve one problem into ``dur``/``jerk``; returns the sign of the first bang."""
    # The braking profile (switch at s = 0 on the side whose natural velocity is >= 0) ends on
    # the side of the origin that tells which way the first bang must push.
    pf_plus, ok_plus = _profile_for_switch(p0, v0, a0, J, lo0, loB, Tl, hi0, hiB, Th, 0.0, dur, jerk)
    if ok_plus:
        brake_end = pf_plus
    else:
        brake_end = -_profile_for_switch(-p0, -v0, -a0, J, -hi0, -hiB, Th, -lo0, -loB, Tl,
                                         0.0, dur, jerk)[0]
    sign = 1.0 if brake_end <= 0.0 else -1.0
    if sign < 0.0:
        p0, v0, a0 = -p0, -v0, -a0
        lo0, loB, Tl, hi0, hiB, Th = -hi0, -hiB, Th, -lo0, -loB, Tl
    scale = max(abs(p0), abs(v0), abs(a0), 1.0)
    tol = rtol * scale
    # Bracket the switch time s: g(s) = final position (or -inf where invalid) is monotone in s.
    lo, g_lo = 0.0, -np.inf
    g0, ok0 = _profile_for_switch(p0, v0, a0, J, lo0, loB, Tl, hi0, hiB, Th, 0.0, dur, jerk)
    if ok0:
        g_lo = g0
    if g_lo > -tol:
        hi = 0.0
    else:
        hi = max(abs(v0) / hiB, np.sqrt(abs(p0) / J), abs(a0) / J, 1e-3)
        g_hi = -np.inf
        for _ in range(200):
            g, ok = _profile_for_switch(p0, v0, a0, J, lo0, loB, Tl, hi0, hiB, Th, hi, dur, jerk)
            g_hi = g if ok else -np.inf
            if g_hi > 0.0:
                break
            lo, g_lo = hi, g_hi
            hi *= 2.0
        # Illinois (modified regula falsi) on the monotone g; bisection while g_lo is -inf.
        side = 0
        for _ in range(200):
            if hi - lo <= rtol * max(hi, 1.0) or min(-g_lo, g_hi) <= tol:
                break
            if np.isfinite(g_lo):
                s = hi - g_hi * (hi - lo) / (g_hi - g_lo)
                if not (lo < s < hi):
                    s = 0.5 * (lo + hi)
            else:
                s = 0.5 * (lo + hi)
            g, ok = _profile_for_switch(p0, v0, a0, J, lo0, loB, Tl, hi0, hiB, Th, s, dur, jerk)
            g = g if ok else -np.inf
            if g > 0.0:
                hi, g_hi = s, g
                if side == 1 and np.isfinite(g_lo):
                    g_lo *= 0.5
                side = 1
            else:
                lo, g_lo = s, g
                if side == -1:
                    g_hi *= 0.5
                side = -1
        if not np.isfinite(g_lo) or g_hi <= -g_lo:
            lo = hi
    _profile_for_switch(p0, v0, a0, J, lo0, loB, Tl, hi0, hiB, Th, lo, dur, jerk)
    for k in range(7):
        jerk[k] *= sign
    return sign


@njit(**_JIT)
def _solve_arrays(p0, v0, a0, J, lo0, loB, Tl, hi0, hiB, Th, rtol):
    n = p0.shape[0]
    sign = np.empty(n)
    dur = np.empty((n, 7))
    jerk = np.empty((n, 7))
    for i in range(n):
        sign[i] = _solve_one(p0[i], v0[i], a0[i], J[i], lo0[i], loB[i], Tl[i], hi0[i], hiB[i],
                             Th[i], rtol, dur[i], jerk[i])
    return sign, dur, jerk


def solve_batch(b: AxisBatch, rtol: float = 1e-14) -> BatchSolution:
    """Solve every problem of ``b`` (unvalidated; see :func:`validate`)."""
    sign, dur, jerk = _solve_arrays(b.p0, b.v0, b.a0, b.jerk, b.lo_start, b.lo_steady, b.lo_ramp,
                                    b.hi_start, b.hi_steady, b.hi_ramp, rtol)
    return BatchSolution(sign.astype(int), dur, jerk)


def validate(problem: AxisProblem) -> None:
    """Raise ValueError naming the first violated precondition of :func:`solve`."""
    q = problem
    for name in ("p0", "v0", "a0", "jerk"):
        if not math.isfinite(getattr(q, name)):
            raise ValueError(f"{name} must be finite, got {getattr(q, name)}")
    for side in ("lower", "upper"):
        bound: AccelBound = getattr(q, side)
        if not all(map(math.isfinite, (bound.start, bound.steady, bound.ramp_time))) or bound.ramp_time < 0:
            raise ValueError(f"{side} acceleration bound must be finite with ramp_time >= 0: {bound}")
    if q.jerk <= 0:
        raise ValueError(f"jerk bound must be > 0, got {q.jerk}")
    if not q.lower.steady < 0 < q.upper.steady:
        raise ValueError(f"steady acceleration bounds must satisfy lower < 0 < upper, got "
                         f"{q.lower.steady} and {q.upper.steady}")
    lo0 = q.lower.start if q.lower.ramp_time > 0 else q.lower.steady
    hi0 = q.upper.start if q.upper.ramp_time > 0 else q.upper.steady
    if lo0 > 0 or hi0 < 0:
        raise ValueError(f"acceleration bounds must contain zero at all times, got [{lo0}, {hi0}] at t=0")
    if not lo0 - 1e-12 <= q.a0 <= hi0 + 1e-12:
        raise ValueError(f"initial acceleration a0={q.a0} outside the initial bounds [{lo0}, {hi0}]")
    if q.upper.ramp_time > 0 and (q.upper.steady - q.upper.start) / q.upper.ramp_time < -q.jerk * (1 + 1e-12):
        raise ValueError("upper acceleration bound falls faster than the jerk bound")
    if q.lower.ramp_time > 0 and (q.lower.steady - q.lower.start) / q.lower.ramp_time > q.jerk * (1 + 1e-12):
        raise ValueError("lower acceleration bound rises faster than the jerk bound")


def solve(problem: AxisProblem, rtol: float = 1e-14) -> AxisProfile:
    """Time-optimal profile of one axis problem (validated): one compiled call."""
    validate(problem)
    q, lo, hi = problem, problem.lower, problem.upper
    dur, jerk = np.empty(7), np.empty(7)
    sign = _solve_one(float(q.p0), float(q.v0), float(q.a0), float(q.jerk), float(lo.start),
                      float(lo.steady), float(lo.ramp_time), float(hi.start), float(hi.steady),
                      float(hi.ramp_time), rtol, dur, jerk)
    return AxisProfile(float(q.p0), float(q.v0), float(q.a0), int(sign), tuple(dur.tolist()),
                       tuple(jerk.tolist()))
