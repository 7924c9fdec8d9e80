"""Vehicle limits -> independent per-axis bounds (Paper II, Sec. 4.3, Eqs. (20)-(39)).

Frames: the planning frame is z-up (world north-west-up rotated about the vertical by the frame
yaw), and every quantity here is mass-normalised (m/s^2, m/s^3).

Jerk bound. The body rates satisfy, with f = acc + (0, 0, g) (Paper II, Eq. (22)),

    sqrt(wx^2 + wy^2) = || f_dot - f (f . f_dot) / ||f||^2 || / ||f||.

The vector inside the norm is the projection of f_dot onto the plane orthogonal to f, and a
projection never lengthens a vector, so sqrt(wx^2 + wy^2) <= ||f_dot|| / ||f||. The paper instead
applies the triangle inequality to the two terms (Eqs. (23)-(26)) and loses a factor 2. With
per-axis jerks |j_i| <= J, ||f_dot|| <= sqrt(3) J, and with z'' >= zdd_min, ||f|| >= zdd_min + g;
hence every plan is body-rate feasible if

    J <= (zdd_min + g) omega_xy_max / sqrt(3)        ("tight"),

twice the paper's Eq. (30), J = (zdd_min + g) omega_xy_max / sqrt(12)   ("paper").
Each of |wx|, |wy| is at most sqrt(wx^2 + wy^2), which holds whatever wz is.

Split jerk bound ("split", issue 11). The same rate is ||f x f_dot|| / ||f||^2. Write f_dot =
j_h + j_z e_z (horizontal and vertical parts); then ||f x f_dot|| <= ||f|| ||j_h|| + |j_z| ||f_h||,
f_h being f's horizontal part, so the rate is at most ||j_h|| / ||f|| + |j_z| ||f_h|| / ||f||^2.
With s = ||f_h||, f_z = z'' + g >= F = zdd_min + g and ||f|| >= f_z, the second factor is
s / (s^2 + f_z^2), which falls with f_z and, below s = f_z, grows with s. Where the plan keeps
s <= H, it is therefore at most

    c(H) = H / (H^2 + F^2)  if H < F,   1 / (2 F) otherwise  (any H, H = inf included),

and with |j_x|, |j_y| <= J_h and |j_z| <= J_z every plan is body-rate feasible if

    sqrt(2) J_h / F + c(H) J_z <= omega_xy_max.

Uncapped (c = 1 / (2 F)) this allows a vertical jerk up to 2 F omega_xy_max, 3.5 times the tight
bound: a vertical jerk turns the thrust at most half as fast as a horizontal one. With a cap H
well below F, as in a climb or a descent whose horizontal axes need little thrust, c(H) ~ H / F^2
and the vertical jerk grows without bound as H -> 0: a change of thrust magnitude needs no
rotation. The cap holds when the horizontal boxes do: ||f_h||^2 <= x''max(t)^2 + y''max(t)^2, whose
root moves on a segment from ||(x0'', y0'')|| to the steady sqrt(x''max^2 + y''max^2) =
sqrt(a_max^2 - (z''max + g)^2) (Eqs. (32)-(34) and the ramp below), so it is at most the larger
end. The initial one must be <= H, and the steady one is <= H for alpha_z >= :func:`alpha_z_floor`,
where the search starts alpha_z's bisection. The budget is shared as J_h = (1 - beta) F
omega_xy_max / sqrt(2), J_z = beta omega_xy_max / c(H), over the shares of
:data:`SPLIT_ALLOCATIONS` ("split", uncapped) or :data:`CAPPED_ALLOCATIONS` ("capped", with caps
too); the generator keeps the fastest plan over them and the equal tight bounds (each allocation
alone proves feasibility). A capped plan is only as good as its cap in flight: a gust that pushes
the horizontal acceleration past it leaves the next plan a far smaller vertical jerk.

The joint bound ("peak" and "verified", issue 11). The split bound adds two maxima taken at
different thrusts: ||j_h|| / ||f|| is largest at s = 0, |j_z| s / ||f||^2 at s = F. Bounded
together the rate is smaller. f x f_dot has a horizontal part f_z (e_z x j_h) + j_z (f_h x e_z),
of norm at most f_z u + s w (u = ||j_h||, w = |j_z|), and a vertical part f_h x j_h of norm at
most s u; the two are orthogonal, so with w = r u

    rate^2 <= ((f_z u + s w)^2 + s^2 u^2) / (s^2 + f_z^2)^2 = (u / f_z)^2 G(s / f_z),
    G(t) = ((1 + r t)^2 + t^2) / (1 + t^2)^2.

At a fixed t = s / f_z this falls with f_z, and where s <= H, t <= H / f_z <= H / F: the rate is
at most (u / F) sqrt(max of G over [0, H / F]) (:func:`rate_factor`). G rises while the cubic
(1 + r^2) t^3 + 3 r t^2 + (1 - r^2) t - r is negative and falls after its one positive root,
which lies in (0, 1) (it is -r at 0 and 2 + 2 r at 1). ``peak`` scales each share of the split
bound along its own direction (its r) until this bound meets omega_xy_max: 5-19 % more jerk on
:data:`SPLIT_ALLOCATIONS`' shares, and on the equal allocation sqrt(2) u / F sqrt(G) = 1.639 J / F
against the projection bound's sqrt(3) J / F (:data:`EQUAL_RATE_FACTOR`).

The plan's own cap ("peak" and "verified"). The horizontal axes' plans do not depend on the
vertical jerk (the initial ramp aside, below), so they can be solved first, and their peak
P = sqrt(max_t x''(t)^2 + max_t y''(t)^2) bounds ||f_h|| over the whole plan (an axis at rest
after its plan ends has x'' = 0). P is a cap that holds by construction, whatever the boxes
allow, so the vertical axis may use the largest J_z either bound proves with H = P
(:func:`vertical_jerk`):

    J_z = (omega_xy_max - sqrt(2) J_h / F) / c(H),  or  J_z = r u where sqrt(G(H / F)) =
    omega_xy_max F / u, when G still rises at H / F (so peaks there),

at least the allocation's own J_z, since P <= H and the share's budget is at most what is left
beside J_h. A vertical move from a hover, whose horizontal plans stay at zero, so changes its
thrust as fast as the motors allow without a box restricted to it, and a gust that moves the
horizontal acceleration moves J_z continuously instead of from one cap to the next. As P falls to zero J_z
grows without bound (with no horizontal thrust a vertical jerk turns nothing), so it stops at the
motors' ``thrust_rate_max`` (below) or, where that is unbounded, at :data:`JERK_CEILING`, a step
of the thrust to the 1-D solver. One case is left alone: where the vertical axis alone sets
the initial ramp's duration dT (below), a larger J_z would shorten it and move the horizontal
bounds the peak came from, so that plan keeps the allocation's J_z.

Thrust rate (every mode). Nothing above limits how fast ||f|| changes; in the thesis' model the
thrust is an input. The motors follow it with a lag, so ``thrust_rate_max`` bounds |d||f||/dt| =
|f . f_dot| / ||f|| <= ||f_dot|| <= sqrt(J_x^2 + J_y^2 + J_z^2): every allocation is scaled down,
if needed, until that norm is within it (a smaller jerk keeps every bound above).

Initial acceleration (Eqs. (35)-(39)). The per-axis acceleration bounds start at the initial
acceleration and ramp to their steady values. This module uses the *constant-time* ramp of the
paper's Appendix A for every axis: all bounds move linearly, together, from b0 = (|x0''|, |y0''|,
z0'' + g) to B = (x''max, y''max, z''max + g) over one duration dT, and stay at B afterwards.
Feasibility has a one-line proof: the bound vector travels on the segment from b0 to B; both ends
lie in the ball ||.|| <= a_max (||b0|| = a0 <= a_max, ||B|| = a_max by Eq. (34)) and the ball is
convex, so every box the bounds describe lies inside it, hence ||f|| <= a_max (Eq. (14)). The
falling bounds need |slope| <= J, so dT = max_i (b0_i - B_i)^+ / J_i: zero, i.e. no ramp at all,
whenever every axis starts within its steady bound. This is less conservative than Eqs. (37)-(39)
(which use dT0 = max_i |a_i0| / J of Eq. (38) and let the falling bounds drop at the full jerk),
and it corrects one case of theirs: Eq. (37) starts the vertical bound at |z0''|, which for
z0'' < 0 puts (|x0''|, |y0''|, |z0''| + g) outside the thrust ball (the proof's Eq. (73) assumes
z0'' >= 0). Here the vertical upper bound starts at max(z0'', 0), lowered if needed to keep b0 in
the ball; it never starts below z0'' because a0 <= a_max.

Initial attitude (Eq. (35) and the condition below it): the initial vertical acceleration must
satisfy z0'' >= zdd_min. :func:`decouple` raises :class:`InitialStateError` naming the violated
bound; the generator instead lowers zdd_min to z0'' (still >= a_min - g whenever the initial
thrust is admissible), which keeps every guarantee above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np
from .jit import njit

from protocol.frames import GRAVITY

from .axis import AccelBound


class InitialStateError(ValueError):
    """The initial state cannot start a feasible decoupled plan; the message names the bound."""


class JerkBound(str, Enum):
    """How the per-axis jerk bound is derived from the body-rate limit."""

    PAPER = "paper"  #: Paper II, Eq. (30): (zdd_min + g) omega / sqrt(12)
    TIGHT = "tight"  #: projection bound: (zdd_min + g) omega / sqrt(3)
    VERIFIED = "verified"  #: capped's allocations under peak's proofs, raised while the verifier passes the plan
    SPLIT = "split"  #: tight, or a horizontal/vertical split of the rate budget (module docstring)
    CAPPED = "capped"  #: split, and splits whose proof caps the horizontal thrust (module docstring)
    PEAK = "peak"  #: split's shares under the joint bound, on the plan's own cap (module docstring)


@dataclass(frozen=True)
class VehicleLimits:
    """Input limits of Paper II Eqs. (2)-(5), mass-normalised thrust in m/s^2, rates in rad/s."""

    a_min: float = 1.0
    a_max: float = 20.0
    omega_xy_max: float = 10.0
    omega_z_max: float = 3.0
    g: float = GRAVITY
    #: |d thrust / dt| the motors can follow [m/s^3]; inf: the thrust is an input (the thesis' model)
    thrust_rate_max: float = math.inf

    def __post_init__(self) -> None:
        for name in ("a_min", "a_max", "omega_xy_max", "omega_z_max", "g"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
        if not self.thrust_rate_max > 0:  # also refuses nan
            raise ValueError(f"thrust_rate_max must be > 0 (inf: no limit), got {self.thrust_rate_max}")
        if self.a_min <= 0:
            raise ValueError(f"a_min must be > 0 (fixed-pitch rotors, Eq. (5)), got {self.a_min}")
        if self.a_min >= self.a_max:
            raise ValueError(f"a_min must be < a_max, got a_min={self.a_min} a_max={self.a_max}")
        if not self.a_min < self.g < self.a_max:
            raise ValueError(f"need a_min < g < a_max to hover, got g={self.g}")
        if self.omega_xy_max <= 0 or self.omega_z_max <= 0:
            raise ValueError(f"omega limits must be > 0, got omega_xy_max={self.omega_xy_max} "
                             f"omega_z_max={self.omega_z_max}")

    @property
    def zdd_min_range(self) -> tuple[float, float]:
        """Admissible zdd_min: [a_min - g (Eq. (21)), 0) (a plan must be able to end at rest)."""
        return self.a_min - self.g, 0.0


def jerk_limit(limits: VehicleLimits, zdd_min, mode: JerkBound | str):
    """Per-axis jerk bound for ``zdd_min`` (a float or an array; see the module docstring for the
    proof), within the thrust rate: sqrt(3) J <= thrust_rate_max. ``peak`` and ``verified`` bound
    the equal allocation jointly too (:data:`EQUAL_RATE_FACTOR`)."""
    mode = JerkBound(mode)
    divisor = math.sqrt(12.0) if mode is JerkBound.PAPER else EQUAL_RATE_FACTOR if mode in JOINT_MODES \
        else math.sqrt(3.0)
    bound, cap = (zdd_min + limits.g) * limits.omega_xy_max / divisor, limits.thrust_rate_max / math.sqrt(3.0)
    return np.minimum(bound, cap) if isinstance(bound, np.ndarray) else min(bound, cap)


#: the modes whose allocations are under the joint bound, each vertical jerk raised to the plan's
#: own horizontal peak (module docstring)
JOINT_MODES = (JerkBound.PEAK, JerkBound.VERIFIED)
#: (beta, H) of the split jerk bound: the vertical axis' share of the rate budget and the cap on
#: ||f_h|| [m/s^2] its proof needs (inf: none)
SPLIT_ALLOCATIONS = tuple((beta, math.inf) for beta in (0.05, 0.15, 0.3, 0.5, 0.7, 0.85))
#: ``capped`` adds shares for climbs and descents, whose horizontal axes need little thrust
CAPPED_ALLOCATIONS = SPLIT_ALLOCATIONS + tuple((0.85, cap) for cap in (0.05, 0.3, 1.0))


def split_allocations(mode: JerkBound | str) -> tuple[tuple[float, float], ...]:
    """The (beta, H) pairs a jerk mode's proven search tries besides the equal bound (``verified``
    searches ``capped``'s as ``peak`` does its own, then raises the best)."""
    return {JerkBound.SPLIT: SPLIT_ALLOCATIONS, JerkBound.CAPPED: CAPPED_ALLOCATIONS,
            JerkBound.VERIFIED: CAPPED_ALLOCATIONS, JerkBound.PEAK: SPLIT_ALLOCATIONS}.get(JerkBound(mode), ())


