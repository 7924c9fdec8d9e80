"""The 3-D real-time trajectory generator (Paper II, Secs. 5.3 and 6).

Three decoupled axes (:mod:`.axis`) under the per-axis limits of :mod:`.decoupling`, in a
planning frame that is the z-up world (north-west-up) rotated about the vertical by the frame yaw.
The decoupling parameters are optimised as in Sec. 6: nested bisections on alpha_x (inner,
synchronising x and y) and alpha_z (outer, synchronising z with them), with the early abort of
Sec. 6.1, inside a grid search over zdd_min (Sec. 6.2). Every evaluated parameter set is a
feasible plan, so the search is *anytime*: it keeps the best plan so far and stops at the
deadline.

Beyond the thesis:

* grid points whose duration cannot beat the best so far are pruned: each axis' duration with the
  whole thrust budget given to it is a lower bound on the synchronised duration (Sec. 6.1's
  monotonicity), and points are searched in the order of that bound;
* the frame yaw is free: every decoupled constraint holds in any frame rotated about the vertical,
  and because the per-axis jerk bounds form a box, a move along a frame diagonal is faster than
  along an axis. ``frame_yaw=None`` ("auto") tries frames whose diagonal lies along the horizontal
  displacement and along the velocity, and the unrotated frame, and keeps the fastest;
* ``JerkBound.SPLIT`` and ``CAPPED`` search several proven allocations of the rate budget between
  the axes (:mod:`.decoupling`) at every zdd_min; ``PEAK`` searches ``split``'s under the joint
  bound, each vertical jerk raised to what the plan's own horizontal peak allows;
* ``JerkBound.VERIFIED`` searches ``capped``'s allocations as ``PEAK`` does its own, then raises
  each of ``split``'s at every zdd_min by bisection on a scale factor, re-optimising alpha at
  each step, for as long as the rigorous verifier of :mod:`.inputs` proves the plan feasible
  (issue 11: "verified searching zdd_min and J together"); a warm start keeps its raised jerks
  where the verifier proves them again, so the anytime search goes on from tick to tick.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from .jit import njit

from .axis import _solve_one
from .decoupling import (JOINT_MODES, DecouplingParams, JerkBound, VehicleLimits, alpha_z_floor,
                         axis_bound_table, check_initial_state, decouple, jerk_limit, split_allocations,
                         split_jerks, vertical_jerk)
from .inputs import END_TOL, RTOL, _verify_pieces, violations
from .plan import Plan

_RTOL = 1e-14
RAISE_MAX = 4.0  #: ``verified``: the largest jerk scale tried over a proven allocation
RAISE_STEPS = 10  #: ``verified``: bisection steps on the scale (to 0.3 % of it)
_NO_CAP = np.iinfo(np.int64).max
#: modes whose every allocation is proven from zdd_min alone (:meth:`Generator._first_pass`)
_STATE_FREE_PROOFS = (JerkBound.PAPER, JerkBound.TIGHT, JerkBound.SPLIT, JerkBound.PEAK)


def all_finite(*arrays: np.ndarray) -> bool:
    """Whether every element of the float arrays is finite. A sum is finite exactly when no
    element is nan or inf, unless finite elements overflow it: only then is each one checked.
    The feedback law's per-tick checks cost 40 % of what np.isfinite's do."""
    total = 0.0
    for array in arrays:
        total += array.sum()
    return math.isfinite(total) or all(bool(np.all(np.isfinite(a))) for a in arrays)


@dataclass(frozen=True)
class InitialState:
    """Position, velocity and kinematic acceleration in the z-up world frame (NWU)."""

    pos: np.ndarray
    vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acc: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        for name in ("pos", "vel", "acc"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (3,) or not all_finite(value):
                raise ValueError(f"initial {name} must be 3 finite numbers, got {getattr(self, name)}")
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class PlannerSettings:
    """How a plan is optimised. Fixed parameters are used by ``optimize`` "none" (all three) and
    "alpha" (zdd_min only); the defaults split horizontal thrust equally between x and y."""

    jerk_bound: JerkBound = JerkBound.TIGHT
    optimize: str = "full"  #: "full" (alpha and zdd_min), "alpha" (alpha only) or "none"
    eps: float = 1e-3  #: bisection tolerance on alpha_x and alpha_z (Sec. 6.1)
    zmin_step: float = 0.25  #: zdd_min grid step, anchored at a_min - g (Sec. 6.2)
    alpha_x: float = 1 / math.sqrt(2)
    alpha_z: float = 0.5
    zdd_min: float | None = None  #: None: (a_min - g) / 2
    frame_yaw: float | None = None  #: radians about the vertical; None chooses it per plan

    def __post_init__(self) -> None:
        object.__setattr__(self, "jerk_bound", JerkBound(self.jerk_bound))
        if self.optimize not in ("full", "alpha", "none"):
            raise ValueError(f"optimize must be full, alpha or none, got {self.optimize!r}")
        if not 0 < self.eps < 0.5:
            raise ValueError(f"eps must be in (0, 0.5), got {self.eps}")
        if not self.zmin_step > 0:
            raise ValueError(f"zmin_step must be > 0, got {self.zmin_step}")
        for name in ("alpha_x", "alpha_z"):
            if not 0 < getattr(self, name) < 1:
                raise ValueError(f"{name} must be in (0, 1), got {getattr(self, name)}")
        if self.zdd_min is not None and not math.isfinite(self.zdd_min):
            raise ValueError(f"zdd_min must be finite, got {self.zdd_min}")
        if self.frame_yaw is not None and not math.isfinite(self.frame_yaw):
            raise ValueError(f"frame_yaw must be finite, got {self.frame_yaw}")


@njit(cache=True, nogil=True)
def _to_frame(pos, target, vel, acc, yaw):
    """Rows (pos - target, vel, acc) turned by -yaw about the vertical: world -> planning frame."""
    c, s = np.cos(yaw), np.sin(yaw)
    frame = np.empty((3, 3))
    for row, vec in enumerate((pos - target, vel, acc)):
        frame[row, 0] = c * vec[0] + s * vec[1]
        frame[row, 1] = -s * vec[0] + c * vec[1]
        frame[row, 2] = vec[2]
    return frame


# ---------------------------------------------------------------------------------------------
# Compiled search. ``rel`` is the initial position minus the target, all in the planning frame.


@njit(cache=True, nogil=True, error_model="numpy")
def _durations(a_max, g, alpha_x, alpha_z, zdd_min, rel, vel, acc, jerks, table, dur, jrk, tf):
    """Each axis' plan under the decoupled bounds of these parameters, into ``table``, ``dur``,
    ``jrk`` and ``tf`` (the axes' durations); the code of :func:`.decoupling.axis_bound_table`."""
    code = axis_bound_table(a_max, g, alpha_x, alpha_z, zdd_min, acc, jerks, table)
    if code != 0:
        return code
    for i in range(3):
        _solve_axis(i, rel, vel, acc, jerks, table, dur, jrk, tf)
    return 0


@njit(cache=True, nogil=True, error_model="numpy")
def _solve_axis(i, rel, vel, acc, jerks, table, dur, jrk, tf):
    """Axis ``i``'s plan under its row of the bound table, into ``dur[i]``, ``jrk[i]``, ``tf[i]``."""
    _solve_one(rel[i], vel[i], acc[i], jerks[i], table[i, 0], table[i, 1], table[i, 2],
               table[i, 3], table[i, 4], table[i, 5], _RTOL, dur[i], jrk[i])
    tf[i] = dur[i].sum()


@njit(cache=True, nogil=True, error_model="numpy")
def _peak_acceleration(a0, dur, jrk):
    """The largest |acceleration| of one axis' plan: at a piece's end, or its start."""
    peak, acc = abs(a0), a0
    for k in range(dur.size):
        acc += jrk[k] * dur[k]
        peak = max(peak, abs(acc))
    return peak


@njit(cache=True, nogil=True, error_model="numpy")
def _durations_keeping_z(a_max, g, omega, thrust_rate_max, alpha_x, alpha_z, zdd_min, rel, vel, acc, jerks,
                         raise_vertical, table, dur, jrk, tf, used, z_key):
    """:func:`_durations`, into ``used`` the jerks it planned with. With ``raise_vertical`` (a
    ``peak`` allocation, ``jerks`` its proven bounds) the vertical jerk is raised to what the
    horizontal plans' peak allows (:func:`.decoupling.vertical_jerk`), unless the vertical axis
    alone sets the initial ramp (:mod:`.decoupling`, "the plan's own cap"); then
    ``_durations(..., used)`` builds the same plan. The vertical axis is solved again only if its
    bounds or jerk differ from ``z_key``, the row and jerk it was last solved for (updated):
    alpha_x moves the horizontal bounds alone, unless the initial ramp it shortens or lengthens is
    the vertical axis' too, or the horizontal peak the vertical jerk rests on. The same arrays, to
    the bit, as :func:`_durations` with ``used``."""
    code = axis_bound_table(a_max, g, alpha_x, alpha_z, zdd_min, acc, jerks, table)
    if code != 0:
        return code
    _solve_axis(0, rel, vel, acc, jerks, table, dur, jrk, tf)
    _solve_axis(1, rel, vel, acc, jerks, table, dur, jrk, tf)
    used[:] = jerks
    if raise_vertical:
        horizontal_ramp = max((table[0, 3] - table[0, 4]) / jerks[0], (table[1, 3] - table[1, 4]) / jerks[1], 0.0)
        if table[2, 5] <= horizontal_ramp:
            peak = np.sqrt(_peak_acceleration(acc[0], dur[0], jrk[0]) ** 2
                           + _peak_acceleration(acc[1], dur[1], jrk[1]) ** 2)
            used[2] = max(jerks[2], vertical_jerk(g, omega, thrust_rate_max, zdd_min, jerks[0], peak))
    same = used[2] == z_key[6]
    for k in range(6):
        same = same and table[2, k] == z_key[k]
    if not same:
        _solve_axis(2, rel, vel, acc, used, table, dur, jrk, tf)
        z_key[:6], z_key[6] = table[2], used[2]
    return 0


@njit(cache=True, nogil=True, error_model="numpy")
def _lower_bound(a_max, g, zdd_min, rel, vel, acc, jerks, horizontal_cap, enough,
                 vertical_prunes=-np.inf, horizontal_prunes=-np.inf):
    """Largest per-axis duration with each axis given the whole thrust budget (x, y: alpha_z -> 0,
    within the allocation's cap on the horizontal thrust; z: alpha_z -> 1), or -1 where that needs
    an initial ramp or violates condition (35): then it is no valid bound and the point is not
    pruned. The axes stop at the first that needs ``enough`` or more (a bound that prunes the
    point against a best plan so far of ``enough``: then it is the bound of that axis alone).

    An axis' duration depends only on its own jerk bound, and never rises with it (a plan under
    a smaller jerk bound is feasible under a larger one). So where a vertical jerk of
    ``vertical_prunes`` already needed ``enough`` on the vertical axis at this zdd_min, any
    smaller one does too, and likewise a horizontal jerk up to ``horizontal_prunes`` with the
    same box: such a point gets inf without a solve. Returns (the bound, the axis that reached
    ``enough``, or -1)."""
    h = min(np.sqrt(a_max * a_max - g * g), horizontal_cap)
    z_top = a_max - g
    if acc[2] < zdd_min or acc[2] > z_top or abs(acc[0]) > h or abs(acc[1]) > h:
        return -1.0, -1
    if jerks[2] <= vertical_prunes:
        return np.inf, 2
    if jerks[0] <= horizontal_prunes:
        return np.inf, 0
    dur = np.empty(7)
    jrk = np.empty(7)
    longest = 0.0
    for i in (2, 0, 1):
        lo, hi = (-h, h) if i < 2 else (zdd_min, z_top)
        _solve_one(rel[i], vel[i], acc[i], jerks[i], lo, lo, 0.0, hi, hi, 0.0, _RTOL, dur, jrk)
        longest = max(longest, dur.sum())
        if longest >= enough:
            return longest, i
    return longest, -1


@njit(cache=True, nogil=True, error_model="numpy")
def _least_peak(p, v, a_max, within):
    """The least |acceleration| bound A <= a_max with which a double integrator at (p, v) can come
    to rest at 0 ``within`` seconds (a_max where none can): a plan of one axis with
    |acceleration| <= A is such a trajectory, so an axis plan that ends within ``within`` peaks
    at A or above. The minimum time from (p, v) under A is (s v + 2 sqrt(v^2 / 2 + s p A)) / A,
    s the side of the braking curve p + v |v| / (2 A); it falls with A, which is bisected."""
    if not within < np.inf or (p == 0.0 and v == 0.0):
        return 0.0
    lo, hi = 0.0, a_max
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        side = p + v * abs(v) / (2.0 * mid)
        if side == 0.0:
            time = abs(v) / mid
        else:
            s = 1.0 if side > 0.0 else -1.0
            time = (s * v + 2.0 * np.sqrt(0.5 * v * v + s * p * mid)) / mid
        if time > within:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True, nogil=True)
