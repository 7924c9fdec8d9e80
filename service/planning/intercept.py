"""Interception maneuvers (thesis Paper III): pass a point q̂ at a time t̂, then come to rest as
soon as possible, on the decoupled axes of Paper II.

One axis (Paper III Sec. 4): the maneuver that minimises the time to rest after passing q̂ at t̂
has the structure of a time-optimal to-rest maneuver, and it *is* the time-optimal maneuver to
its own rest point, so long as t̂ comes after the end of its first boundary arc, t2 (Sec. 4.3).
In the to-rest family of :mod:`.axis` a profile is fixed by the sign of its first bang and its
switch time s, which is t2. So the search is one-dimensional (Sec. 5.1): over s in [0, t̂], for
the profile whose position at t̂ is q̂ (both signs tried; the one that rests sooner is kept).
Three cases, named as :class:`Case`:

- ``WAIT``: the time-optimal maneuver to rest *at* q̂ ends by t̂; fly it and wait there;
- ``PASS``: a to-rest profile with t2 <= t̂ passes q̂ at t̂;
- ``UNREACHABLE``: q̂ is outside the reachable set at t̂ (Sec. 4.4). That set is an interval,
  bounded by the two extreme motions: full jerk until the acceleration bound, then the bound,
  up to t̂ (:func:`reachable_interval`, exact).

Three axes (Sec. 5.3): each axis gets the acceleration bounds of Paper II's decoupling,
Eqs. (32)-(34), from (alpha_x, alpha_z, zdd_min), and the jerk bound that follows from zdd_min.
Paper III leaves the choice of the effort distribution open; here it minimises the time to rest
after the interception (the latest axis), over the three parameters (a grid, refined coarse to
fine around its best point: :class:`InterceptSettings`), subject to every
axis intercepting and staying within the space limits (Sec. 5.2: the extremes of a
piecewise-cubic position are at its velocity's zeros). Paper III's c_z and c_x are
c_z = (g + alpha_z (a_max - g)) / a_max and c_x = alpha_x.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from .jit import njit

from .axis import AccelBound, _advance, _profile_for_switch, _solve_one
from .decoupling import (DecouplingParams, JerkBound, VehicleLimits, axis_bound_table, check_initial_state,
                         jerk_limit)
from .generator import _to_frame
from .plan import Plan, sample_world

_JIT = dict(cache=True, nogil=True, error_model="numpy")
SCAN = 24  #: switch times scanned over [0, t̂] for a bracket before the root is refined
RTOL = 1e-12
#: the warm start's searches around the last effort distribution, nearest first: (half-width in
#: finest cells, grid points per parameter)
WARM_RINGS = ((1, 3), (4, 5))


class Case(IntEnum):
    UNREACHABLE = 0
    WAIT = 1
    PASS = 2


# -- one axis ---------------------------------------------------------------------------------

@njit(**_JIT)
def _position_at(p0, v0, a0, dur, jerk, t):
    p, v, a, start = p0, v0, a0, 0.0
    for k in range(7):
        d = dur[k]
        if t <= start + d:
            return _advance(p, v, a, jerk[k], t - start)[0]
        p, v, a = _advance(p, v, a, jerk[k], d)
        start += d
    return p


@njit(**_JIT)
def _intercept_axis(p0, v0, a0, J, lo0, loB, Tl, hi0, hiB, Th, t_hat, q_hat, dur, jerk):
    """The interception of one axis into ``dur``/``jerk`` (absolute positions; the profile
    starts at p0). Returns (case, time to rest, rest position)."""
    # WAIT: the time-optimal maneuver to rest at q̂.
    _solve_one(p0 - q_hat, v0, a0, J, lo0, loB, Tl, hi0, hiB, Th, RTOL, dur, jerk)
    tf = 0.0
    for k in range(7):
        tf += dur[k]
    if tf <= t_hat:
        return 1, tf, q_hat
    best_tf, best_sign, best_s = np.inf, 0.0, 0.0
    trial_d, trial_j = np.empty(7), np.empty(7)
    scale = max(abs(p0), abs(q_hat), abs(v0) * t_hat, 1.0)
    for sign in (1.0, -1.0):
        if sign > 0.0:
            sp, sv, sa, sq = p0, v0, a0, q_hat
            l0, lB, lT, h0, hB, hT = lo0, loB, Tl, hi0, hiB, Th
        else:
            sp, sv, sa, sq = -p0, -v0, -a0, -q_hat
            l0, lB, lT, h0, hB, hT = -hi0, -hiB, Th, -lo0, -loB, Tl
        # g(s) = position at t̂ - q̂ over the switch times s in [0, t̂], where the profile is valid
        # (it can stop: valid from some s on, since rising longer only adds natural velocity).
        prev_s, prev_g, prev_ok = 0.0, 0.0, False
        for i in range(SCAN + 1):
            s = t_hat * i / SCAN
            _, ok = _profile_for_switch(sp, sv, sa, J, l0, lB, lT, h0, hB, hT, s, trial_d, trial_j)
            g = _position_at(sp, sv, sa, trial_d, trial_j, t_hat) - sq
            if ok and not prev_ok and i > 0:
                # Validity begins inside (prev_s, s]: bracket from where it begins.
                a_s, b_s = prev_s, s
                for _ in range(60):
                    mid = 0.5 * (a_s + b_s)
                    _, mid_ok = _profile_for_switch(sp, sv, sa, J, l0, lB, lT, h0, hB, hT, mid, trial_d, trial_j)
                    if mid_ok:
                        b_s = mid
                    else:
                        a_s = mid
                _profile_for_switch(sp, sv, sa, J, l0, lB, lT, h0, hB, hT, b_s, trial_d, trial_j)
                prev_s, prev_ok = b_s, True
                prev_g = _position_at(sp, sv, sa, trial_d, trial_j, t_hat) - sq
            if abs(g) <= RTOL * scale and ok:
                prev_g = -g if g != 0.0 else -1.0  # a root on the scan point itself
            if ok and prev_ok and (g == 0.0 or (g > 0.0) != (prev_g > 0.0)):
                lo, hi, g_lo = prev_s, s, prev_g
                for _ in range(100):  # bisection: g is continuous, the bracket tight in ~50
                    mid = 0.5 * (lo + hi)
                    _profile_for_switch(sp, sv, sa, J, l0, lB, lT, h0, hB, hT, mid, trial_d, trial_j)
                    g_mid = _position_at(sp, sv, sa, trial_d, trial_j, t_hat) - sq
                    if (g_mid > 0.0) == (g_lo > 0.0):
                        lo, g_lo = mid, g_mid
                    else:
                        hi = mid
                    if hi - lo <= 1e-15 * max(t_hat, 1.0) or abs(g_mid) <= RTOL * scale:
                        break
                _profile_for_switch(sp, sv, sa, J, l0, lB, lT, h0, hB, hT, 0.5 * (lo + hi), trial_d, trial_j)
                total = 0.0
                for k in range(7):
                    total += trial_d[k]
                if total >= t_hat and total < best_tf:
                    best_tf, best_sign, best_s = total, sign, 0.5 * (lo + hi)
            prev_s, prev_g, prev_ok = s, g, ok
    if best_sign == 0.0:
        return 0, np.inf, np.nan
    if best_sign > 0.0:
        rest, _ = _profile_for_switch(p0, v0, a0, J, lo0, loB, Tl, hi0, hiB, Th, best_s, dur, jerk)
    else:
        rest, _ = _profile_for_switch(-p0, -v0, -a0, J, -hi0, -hiB, Th, -lo0, -loB, Tl, best_s, dur, jerk)
        rest = -rest
        for k in range(7):
            jerk[k] = -jerk[k]
    return 2, best_tf, rest


@njit(**_JIT)
def _within(p0, v0, a0, dur, jerk, low, high):
    """Whether the motion stays in [low, high]: its extremes are at the ends of its pieces and
    at the zeros of its velocity (Paper III Sec. 5.2)."""
    p, v, a = p0, v0, a0
    if p < low or p > high:
        return False
    for k in range(7):
        d, j = dur[k], jerk[k]
        if d <= 0.0:
            continue
        # v(t) = v + a t + j t^2 / 2: its zeros inside (0, d)
        if j != 0.0:
            disc = a * a - 2.0 * j * v
            if disc >= 0.0:
                root = math.sqrt(disc)
                for t in ((-a + root) / j, (-a - root) / j):
                    if 0.0 < t < d:
                        q = _advance(p, v, a, j, t)[0]
                        if q < low or q > high:
                            return False
        elif a != 0.0:
            t = -v / a
            if 0.0 < t < d:
                q = _advance(p, v, a, 0.0, t)[0]
                if q < low or q > high:
                    return False
        p, v, a = _advance(p, v, a, j, d)
        if p < low or p > high:
            return False
    return True


@dataclass(frozen=True)
class AxisInterception:
    case: Case
    time_to_rest: float  #: t_f [s]; inf when unreachable
    rest: float  #: the position it comes to rest at
    durations: tuple[float, ...]
    jerks: tuple[float, ...]


def intercept_axis(p0: float, v0: float, a0: float, jerk: float, lower, upper, t_hat: float,
                   q_hat: float) -> AxisInterception:
    """One axis (module docstring); ``lower``/``upper`` are :class:`.axis.AccelBound`."""
    dur, jrk = np.zeros(7), np.zeros(7)
    case, tf, rest = _intercept_axis(p0, v0, a0, jerk, lower.start, lower.steady, lower.ramp_time,
                                     upper.start, upper.steady, upper.ramp_time, t_hat, q_hat, dur, jrk)
    return AxisInterception(Case(case), float(tf), float(rest), tuple(dur.tolist()), tuple(jrk.tolist()))


def reachable_interval(p0: float, v0: float, a0: float, jerk: float, lower, upper,
                       t_hat: float) -> tuple[float, float]:
    """The exact reachable positions at t̂ (Paper III Sec. 4.4): the ends of the motions that
    drive the acceleration at full jerk onto its bound and ride it until t̂, which are the first
    two sections of the to-rest profiles (either sign) switching at t̂."""
    dur, jrk = np.empty(7), np.empty(7)
    _profile_for_switch(p0, v0, a0, jerk, lower.start, lower.steady, lower.ramp_time,
                        upper.start, upper.steady, upper.ramp_time, t_hat, dur, jrk)
    high = _position_at(p0, v0, a0, dur, jrk, t_hat)
    _profile_for_switch(-p0, -v0, -a0, jerk, -upper.start, -upper.steady, upper.ramp_time,
                        -lower.start, -lower.steady, lower.ramp_time, t_hat, dur, jrk)
    low = -_position_at(-p0, -v0, -a0, dur, jrk, t_hat)
    return float(low), float(high)


# -- three axes -------------------------------------------------------------------------------

@njit(**_JIT)
def _search(a_max, g, omega, jerk_divisor, jerk_cap, zdd_grid, alpha_z_grid, alpha_x_grid, rel, vel, acc,
            t_hat, q_hat, low, high, out_params, out_tf):
    """The grid search of the module docstring; fills the best (alpha_x, alpha_z, zdd_min) and its
    time to rest (inf when no grid point intercepts). ``rel``, ``q_hat``, ``low`` and ``high``
    are in the planning frame, about a common origin; ``jerk_cap`` is the thrust rate's bound on
    the per-axis jerk (:func:`.decoupling.jerk_limit`)."""
    table, jerks = np.empty((3, 6)), np.empty(3)
    dur, jrk = np.empty(7), np.empty(7)
    best = np.inf
    z_row = np.full(6, np.nan)  #: the vertical bounds of the last z solve: alpha_x rarely moves them
    z_tf = np.inf  #: its time to rest, inf when it does not intercept within the limits
    for zdd_min in zdd_grid:
        J = min((zdd_min + g) * omega / jerk_divisor, jerk_cap)
        jerks[:] = J
        z_row[:] = np.nan
        for alpha_z in alpha_z_grid:
            for alpha_x in alpha_x_grid:
                if axis_bound_table(a_max, g, alpha_x, alpha_z, zdd_min, acc, jerks, table) != 0:
                    continue
                if not np.array_equal(table[2], z_row):
                    z_row[:] = table[2]
                    case, z_tf, _ = _intercept_axis(rel[2], vel[2], acc[2], J, table[2, 0], table[2, 1],
                                                    table[2, 2], table[2, 3], table[2, 4], table[2, 5], t_hat,
                                                    q_hat[2], dur, jrk)
                    if case == 0 or not _within(rel[2], vel[2], acc[2], dur, jrk, low[2], high[2]):
                        z_tf = np.inf
                if z_tf >= best:
                    continue
                worst = z_tf
                for i in (0, 1):
                    case, tf, _ = _intercept_axis(rel[i], vel[i], acc[i], J, table[i, 0], table[i, 1], table[i, 2],
                                                  table[i, 3], table[i, 4], table[i, 5], t_hat, q_hat[i], dur, jrk)
                    if case == 0 or tf >= best or not _within(rel[i], vel[i], acc[i], dur, jrk, low[i], high[i]):
                        worst = np.inf
                        break
                    worst = max(worst, tf)
                if worst < best:
                    best = worst
                    out_params[0], out_params[1], out_params[2] = alpha_x, alpha_z, zdd_min
    out_tf[0] = best


@dataclass(frozen=True)
class SpaceLimits:
    """An axis-aligned box (z-up world) the whole maneuver must stay in."""

    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True)
class Interception:
    """A 3-D interception: a Paper II :class:`.plan.Plan` (to rest at its ``target``, the rest
    point) that passes ``q_hat`` at ``t_hat``."""

    plan: Plan
    q_hat: np.ndarray  #: z-up world
    t_hat: float
    cases: tuple[Case, Case, Case]  #: per planning-frame axis
    intercept_error: float  #: |position at t̂ - q̂| [m], from the plan's own samples
    c_x: float
    c_z: float
    compute_s: float

    @property
    def time_to_rest(self) -> float:
        return self.plan.duration


class InterceptionError(ValueError):
    """No interception: the message says why (the point beyond the reachable set, the time)."""


@dataclass(frozen=True)
class InterceptSettings:
    """The search over (alpha_x, alpha_z, zdd_min): a grid of ``steps`` cell centres per
    parameter, then ``levels - 1`` times again within one cell of the best point (coarse to
    fine); where the first grid finds nothing, a ``fallback_steps`` grid decides."""

    steps: int = 6
    levels: int = 3
    fallback_steps: int = 12
    jerk_bound: JerkBound = JerkBound.TIGHT
    #: [rad] of the decoupling frame about the vertical; None: the world's and the one along the
    #: horizontal way to q̂ are both searched (the world's only, with space limits)
    frame_yaw: float | None = None


def plan_interception(limits: VehicleLimits, pos, vel, acc, q_hat, t_hat: float,
                      space: SpaceLimits | None = None,
                      settings: InterceptSettings = InterceptSettings(),
                      warm_start: Interception | None = None, warm_only: bool = False) -> Interception:
    """Pass ``q_hat`` (z-up world) at ``t_hat`` seconds from now, starting from ``pos``, ``vel``,
    ``acc`` (z-up world), within ``space``; the interception with the shortest time to rest
    over the effort distributions searched (module docstring). Raises
    :class:`InterceptionError` when there is none, saying why.

    ``warm_start``, the last tick's interception of a slowly changing problem (a replanning
    loop): its frame, and a 3 x 3 x 3 grid one finest cell around its effort distribution, are
    searched first, 27 evaluations instead of hundreds, then a 5 x 5 x 5 grid four cells around
    it (:data:`WARM_RINGS`); the full search runs only when these find nothing, unless
    ``warm_only`` (a cheap try among several: InterceptionError instead). So the optimum is
    tracked from tick to tick, not searched for again."""
    started = time.perf_counter()
    pos, vel, acc, q_hat = (np.asarray(v, dtype=float) for v in (pos, vel, acc, q_hat))
    for name, v in (("position", pos), ("velocity", vel), ("acceleration", acc), ("q_hat", q_hat)):
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise InterceptionError(f"{name} must be 3 finite numbers, got {v}")
    if not (math.isfinite(t_hat) and t_hat > 0):
        raise InterceptionError(f"the interception time must be in the future, got t̂ = {t_hat} s")
    if space is not None and not (np.all(space.lower <= q_hat) and np.all(q_hat <= space.upper)):
        raise InterceptionError(f"q̂ {q_hat.round(3).tolist()} is outside the space limits "
                                f"{space.lower.tolist()}..{space.upper.tolist()}")
    check_initial_state(limits, acc)
    origin = pos
    if space is None:
        low, high = np.full(3, -np.inf), np.full(3, np.inf)
    else:
        low, high = space.lower - origin, space.upper - origin
    if settings.frame_yaw is not None:
        yaws = [settings.frame_yaw]
    elif space is not None:
        yaws = [0.0]  # the box's faces are the world's: its per-axis check needs that frame
    else:  # the world's frame, and the one along the horizontal way to q̂
        d = q_hat - origin
        yaws = [0.0] if math.hypot(d[0], d[1]) < 1e-9 else [0.0, math.atan2(d[1], d[0])]
    if space is not None and any(y != 0.0 for y in yaws):
        raise InterceptionError("space limits need the decoupling frame aligned with the world (yaw 0)")
    found, reasons = None, []
    if warm_start is not None:
        found = _near(limits, settings, warm_start, origin, vel, acc, q_hat, t_hat, space, low, high)
        if found is None and warm_only:
            raise InterceptionError(f"no effort distribution near the last one intercepts q̂ at t̂ = {t_hat:.3f} s")
        yaws = [] if found is not None else yaws
    for yaw in yaws:
        try:
            candidate = _in_frame(limits, settings, yaw, origin, vel, acc, q_hat, t_hat, space, low, high)
        except InterceptionError as exc:
            reasons.append(str(exc))
            continue
        if found is None or candidate[1] < found[1]:
            found = candidate
    if found is None:
        raise InterceptionError(reasons[0])
    yaw, _, params, (jerk, table, durations, jerks, rests, cases), rel, v, a = found
    alpha_x, alpha_z, zdd_min = params
    target_frame = rests
    c, s = math.cos(yaw), math.sin(yaw)
    target = origin + np.array([c * target_frame[0] - s * target_frame[1],
                                s * target_frame[0] + c * target_frame[1], target_frame[2]])
    initial = np.column_stack([rel - target_frame, v, a])
    plan = Plan(target, yaw, initial, durations, jerks, table, np.full(3, jerk),
                DecouplingParams(float(alpha_x), float(alpha_z), float(zdd_min)), limits,
                JerkBound(settings.jerk_bound), compute_s=time.perf_counter() - started)
    passed = sample_world(*plan.pieces, plan.frame_yaw, plan.target, np.array([t_hat]))[0, 0]
    c_z = (limits.g + alpha_z * (limits.a_max - limits.g)) / limits.a_max
    return Interception(plan, q_hat, t_hat, tuple(cases), float(np.linalg.norm(passed - q_hat)),
                        float(alpha_x), float(c_z), time.perf_counter() - started)


def _in_frame(limits, settings, yaw, origin, vel, acc, q_hat, t_hat, space, low, high):
    """The best interception with the decoupling frame at ``yaw``: (yaw, time to rest, params,
    the axes of :func:`_axes`, and the frame's initial state); InterceptionError saying why not."""
    q, v, a = _to_frame(q_hat, origin, vel, acc, yaw)  # about the start: rel = 0
    rel = np.zeros(3)

    def search(lo, hi):
        return _coarse_to_fine(limits, settings, rel, v, a, t_hat, q, lo, hi)

    beyond = _beyond_reach(limits, v, a, q, t_hat, settings)
    if beyond:
        raise InterceptionError(f"q̂ is unreachable at t̂ = {t_hat:.3f} s: " + ", ".join(beyond))
    # The fastest interception anywhere; within the space limits it is also the fastest there.
    params, best = search(np.full(3, -np.inf), np.full(3, np.inf))
    if not math.isfinite(best):
        raise InterceptionError(f"no effort distribution intercepts q̂ at t̂ = {t_hat:.3f} s: each axis "
                                "alone could reach it, not all three at once")
    axes = _axes(limits, settings, params, rel, v, a, t_hat, q)
    _, _, durations, jerks, _, _ = axes
    if space is not None and not all(_within(rel[i], v[i], a[i], durations[i], jerks[i], low[i], high[i])
                                     for i in range(3)):
        params, best = search(low, high)
        if not math.isfinite(best):
            raise InterceptionError(f"q̂ can be passed at t̂ = {t_hat:.3f} s, but every interception "
                                    "searched leaves the space limits before it comes to rest")
        axes = _axes(limits, settings, params, rel, v, a, t_hat, q)
    return yaw, best, params, axes, rel, v, a


def _near(limits, settings, warm, origin, vel, acc, q_hat, t_hat, space, low, high):
    """:func:`_in_frame`'s result from the local search around ``warm`` (None: nothing there)."""
    yaw, p = warm.plan.frame_yaw, warm.plan.params
    if space is not None and yaw != 0.0:
        return None
    q, v, a = _to_frame(q_hat, origin, vel, acc, yaw)
    rel = np.zeros(3)
    centre = np.array([p.alpha_x, p.alpha_z, p.zdd_min])
    whole = _whole(limits)
    cell = (whole[:, 1] - whole[:, 0]) / settings.steps ** settings.levels  # the finest one
    for reach, steps in WARM_RINGS:
        params, best = _grid_search(limits, settings, rel, v, a, t_hat, q, low, high,
                                    np.column_stack([centre - reach * cell, centre + reach * cell]), steps)
        if math.isfinite(best):
            break
    else:
        return None
    return yaw, best, params, _axes(limits, settings, params, rel, v, a, t_hat, q), rel, v, a


def _axes(limits, settings, params, rel, v, a, t_hat, q):
    """The three axes' interceptions for (alpha_x, alpha_z, zdd_min) = ``params``."""
    alpha_x, alpha_z, zdd_min = params
    jerk = jerk_limit(limits, zdd_min, settings.jerk_bound)
    table = np.empty((3, 6))
    axis_bound_table(limits.a_max, limits.g, alpha_x, alpha_z, zdd_min, a, np.full(3, jerk), table)
    durations, jerks, rests, cases = np.zeros((3, 7)), np.zeros((3, 7)), np.zeros(3), []
    for i in range(3):
        case, _, rests[i] = _intercept_axis(rel[i], v[i], a[i], jerk, *table[i], t_hat, q[i], durations[i],
                                            jerks[i])
        cases.append(Case(case))
    return jerk, table, durations, jerks, rests, cases


def _cell_centres(low: float, high: float, steps: int) -> np.ndarray:
    return low + (np.arange(steps) + 0.5) / steps * (high - low)


def _whole(limits) -> np.ndarray:
    """The search's box: rows alpha_x, alpha_z, zdd_min; columns low, high."""
    lo_z, _ = limits.zdd_min_range
    return np.array([[0.0, 1.0], [0.0, 1.0], [lo_z, 0.0]])


def _grid_search(limits, settings, rel, v, a, t_hat, q, low, high, box, steps) -> tuple[np.ndarray, float]:
    """The best grid point of ``steps`` cell centres per parameter over ``box``, clipped to the
    whole box, and its time to rest (inf: none intercepts)."""
    divisor = math.sqrt(12.0) if JerkBound(settings.jerk_bound) is JerkBound.PAPER else math.sqrt(3.0)
    whole = _whole(limits)
    box = np.column_stack([np.maximum(box[:, 0], whole[:, 0]), np.minimum(box[:, 1], whole[:, 1])])
    params, best = np.empty(3), np.empty(1)
    grids = [_cell_centres(lo, hi, steps) for lo, hi in box]
    _search(limits.a_max, limits.g, limits.omega_xy_max, divisor, limits.thrust_rate_max / math.sqrt(3.0),
            grids[2], grids[1], grids[0], rel, v, a, t_hat, q, low, high, params, best)
    return params, float(best[0])


def _coarse_to_fine(limits, settings, rel, v, a, t_hat, q, low, high) -> tuple[np.ndarray, float]:
    """The best (alpha_x, alpha_z, zdd_min) and its time to rest (inf: none found)."""
    box = whole = _whole(limits)

    def run(steps):
        return _grid_search(limits, settings, rel, v, a, t_hat, q, low, high, box, steps)

    params, found = run(settings.steps)
    if not math.isfinite(found):
        return run(settings.fallback_steps)
    for _ in range(settings.levels - 1):
        cell = (box[:, 1] - box[:, 0]) / settings.steps
        box = np.column_stack([np.maximum(params - cell, whole[:, 0]), np.minimum(params + cell, whole[:, 1])])
        finer, time_to_rest = run(settings.steps)
        if time_to_rest <= found:  # else the finer grid missed the coarse point: keep that
            params, found = finer, time_to_rest
    return params.copy(), found


def _beyond_reach(limits, vel, acc, q, t_hat, settings) -> list[str]:
    """How far q̂ lies beyond the reachable set at t̂ along each axis, that set taken as wide as
    any effort distribution of the search makes it (empty: within reach on every axis)."""
    lo_z, _ = limits.zdd_min_range
    beyond = []
    for i, name in enumerate(("x", "y", "z")):
        widest = [np.inf, -np.inf]
        for zdd in _cell_centres(lo_z, 0.0, settings.fallback_steps):
            jerk = jerk_limit(limits, zdd, settings.jerk_bound)
            table = np.empty((3, 6))
            alpha_x = 0.999 if i == 0 else 0.001
            alpha_z = 0.999 if i == 2 else 0.001
            if axis_bound_table(limits.a_max, limits.g, alpha_x, alpha_z, zdd, acc, np.full(3, jerk), table) != 0:
                continue
            low, high = reachable_interval(0.0, vel[i], acc[i], jerk, AccelBound(*table[i, 0:3]),
                                           AccelBound(*table[i, 3:6]), t_hat)
            widest = [min(widest[0], low), max(widest[1], high)]
        if q[i] > widest[1]:
            beyond.append(f"{q[i] - widest[1]:.2f} m beyond the reachable set along {name}")
        elif q[i] < widest[0]:
            beyond.append(f"{widest[0] - q[i]:.2f} m beyond the reachable set along -{name}")
    return beyond