@njit(cache=True, nogil=True, error_model="numpy")
def _turning_factor(cap, floor):
    """c(H): the most a vertical jerk turns the thrust, per unit, where ||f_h|| <= ``cap`` and
    f_z >= ``floor`` (module docstring, the split jerk bound)."""
    return cap / (cap * cap + floor * floor) if cap < floor else 0.5 / floor


#: [m/s^3] the most a vertical jerk is raised to where the plan's horizontal thrust peak falls
#: to zero (module docstring, "the plan's own cap"): to the 1-D solver, a step of the thrust
#: (20 m/s^2 in 20 us); the motors' own limit is ``thrust_rate_max``
JERK_CEILING = 1e6


@njit(cache=True, nogil=True, error_model="numpy")
def vertical_jerk(g, omega_xy_max, thrust_rate_max, zdd_min, horizontal_jerk, peak):
    """The largest J_z the split or the joint bound proves beside |j_x|, |j_y| <=
    ``horizontal_jerk`` where ||f_h|| never exceeds ``peak`` (inf: anything), within the thrust
    rate and :data:`JERK_CEILING` (module docstring, "the plan's own cap"); the joint one only
    where it peaks at the cap. With no horizontal thrust at all, J_z turns nothing."""
    floor = zdd_min + g
    rate_room = np.sqrt(max(thrust_rate_max * thrust_rate_max - 2.0 * horizontal_jerk * horizontal_jerk, 0.0))
    ceiling = min(rate_room, JERK_CEILING)
    if peak <= 0.0:
        return ceiling
    left = max(omega_xy_max - np.sqrt(2.0) * horizontal_jerk / floor, 0.0)  # the split bound's share
    vertical = left / _turning_factor(peak, floor) if left > 0.0 else 0.0  # inf where c(H) underflows
    reach, horizontal = peak / floor, np.sqrt(2.0) * horizontal_jerk
    room = (omega_xy_max * floor / horizontal) * (1.0 + reach * reach) if horizontal > 0.0 else np.inf
    if vertical < ceiling and reach > 0.0 and room > reach and np.isfinite(room):
        ratio = (np.sqrt(room * room - reach * reach) - 1.0) / reach
        if _rate_slope(reach, ratio) <= 0.0:  # G still rises at the cap, so peaks there
            vertical = max(vertical, ratio * horizontal)
    return min(vertical, ceiling)