def _zdd_min_grid(lo, hi, z0, step):
    """zdd_min candidates lo + k * step (Sec. 6.2, lo = a_min - g), strictly below hi = 0 and not
    above z0''; [lo] if none is."""
    top = min(z0, hi)
    grid = lo + np.arange(0, int(np.floor((top - lo) / step)) + 1) * step
    below = grid[grid < hi]
    return below if below.size else np.array([lo])


@njit(cache=True, nogil=True, error_model="numpy")
def _candidates(a_max, g, omega, thrust_rate_max, grid, jerk_per_z, shares, caps, peak, rel, vel, acc, best,
                jerk_scale):
    """The search's candidates at every zdd_min of ``grid``: the equal bound of
    :func:`.decoupling.jerk_limit` (``jerk_per_z``) and each allocation (``shares``, ``caps``) of
    :func:`.decoupling.jerk_allocations` whose cap the initial horizontal acceleration is within
    (``peak``: under the joint bound). Returns their zdd_min, jerks, alpha_z floor, lower bound
    (:func:`_lower_bound`) and whether the plan raises their vertical jerk to its horizontal peak
    (``peak``, allocations only: :func:`_durations_keeping_z`), and the order to try them in: the
    most promising first, a candidate whose bound could not be computed (-1) before all. A bound
    is computed only as far
    as it prunes the candidate against ``best``, the duration of the best plan so far: the search
    only ever lowers that, so such a candidate is never tried, wherever it is in the order. The
    bounds are those of the jerks times ``jerk_scale`` (``verified``: the largest it tries), a
    raised vertical jerk at its largest: that of the least horizontal peak of a plan that could
    beat ``best`` (at least the initial horizontal acceleration, and :func:`_least_peak`)."""
    size = grid.size * (shares.size + 1)
    zs, jerks, floors, bounds = np.empty(size), np.empty((size, 3)), np.empty(size), np.empty(size)
    caps_of, rows, raises = np.empty(size), np.empty(grid.size + 1, dtype=np.int64), np.zeros(size, dtype=np.bool_)
    largest = np.empty((size, 3))  # the jerks the bounds are of
    horizontal0 = np.sqrt(acc[0] * acc[0] + acc[1] * acc[1])
    least_peak = horizontal0
    if peak:
        least_x, least_y = _least_peak(rel[0], vel[0], a_max, best), _least_peak(rel[1], vel[1], a_max, best)
        least_peak = max(horizontal0, np.sqrt(least_x * least_x + least_y * least_y))
    n = 0
    for k in range(grid.size):
        rows[k] = n
        for m in range(shares.size + 1):
            if m == 0:  # the equal bound
                jerks[n, :] = jerk_per_z[k]
                cap = np.inf
            else:
                cap = caps[m - 1]
                if horizontal0 > cap:
                    continue
                horizontal, vertical = split_jerks(g, omega, thrust_rate_max, grid[k], shares[m - 1], cap, peak)
                jerks[n, 0], jerks[n, 1], jerks[n, 2] = horizontal, horizontal, vertical
                raises[n] = peak
            zs[n], caps_of[n] = grid[k], cap
            floors[n] = alpha_z_floor(a_max, g, cap)
            largest[n] = jerks[n] * jerk_scale
            if raises[n]:
                largest[n, 2] = max(largest[n, 2], vertical_jerk(g, omega, thrust_rate_max, grid[k], jerks[n, 0],
                                                                 least_peak))
            n += 1
    rows[grid.size] = n
    # The bounds, from the top of the grid down: the horizontal axes' box is the same at every
    # zdd_min and their jerk falls with it, so what prunes there prunes below too.
    whole = np.sqrt(a_max * a_max - g * g)  # a cap at or above it leaves the box uncapped
    horizontal_prunes = -np.inf
    for k in range(grid.size - 1, -1, -1):
        vertical_prunes = -np.inf  # the vertical box changes with zdd_min
        for i in rows[k] + np.argsort(-largest[rows[k]:rows[k + 1], 2]):  # the largest vertical jerk first
            uncapped = caps_of[i] >= whole
            scaled = largest[i]
            bounds[i], axis = _lower_bound(a_max, g, zs[i], rel, vel, acc, scaled, caps_of[i], best,
                                           vertical_prunes, horizontal_prunes if uncapped else -np.inf)
            if axis == 2:
                vertical_prunes = max(vertical_prunes, scaled[2])
            elif axis >= 0 and uncapped:
                horizontal_prunes = max(horizontal_prunes, scaled[0])
    order = np.argsort(np.where(bounds[:n] < 0, -np.inf, bounds[:n]), kind="mergesort")  # stable
    return zs[:n], jerks[:n], floors[:n], bounds[:n], raises[:n], order


@njit(cache=True, nogil=True, error_model="numpy")
def _search(a_max, g, omega, thrust_rate_max, rel, vel, acc, eps, zs, jerks, floors, bounds, raises, order, cursor,
            evaluations, max_evaluations, one, best, best_jerks):
    """Try the candidates of :func:`_candidates` from position ``cursor`` of ``order`` until
    ``max_evaluations`` are spent, skipping those whose lower bound cannot beat ``best`` =
    [duration, alpha_x, alpha_z, zdd_min, candidate index], which is updated in place (the
    index stays -1 until a candidate beats it), and ``best_jerks`` with the jerks its plan used.
    With ``one``, stop after one candidate has been optimised, so the caller can check its
    deadline. Returns (next cursor, evaluations)."""
    slot, slot_jerks = np.empty(4), np.empty(3)
    for position in range(cursor, order.size):
        if evaluations >= max_evaluations:
            return order.size, evaluations
        i = order[position]
        if 0 <= bounds[i] >= best[0]:
            continue
        slot[0], slot[1], slot[2], slot[3] = np.inf, 0.5, 0.5, 0.0
        evaluations += _optimize_alpha(a_max, g, omega, thrust_rate_max, zs[i], rel, vel, acc, jerks[i], raises[i],
                                       eps, slot, slot_jerks, floors[i])
        if slot[0] < best[0]:
            best[0], best[1], best[2], best[3], best[4] = slot[0], slot[1], slot[2], zs[i], i
            best_jerks[:] = slot_jerks
        if one:
            return position + 1, evaluations
    return order.size, evaluations