@dataclass(frozen=True)
class JerkAllocation:
    """Per-axis jerk bounds (x, y, z) and the cap on the horizontal thrust ||f_h|| [m/s^2] that
    their proof of feasibility needs (inf: none)."""

    jerks: np.ndarray
    horizontal_cap: float = math.inf


@njit(cache=True, nogil=True, error_model="numpy")
def _rate_slope(t, ratio):
    """(1 + r^2) t^3 + 3 r t^2 + (1 - r^2) t - r: negative where the joint bound's G(t) rises
    (module docstring, "the joint bound"), positive where it falls."""
    return (((1.0 + ratio * ratio) * t + 3.0 * ratio) * t + 1.0 - ratio * ratio) * t - ratio


@njit(cache=True, nogil=True, error_model="numpy")
def rate_factor(ratio, reach):
    """max over t in [0, ``reach``] of sqrt(G(t)), G(t) = ((1 + r t)^2 + t^2) / (1 + t^2)^2 with
    r = ``ratio``: the body rate times F / ||j_h|| at most, where |j_z| <= r ||j_h|| and ||f_h||
    <= reach F (module docstring, "the joint bound"). G peaks where :func:`_rate_slope` changes
    sign, once in (0, 1). That cubic is convex for t >= 0, so Newton's method from t = 1 falls
    monotonically to its root, to rounding, in a few steps (50 bisections took ten times as
    long, most of ``peak``'s candidate bounds); an error e in the root moves the peak by e^2."""
    root = 0.0
    if ratio > 0.0:
        root, cubic = 1.0, 1.0 + ratio * ratio
        for _ in range(64):
            value = _rate_slope(root, ratio)
            if not value > 0.0:
                break
            step = value / ((3.0 * cubic * root + 6.0 * ratio) * root + 1.0 - ratio * ratio)
            if not root - step < root:
                break
            root -= step
    t = min(reach, root)
    return np.sqrt(((1.0 + ratio * t) ** 2 + t * t)) / (1.0 + t * t)