@njit(cache=True, nogil=True, error_model="numpy")
def _first_pass(a_max, g, omega, thrust_rate_max, pos, target, vel, acc, yaws, alpha_x, alpha_z, zdd_min, jerks,
                raise_vertical):
    """The problem in each planning frame of ``yaws``, the duration of the plan with these
    parameters in it (inf where none admits one) and the jerks it used (``raise_vertical``: as
    :func:`_durations_keeping_z`)."""
    table, dur, jrk, tf = np.empty((3, 6)), np.empty((3, 7)), np.empty((3, 7)), np.empty(3)
    durations, frames, used = np.full(yaws.size, np.inf), np.empty((yaws.size, 3, 3)), np.empty((yaws.size, 3))
    for k in range(yaws.size):
        frames[k] = _to_frame(pos, target, vel, acc, yaws[k])
        if _durations_keeping_z(a_max, g, omega, thrust_rate_max, alpha_x, alpha_z, zdd_min, frames[k, 0],
                                frames[k, 1], frames[k, 2], jerks, raise_vertical, table, dur, jrk, tf, used[k],
                                np.full(7, np.nan)) == 0:
            durations[k] = tf.max()
    return durations, frames, used


@njit(cache=True, nogil=True, error_model="numpy")
def _optimize_alpha(a_max, g, omega, thrust_rate_max, zdd_min, rel, vel, acc, jerks, raise_vertical, eps, best,
                    best_jerks, alpha_z_lo):
    """Nested bisections of Sec. 6.1, alpha_z's on [alpha_z_lo, 1); ``best`` = [duration,
    alpha_x, alpha_z, horizontal] is updated in place, horizontal being t_f,x + t_f,y of the best,
    and ``best_jerks`` with the jerks it was planned with (:func:`_durations_keeping_z`).

    Among parameters of the same duration t_f, the one whose horizontal plans take longest wins:
    the closest to the synchronised maneuver of Sec. 6.1. When the vertical axis alone sets t_f
    (a climb braking on its lower bound, which alpha_z does not move), every alpha_z above some
    value gives the same t_f, and the first one tried left the horizontal plans for millimetre
    errors short bang-bang ones with up to 1.3 m/s^2 of acceleration bound.

    Returns the number of evaluated parameter sets.
    """
    table = np.empty((3, 6))
    dur = np.empty((3, 7))
    jrk = np.empty((3, 7))
    tf = np.empty(3)
    used = np.empty(3)
    z_key = np.full(7, np.nan)  # the vertical axis' bounds and jerk when last solved: none yet
    evals = 0
    z_lo, z_hi = alpha_z_lo, 1.0
    while True:
        # Once alpha_z has converged, synchronise x and y fully there (no early abort).
        final = z_hi - z_lo <= eps
        az = 0.5 * (z_lo + z_hi)
        x_lo, x_hi = 0.0, 1.0
        tx = ty = tz = np.inf
        while x_hi - x_lo > eps:
            ax = 0.5 * (x_lo + x_hi)
            if _durations_keeping_z(a_max, g, omega, thrust_rate_max, ax, az, zdd_min, rel, vel, acc, jerks,
                                    raise_vertical, table, dur, jrk, tf, used, z_key) != 0:
                break
            evals += 1
            tx, ty, tz = tf[0], tf[1], tf[2]
            t = max(tx, ty, tz)
            if t < best[0] or (t == best[0] and tx + ty > best[3]):
                best[0], best[1], best[2], best[3] = t, ax, az, tx + ty
                best_jerks[:] = used
            if tx > ty:
                x_lo = ax
            else:
                x_hi = ax
            if not final and ((tx < tz and ty < tz) or (tx > tz and ty > tz)):
                break
        if final:
            break
        if max(tx, ty) > tz:
            z_hi = az
        else:
            z_lo = az
    return evals


@njit(cache=True, nogil=True, error_model="numpy")
def _verified_duration(a_max, g, a_min, omega, thrust_rate_max, alpha_x, alpha_z, zdd_min, rel, vel, acc, jerks,
                       table, dur, jrk, tf):
    """The duration of the plan of these parameters and jerks, if the rigorous verifier's closed
    forms (:func:`.inputs._verify_pieces`, :func:`.inputs.violations`) prove it feasible; inf if
    they do not, or no plan exists."""
    if _durations(a_max, g, alpha_x, alpha_z, zdd_min, rel, vel, acc, jerks, table, dur, jrk, tf) != 0:
        return np.inf
    initial = np.empty((3, 3))
    initial[:, 0], initial[:, 1], initial[:, 2] = rel, vel, acc
    if violations(_verify_pieces(initial, dur, jrk, g), a_min, a_max, omega, thrust_rate_max, RTOL, END_TOL) != 0:
        return np.inf
    return tf.max()


@njit(cache=True, nogil=True, error_model="numpy")
def _raise(a_max, g, a_min, omega, thrust_rate_max, rel, vel, acc, eps, optimize_alpha, zs, bases, bounds,
           order, progress, evaluations, max_evaluations, one, best, best_jerks):
    """``verified``'s bisections (:meth:`Generator._raise_jerk`) over the candidates of
    :func:`_candidates` (``bases``: their unscaled jerks), from ``progress`` = [position in
    ``order``, bisection step, k_ok, k_bad], which is updated in place; ``best`` = [duration,
    alpha_x, alpha_z, zdd_min, candidate index] and ``best_jerks`` likewise, the index -1 until a
    candidate beats the plan it starts from. Each plan is judged by the rigorous verifier
    (:func:`_verified_duration`). Without ``optimize_alpha`` the plans keep the best plan's alpha.
    With ``one``, returns after one bisection step, so the caller can check its deadline. Returns
    the evaluations."""
    table, dur, jrk, tf = np.empty((3, 6)), np.empty((3, 7)), np.empty((3, 7)), np.empty(3)
    slot, jerks, unused = np.empty(4), np.empty(3), np.empty(3)
    while progress[0] < order.size:
        if evaluations >= max_evaluations:
            progress[0] = order.size
            break
        i = order[int(progress[0])]
        if progress[1] == 0:
            if 0 <= bounds[i] >= best[0]:
                progress[0] += 1
                continue
            progress[2], progress[3] = 1.0, RAISE_MAX
        k = 0.5 * (progress[2] + progress[3])
        for m in range(3):
            jerks[m] = bases[i, m] * k
        slot[0], slot[1], slot[2], slot[3] = np.inf, best[1], best[2], 0.0
        found = True
        if optimize_alpha:  # then the plan of the alpha it found, for the verifier
            evaluations += _optimize_alpha(a_max, g, omega, thrust_rate_max, zs[i], rel, vel, acc, jerks, False, eps,
                                           slot, unused, 0.0)
            found = np.isfinite(slot[0])
        else:
            evaluations += 1
        proven = np.inf
        if found:
            proven = _verified_duration(a_max, g, a_min, omega, thrust_rate_max, slot[1], slot[2], zs[i], rel, vel,
                                        acc, jerks, table, dur, jrk, tf)
        if np.isfinite(proven):
            slot[0] = proven
            progress[2] = k
            if slot[0] < best[0]:
                best[0], best[1], best[2], best[3], best[4] = slot[0], slot[1], slot[2], zs[i], i
                best_jerks[:] = jerks
        else:
            progress[3] = k
        progress[1] += 1
        if progress[1] == RAISE_STEPS:
            progress[0], progress[1] = progress[0] + 1, 0
        if one:
            break
    return evaluations


@dataclass(frozen=True)
class _Budget:
    """When the anytime search stops: a wall-clock deadline and/or a number of evaluations."""

    stop_at: float | None  #: time.perf_counter() value
    evaluations: int | None

    def spent(self, evaluations: int) -> bool:
        return ((self.evaluations is not None and evaluations >= self.evaluations)
                or (self.stop_at is not None and time.perf_counter() >= self.stop_at))

    @property
    def evaluation_cap(self) -> int:
        """The evaluations the compiled searches may reach (they cannot take None)."""
        return self.evaluations if self.evaluations is not None else _NO_CAP