#: the equal allocation's rate factor: sqrt(2) rate_factor(1 / sqrt(2), inf) = 1.639 against the
#: projection bound's sqrt(3) (module docstring, "the joint bound")
EQUAL_RATE_FACTOR = math.sqrt(2.0) * rate_factor(1.0 / math.sqrt(2.0), math.inf)


@njit(cache=True, nogil=True, error_model="numpy")
def split_jerks(g, omega_xy_max, thrust_rate_max, zdd_min, beta, cap, joint):
    """(J_h, J_z) of the split bound for share ``beta`` and cap ``cap`` (module docstring), with
    ``joint`` raised along the same direction to the joint bound, scaled into the thrust rate."""
    floor = zdd_min + g
    horizontal = (1.0 - beta) * floor * omega_xy_max / np.sqrt(2.0)
    vertical = beta * omega_xy_max / _turning_factor(cap, floor)
    if joint:
        raised = omega_xy_max * floor / (np.sqrt(2.0) * horizontal
                                         * rate_factor(vertical / (np.sqrt(2.0) * horizontal), cap / floor))
        horizontal, vertical = horizontal * raised, vertical * raised
    scale = min(1.0, thrust_rate_max / np.sqrt(2.0 * horizontal * horizontal + vertical * vertical))
    return horizontal * scale, vertical * scale