class Generator:
    """Plans to rest at a target under :class:`VehicleLimits` and :class:`PlannerSettings`."""

    def __init__(self, limits: VehicleLimits | None = None, settings: PlannerSettings | None = None):
        self.limits = limits or VehicleLimits()
        self.settings = settings or PlannerSettings()

    # -- public ---------------------------------------------------------------------------------

    def plan(self, initial: InitialState, target, deadline_s: float | None = None,
             warm_start: Plan | None = None, max_evaluations: int | None = None) -> Plan:
        """The best feasible plan found before ``deadline_s`` seconds or ``max_evaluations``
        plan evaluations, whichever comes first (always at least one plan).

        ``warm_start`` (e.g. the previous tick's plan) is evaluated first, so its parameters bound
        the search from the start. A budget in evaluations makes the result depend on the inputs
        alone; a deadline in seconds also on how fast the machine was at that moment.

        Without a warm start the search runs in every candidate frame, the first pass's fastest
        first: which frame is fastest can change with the search (5 m across 5 m up: 2.018 s
        unrotated, where the first pass is fastest, and 1.931 s in the diagonal frame). A replan
        searches only the frame its first pass finds fastest, most often the warm start's own:
        searching every frame on every tick cost the daemon's fast-time flights 57 % more compute
        at the median, for the same arrivals.
        """
        started = time.perf_counter()
        budget = _Budget(None if deadline_s is None else started + deadline_s, max_evaluations)
        target = np.asarray(target, dtype=float)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise ValueError(f"target must be 3 finite numbers, got {target}")
        check_initial_state(self.limits, initial.acc)
        s = self.settings
        yaws = self._candidate_yaws(initial, target) if s.frame_yaw is None else [s.frame_yaw]
        if warm_start is not None and s.frame_yaw is None:
            yaws = [warm_start.frame_yaw] + yaws
        best, frames = self._first_pass(initial, target, yaws, warm_start)
        if s.optimize != "none":
            for yaw, problem in frames if warm_start is None else frames[:1]:
                if budget.spent(best.evaluations):
                    break
                best = self._optimize(yaw, problem, best, budget)
        if s.jerk_bound is JerkBound.VERIFIED:
            best = self._raise_jerk(initial, target, best, budget)
        return self._build(initial, target, best, dict(frames)[best.frame_yaw],
                           compute_s=time.perf_counter() - started)

    def plan_fixed(self, initial: InitialState, target, params: DecouplingParams,
                   frame_yaw: float = 0.0, jerk_scale: float = 1.0) -> Plan:
        """The minimal implementation of Sec. 8.2: one plan with fixed decoupling parameters
        (zdd_min lowered to the initial z'' where condition (35) requires it)."""
        target = np.asarray(target, dtype=float)
        check_initial_state(self.limits, initial.acc)
        params = DecouplingParams(params.alpha_x, params.alpha_z, min(params.zdd_min, float(initial.acc[2])))
        jerk = self._base_jerk(params.zdd_min) * jerk_scale
        jerks = np.array([jerk, jerk, jerk])
        return self._build(initial, target, _Candidate(frame_yaw, params, jerks, math.nan, 1))

    # -- internals ------------------------------------------------------------------------------

    def _base_jerk(self, zdd_min: float) -> float:
        return jerk_limit(self.limits, zdd_min, self.settings.jerk_bound)

    def _zdd_min_grid(self, z0: float) -> np.ndarray:
        lo, hi = self.limits.zdd_min_range
        return _zdd_min_grid(lo, hi, z0, self.settings.zmin_step)

    def _default_zdd_min(self, z0: float) -> float:
        lo, hi = self.limits.zdd_min_range
        z = self.settings.zdd_min if self.settings.zdd_min is not None else lo / 2
        if not lo <= z < hi:
            raise ValueError(f"zdd_min={z} outside [a_min - g, 0) = [{lo:.4g}, 0)")
        return min(z, z0)  # recovery for condition (35): never above the initial z''

    def _candidate_yaws(self, initial: InitialState, target: np.ndarray) -> list[float]:
        yaws = [0.0]
        for vec in (target - initial.pos, initial.vel):
            if math.hypot(vec[0], vec[1]) > 1e-6:
                yaws.append(math.atan2(vec[1], vec[0]) - math.pi / 4)
        return yaws

    def _frame_problem(self, initial: InitialState, target: np.ndarray, yaw: float):
        """(position relative to the target, velocity, acceleration) in the planning frame."""
        frame = _to_frame(np.asarray(initial.pos, dtype=float), target, np.asarray(initial.vel, dtype=float),
                          np.asarray(initial.acc, dtype=float), yaw)
        return frame[0], frame[1], frame[2]

    def _evaluate(self, frame, params: DecouplingParams, jerks: np.ndarray) -> float:
        rel, vel, acc = frame
        table, dur, jrk, tf = np.empty((3, 6)), np.empty((3, 7)), np.empty((3, 7)), np.empty(3)
        code = _durations(self.limits.a_max, self.limits.g, params.alpha_x, params.alpha_z,
                          params.zdd_min, rel, vel, acc, jerks, table, dur, jrk, tf)
        return float(tf.max()) if code == 0 else math.inf

    def _first_pass(self, initial, target, yaws: list[float], warm_start) -> tuple["_Candidate", list]:
        """A feasible plan per candidate frame (the warm start's parameters, if it has any that
        still satisfy condition (35), and its jerks where their proof holds whatever the initial
        state): the fastest frame's, and every distinct frame's (yaw, problem), the fastest first.

        ``split``'s and ``peak``'s allocations are uncapped, so each is proven from zdd_min alone:
        a warm start of this generator's limits and mode keeps its jerks, and its plan, nearly the
        best, prunes the search's candidates from the start. A vertical jerk raised to the warm
        start's own horizontal peak restarts from the uncapped split proof and is raised to this
        plan's peak. ``capped``'s proofs need the initial horizontal acceleration within a cap,
        so theirs start from the equal bound; so do ``verified``'s, whose raised jerks were proven
        for another state, unless the verifier proves them again from this one
        (:meth:`_verified_warm_start`)."""
        s, lim = self.settings, self.limits
        z0 = float(initial.acc[2])
        params = DecouplingParams(s.alpha_x, s.alpha_z, self._default_zdd_min(z0))
        warm = warm_start is not None and warm_start.params.zdd_min <= z0
        if warm:
            params = warm_start.params
        raised = False
        if warm and s.jerk_bound in _STATE_FREE_PROOFS and warm_start.jerk_bound is s.jerk_bound \
                and warm_start.limits is lim:
            jerks = np.array(warm_start.jerk_bounds, dtype=float)
            raised = warm_start.vertical_raised
            if raised:
                jerks[2] = vertical_jerk(lim.g, lim.omega_xy_max, lim.thrust_rate_max, params.zdd_min, jerks[0],
                                         math.inf)
        else:
            jerks = np.full(3, self._base_jerk(params.zdd_min))
        yaws = list(dict.fromkeys(yaws))
        kept = self._verified_warm_start(initial, target, warm_start) if warm else None
        durations, frames, used = _first_pass(
            lim.a_max, lim.g, lim.omega_xy_max, lim.thrust_rate_max, np.asarray(initial.pos, dtype=float), target,
            np.asarray(initial.vel, dtype=float), np.asarray(initial.acc, dtype=float),
            np.array(yaws, dtype=float), params.alpha_x, params.alpha_z, params.zdd_min, jerks, raised)
        order = np.argsort(durations, kind="stable")
        fastest = int(order[0])
        best = _Candidate(yaws[fastest], params, used[fastest], float(durations[fastest]), 1, raised)
        if kept is not None and kept.duration < best.duration:
            best = kept
        return best, [(yaws[k], frames[k]) for k in order]

    def _verified_warm_start(self, initial, target, warm_start: Plan) -> "_Candidate | None":
        """``verified``'s warm start: the previous plan's parameters and raised jerks, in its
        frame, if the rigorous verifier proves their plan from this state feasible too. Their
        proof was for another state, so each tick proves them again (one plan and its check);
        kept, they carry a refinement from tick to tick, the anytime search of one tick starting
        where the last left off instead of from the equal bound."""
        lim = self.limits
        if self.settings.jerk_bound is not JerkBound.VERIFIED or warm_start.jerk_bound is not JerkBound.VERIFIED \
                or warm_start.limits is not lim:
            return None
        rel, vel, acc = self._frame_problem(initial, target, warm_start.frame_yaw)
        p, jerks = warm_start.params, np.array(warm_start.jerk_bounds, dtype=float)
        table, dur, jrk, tf = np.empty((3, 6)), np.empty((3, 7)), np.empty((3, 7)), np.empty(3)
        duration = _verified_duration(lim.a_max, lim.g, lim.a_min, lim.omega_xy_max, lim.thrust_rate_max,
                                      p.alpha_x, p.alpha_z, p.zdd_min, rel, vel, acc, jerks, table, dur, jrk, tf)
        evaluations = 2  # the first pass's and this one
        return _Candidate(warm_start.frame_yaw, p, jerks, duration, evaluations) if np.isfinite(duration) else None

    def _optimize(self, yaw: float, frame: np.ndarray, best: "_Candidate", budget: "_Budget") -> "_Candidate":
        """Sec. 6's search in the planning frame of ``yaw`` (``frame``: the problem in it), compiled
        (:func:`_candidates`, :func:`_search`): ``best``, or a faster plan in that frame. With a
        deadline, the clock is read after each optimised candidate."""
        s, lim = self.settings, self.limits
        rel, vel, acc = frame
        grid = self._zdd_min_grid(float(acc[2])) if s.optimize == "full" else np.array([best.params.zdd_min])
        zs, jerks, floors, bounds, raises, order = _candidates(
            lim.a_max, lim.g, lim.omega_xy_max, lim.thrust_rate_max, grid, self._base_jerk(grid),
            *_allocation_arrays(s.jerk_bound), s.jerk_bound in JOINT_MODES, rel, vel, acc, best.duration, 1.0)
        found, found_jerks = best.found(), np.empty(3)
        cursor, evals = 0, best.evaluations
        while cursor < order.size and not budget.spent(evals):
            cursor, evals = _search(lim.a_max, lim.g, lim.omega_xy_max, lim.thrust_rate_max, rel, vel, acc, s.eps,
                                    zs, jerks, floors, bounds, raises, order, cursor, evals, budget.evaluation_cap,
                                    budget.stop_at is not None, found, found_jerks)
        index = int(found[4])
        return best.improved(found, found_jerks if index >= 0 else None, evals, yaw, index >= 0 and bool(raises[index]))

    def _raise_jerk(self, initial, target, best: "_Candidate", budget: "_Budget") -> "_Candidate":
        """``verified``'s refinement: at every zdd_min of the grid, the equal bound and each share
        of ``split``, under the joint bound (:mod:`.decoupling`) and scaled by k in [1, RAISE_MAX]
        by bisection while the verifier proves the plan feasible (alpha re-optimised at each k). A
        candidate is tried in the order of its lower bound at the largest k, and skipped when that
        bound cannot beat the best so far. Compiled (:func:`_raise`); with a deadline, the clock is
        read after each bisection step."""
        if budget.spent(best.evaluations):
            return best
        lim, s = self.limits, self.settings
        rel, vel, acc = self._frame_problem(initial, target, best.frame_yaw)
        grid = self._zdd_min_grid(float(acc[2])) if s.optimize == "full" else np.array([best.params.zdd_min])
        zs, bases, _, bounds, _, order = _candidates(
            lim.a_max, lim.g, lim.omega_xy_max, lim.thrust_rate_max, grid, self._base_jerk(grid),
            *_allocation_arrays(JerkBound.SPLIT), True, rel, vel, acc, best.duration, RAISE_MAX)
        found, found_jerks = best.found(), np.empty(3)
        progress = np.array([0.0, 0.0, 1.0, RAISE_MAX])  # position in the order, step, k_ok, k_bad
        evals = best.evaluations
        while progress[0] < order.size and not budget.spent(evals):
            evals = _raise(lim.a_max, lim.g, lim.a_min, lim.omega_xy_max, lim.thrust_rate_max, rel, vel, acc,
                           s.eps, s.optimize != "none", zs, bases, bounds, order, progress, evals,
                           budget.evaluation_cap, budget.stop_at is not None, found, found_jerks)
        return best.improved(found, found_jerks if found[4] >= 0 else None, evals, best.frame_yaw, False)

    def _build(self, initial: InitialState, target: np.ndarray, cand: "_Candidate",
               frame: np.ndarray | None = None, compute_s: float = 0.0) -> Plan:
        """The plan of ``cand``; ``frame`` is the problem in its frame, if already at hand."""
        rel, vel, acc = self._frame_problem(initial, target, cand.frame_yaw) if frame is None else frame
        lim, p = self.limits, cand.params
        table, dur, jrk, tf = np.empty((3, 6)), np.empty((3, 7)), np.empty((3, 7)), np.empty(3)
        jerks = np.asarray(cand.jerks, dtype=float)
        if _durations(lim.a_max, lim.g, p.alpha_x, p.alpha_z, p.zdd_min, rel, vel, acc, jerks,
                      table, dur, jrk, tf) != 0:
            decouple(lim, p, acc, jerks)  # raises the error that names the violated bound
        return Plan(target, cand.frame_yaw, np.column_stack((rel, vel, acc)), dur, jrk, table,
                    jerks.copy(), p, lim, self.settings.jerk_bound, compute_s, cand.evaluations, cand.raised)