@njit(cache=True, nogil=True, error_model="numpy")
def alpha_z_floor(a_max, g, cap):
    """The least alpha_z whose steady horizontal bound sqrt(a_max^2 - (z''max + g)^2) is within
    ``cap`` (Eqs. (32)-(34)); 0 for a cap the whole thrust cannot reach."""
    if cap * cap >= a_max * a_max - g * g:
        return 0.0
    return (np.sqrt(a_max * a_max - cap * cap) - g) / (a_max - g)


def jerk_allocations(limits: VehicleLimits, zdd_min: float, mode: JerkBound | str) -> list[JerkAllocation]:
    """The allocations the search tries for ``zdd_min``: the equal bound of :func:`jerk_limit`,
    and each (share, cap) of :func:`split_allocations` (module docstring)."""
    out = [JerkAllocation(np.full(3, jerk_limit(limits, zdd_min, mode)))]
    for beta, cap in split_allocations(mode):
        horizontal, vertical = split_jerks(limits.g, limits.omega_xy_max, limits.thrust_rate_max,
                                           zdd_min, beta, cap, JerkBound(mode) in JOINT_MODES)
        out.append(JerkAllocation(np.array([horizontal, horizontal, vertical]), cap))
    return out


@dataclass(frozen=True)
class DecouplingParams:
    """alpha_x, alpha_z in (0, 1) (Eqs. (32)-(33)) and zdd_min (Eq. (20))."""

    alpha_x: float
    alpha_z: float
    zdd_min: float


@dataclass(frozen=True)
class AxisLimits:
    """What one decoupled axis may do: |jerk| <= jerk, lower(t) <= acc <= upper(t)."""

    jerk: float
    lower: AccelBound
    upper: AccelBound


@njit(cache=True, nogil=True, error_model="numpy")
def steady_bounds(a_max, g, alpha_x, alpha_z):
    """(x''max, y''max, z''max) of Eqs. (32)-(34)."""
    z_max = alpha_z * (a_max - g)
    horizontal = np.sqrt(max(a_max * a_max - (z_max + g) ** 2, 0.0))
    x_max = alpha_x * horizontal
    y_max = np.sqrt(max(horizontal * horizontal - x_max * x_max, 0.0))
    return x_max, y_max, z_max


@njit(cache=True, nogil=True, error_model="numpy")
def axis_bound_table(a_max, g, alpha_x, alpha_z, zdd_min, acc0, jerks, out):
    """Fill ``out`` (3, 6) with [lo_start, lo_steady, lo_ramp, hi_start, hi_steady, hi_ramp] per axis.

    Returns 0, or a negative code when the initial state admits no decoupled plan:
    -1: z0'' < zdd_min (Eq. (35)); -2: no admissible start of the vertical upper bound.
    """
    x_max, y_max, z_max = steady_bounds(a_max, g, alpha_x, alpha_z)
    x0, y0, z0 = abs(acc0[0]), abs(acc0[1]), acc0[2]
    if z0 < zdd_min:
        return -1
    room = a_max * a_max - x0 * x0 - y0 * y0
    # Never below z0'' (a0 <= a_max guarantees that up to rounding).
    z_start = max(min(max(z0, 0.0), np.sqrt(max(room, 0.0)) - g), z0)
    if z_start < 0.0 or room < 0.0:
        return -2
    ramp = max((x0 - x_max) / jerks[0], (y0 - y_max) / jerks[1], (z_start - z_max) / jerks[2], 0.0)
    starts = (x0, y0, z_start)
    steadies = (x_max, y_max, z_max)
    for i in range(3):
        out[i, 3], out[i, 4], out[i, 5] = starts[i], steadies[i], ramp
        if i < 2:
            out[i, 0], out[i, 1], out[i, 2] = -starts[i], -steadies[i], ramp
        else:
            out[i, 0], out[i, 1], out[i, 2] = zdd_min, zdd_min, 0.0
    return 0


def initial_thrust(acc0: np.ndarray, g: float) -> float:
    """Mass-normalised thrust a0 that produces the initial acceleration (Eq. (35))."""
    x, y, z = (float(v) for v in acc0)
    return math.sqrt(x * x + y * y + (z + g) ** 2)


def check_initial_state(limits: VehicleLimits, acc0: np.ndarray) -> None:
    """Raise :class:`InitialStateError` unless the initial thrust is within [a_min, a_max]."""
    acc0 = np.asarray(acc0, dtype=float)
    if acc0.shape != (3,) or not all(map(math.isfinite, acc0.tolist())):
        raise InitialStateError(f"initial acceleration must be 3 finite numbers, got {acc0}")
    a0 = initial_thrust(acc0, limits.g)
    if not limits.a_min * (1 - 1e-9) <= a0 <= limits.a_max * (1 + 1e-9):
        raise InitialStateError(f"initial thrust a0={a0:.6g} m/s^2 (from the initial acceleration) "
                                f"outside [a_min={limits.a_min}, a_max={limits.a_max}] (Eq. (5))")
    if acc0[2] < limits.a_min - limits.g:
        raise InitialStateError(f"initial vertical acceleration {acc0[2]:.6g} m/s^2 below "
                                f"a_min - g = {limits.a_min - limits.g:.6g}: the initial attitude is "
                                f"tilted too far for any zdd_min (Eqs. (21), (35))")


def decouple(limits: VehicleLimits, params: DecouplingParams, acc0, jerks) -> tuple[AxisLimits, ...]:
    """Per-axis limits for the planning-frame initial acceleration ``acc0`` and jerk bounds ``jerks``."""
    acc0 = np.asarray(acc0, dtype=float)
    check_initial_state(limits, acc0)
    lo, hi = limits.zdd_min_range
    if not lo <= params.zdd_min < hi:
        raise ValueError(f"zdd_min={params.zdd_min} outside [a_min - g, 0) = [{lo:.4g}, 0)")
    for name in ("alpha_x", "alpha_z"):
        if not 0.0 < getattr(params, name) < 1.0:
            raise ValueError(f"{name} must be in (0, 1), got {getattr(params, name)}")
    table = np.empty((3, 6))
    code = axis_bound_table(limits.a_max, limits.g, params.alpha_x, params.alpha_z, params.zdd_min,
                            acc0, np.asarray(jerks, dtype=float), table)
    if code == -1:
        raise InitialStateError(f"initial vertical acceleration {acc0[2]:.6g} m/s^2 below "
                                f"zdd_min={params.zdd_min:.6g} (Paper II, condition below Eq. (35))")
    if code == -2:
        raise InitialStateError("initial horizontal acceleration leaves no vertical thrust margin "
                                f"below a_max={limits.a_max} (Eq. (14))")
    return tuple(AxisLimits(float(jerks[i]), AccelBound(*table[i, 0:3]), AccelBound(*table[i, 3:6]))
                 for i in range(3))