@functools.lru_cache(maxsize=None)
def _allocation_arrays(mode: JerkBound) -> tuple[np.ndarray, np.ndarray]:
    """:func:`.decoupling.split_allocations` as the (shares, caps) arrays of :func:`_candidates`."""
    pairs = split_allocations(mode)
    shares, caps = (np.array([pair[k] for pair in pairs], dtype=float) for k in (0, 1))
    shares.flags.writeable = caps.flags.writeable = False
    return shares, caps


def warm_up(modes: tuple[JerkBound, ...] = tuple(JerkBound)) -> None:
    """Load the compiled search of ``modes``, from scratch and warm started (from numba's
    on-disk cache, tens of ms a kernel), before anything is timed: a daemon that switches its
    mode at engage must not load one inside a tick, so it loads them all."""
    hover, target = InitialState(np.zeros(3)), np.array([1.0, 0.0, 1.0])
    for mode in modes:
        generator = Generator(settings=PlannerSettings(jerk_bound=mode))
        generator.plan(hover, target, warm_start=generator.plan(hover, target))


@dataclass(frozen=True)
class BatchPlans:
    """Durations of n plans from a batch; ``axis_durations`` is (n, 3), ``params`` (n, 3) holds
    (alpha_x, alpha_z, zdd_min) per plan; nan marks an initial state that admits no plan."""

    durations: np.ndarray
    axis_durations: np.ndarray
    params: np.ndarray


@njit(cache=True, nogil=True, error_model="numpy")
def _batch(a_max, g, rel, vel, acc, alpha_x, alpha_z, zdd_min, jerk, optimize, eps, out_tf, out_par):
    table, dur, jrk, tf = np.empty((3, 6)), np.empty((3, 7)), np.empty((3, 7)), np.empty(3)
    jerks, unused = np.full(3, jerk), np.empty(3)
    for i in range(rel.shape[0]):
        ax, az = alpha_x, alpha_z
        if optimize:
            slot = np.array([np.inf, alpha_x, alpha_z, 0.0])
            _optimize_alpha(a_max, g, 0.0, 0.0, zdd_min, rel[i], vel[i], acc[i], jerks, False, eps, slot, unused, 0.0)
            ax, az = slot[1], slot[2]
        code = _durations(a_max, g, ax, az, zdd_min, rel[i], vel[i], acc[i], jerks, table, dur, jrk, tf)
        for k in range(3):
            out_tf[i, k] = tf[k] if code == 0 else np.nan
        out_par[i, 0], out_par[i, 1], out_par[i, 2] = ax, az, zdd_min


def plan_batch(generator: Generator, pos, vel, acc, target, optimize_alpha: bool = False,
               frame_yaw: float = 0.0) -> BatchPlans:
    """Plan from n initial states (arrays (n, 3), z-up world) to one target, at compiled speed.

    Uses the generator's fixed zdd_min and alphas; ``optimize_alpha`` runs the nested bisections
    of Sec. 6.1 per state. Build any single plan in full with ``generator.plan_fixed``.
    """
    lim, s = generator.limits, generator.settings
    pos, vel, acc = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (pos, vel, acc))
    c, sn = math.cos(frame_yaw), math.sin(frame_yaw)
    to_frame = np.array([[c, sn, 0.0], [-sn, c, 0.0], [0.0, 0.0, 1.0]])
    rel = (pos - np.asarray(target, dtype=float)) @ to_frame.T
    zdd_min = generator._default_zdd_min(0.0)
    out_tf = np.empty((rel.shape[0], 3))
    out_par = np.empty((rel.shape[0], 3))
    _batch(lim.a_max, lim.g, np.ascontiguousarray(rel), np.ascontiguousarray(vel @ to_frame.T),
           np.ascontiguousarray(acc @ to_frame.T), s.alpha_x, s.alpha_z, zdd_min,
           generator._base_jerk(zdd_min), optimize_alpha, s.eps, out_tf, out_par)
    return BatchPlans(out_tf.max(axis=1), out_tf, out_par)


@dataclass(frozen=True)
class _Candidate:
    frame_yaw: float
    params: DecouplingParams
    jerks: np.ndarray
    duration: float
    evaluations: int
    raised: bool = False  #: :attr:`.plan.Plan.vertical_raised`

    def found(self) -> np.ndarray:
        """The compiled searches' best so far: [duration, alpha_x, alpha_z, zdd_min, candidate
        index], the index -1 while none has beaten this one."""
        return np.array([self.duration, self.params.alpha_x, self.params.alpha_z, self.params.zdd_min, -1.0])

    def improved(self, found: np.ndarray, jerks: np.ndarray | None, evaluations: int,
                 frame_yaw: float, raised: bool) -> "_Candidate":
        """This one, or the search's ``found`` in the frame of ``frame_yaw`` with its ``jerks``
        (None: it found nothing better; ``raised``: with its vertical jerk raised to the plan's
        peak), after ``evaluations`` in all."""
        if jerks is None:
            return replace(self, evaluations=evaluations)
        return _Candidate(frame_yaw, DecouplingParams(float(found[1]), float(found[2]), float(found[3])),
                          jerks.copy(), float(found[0]), evaluations, raised)
