"""Pontryagin's minimum principle for Paper I's model: structure, costates, refinement, certificate.

With H = 1 + p.f (Eq. (14)) the costates p1..p4 are affine in time with constants c (Eq. (17));
p5 = Phi_R, the rate's switching function, obeys Eq. (18). The rate is bang-singular (Eq. (24)):
+1 while Phi_R < 0, -1 while Phi_R > 0, and on a singular arc (Phi_R = 0) it follows the pitch
theta = arctan(p2 / p4) of Eq. (22). The thrust is bang-bang on Phi_T = p2 sin theta +
p4 cos theta (Eq. (30)). A maneuver is then a :class:`Switching`: the sequence of rate arcs with
their durations and the thrust's switching times, which, with c, fixes everything.

Issue 12's steps 2-4, after the direct method (:mod:`.direct`):

2. :func:`read_structure` reads the arcs and switches off the direct solution's grid;
3. :func:`extract_costates` finds c by least squares on the conditions of Eqs. (47)-(57) and
   (63)-(68): Phi_R = 0 at every rate switch and singular-arc edge (in the numerator form of
   H = 0, Eq. (49)), Phi_R's integral across each arc (Eqs. (50)-(52)), Phi_R's derivative zero
   on singular arcs (Eq. (65), here at both edges and the middle), Phi_T = 0 at every thrust
   switch (Eq. (53));
4. :func:`refine` solves the boundary value problem of Eq. (31) as one nonlinear least-squares
   problem in the arc durations, the thrust switches and c (Eq. (69)'s P_res + C_res, solved by
   scipy's trust-region least squares instead of a simplex), and :func:`certify` checks the
   answer against Eqs. (15), (24) and (30) on a dense grid. Where a switching law is broken,
   :func:`repairs` proposes structures with a pulse of the other input there, and
   :func:`simplifications` the structure without an arc or pulse that shrank to nothing.

Integration is exact up to quadrature: on each piece between switches the pitch is known in
closed form (a ramp on a bang arc, Eq. (22) on a singular one), so velocities and positions are
integrals of u_T sin theta and u_T cos theta - 1, taken by Gauss-Legendre quadrature.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np
from scipy.optimize import least_squares

from .direct import DirectSolution
from .model import Vehicle2D

QUADRATURE_NODES = 24
_XI, _OMEGA = np.polynomial.legendre.leggauss(QUADRATURE_NODES)
BANG_THRESHOLD = 0.9  #: a direct solution's |u_R| above this is read as a bang arc
STEADY_THRESHOLD = 1e-4  #: a singular run with |u_R| below this throughout is read as steady


class RateArc(Enum):
    """An arc of the pitch rate, Eq. (24)."""

    POSITIVE = "+"  #: u_R = +1 (Phi_R < 0)
    NEGATIVE = "-"  #: u_R = -1 (Phi_R > 0)
    SINGULAR = "s"  #: Phi_R = 0, u_R of Eq. (23)
    #: a singular arc on which the line of (p4, p2) passes through the origin: Eq. (23)'s numerator
    #: c2 c3 - c1 c4 is zero and the pitch stays constant (every vertical move without a flip).
    #: Read as a kind of its own because arbitrarily close costates swing the pitch by pi.
    STEADY = "0"

    @property
    def singular(self) -> bool:
        return self in (RateArc.SINGULAR, RateArc.STEADY)

    @property
    def rate(self) -> float:
        """u_R on a bang or steady arc."""
        return {"+": 1.0, "-": -1.0, "0": 0.0}[self.value]


@dataclass(frozen=True)
class Switching:
    """A maneuver's structure and timing, non-dimensional: everything but the costates."""

    arcs: tuple[RateArc, ...]
    durations: np.ndarray  #: one per rate arc
    thrust_high_first: bool  #: u_T(0) at its upper bound
    thrust_switches: np.ndarray  #: sorted, within [0, duration]

    @property
    def duration(self) -> float:
        return float(np.sum(self.durations))

    @property
    def arc_edges(self) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(self.durations)])

    def thrust_high(self, t: float) -> bool:
        return self.thrust_high_first ^ (int(np.searchsorted(self.thrust_switches, t, side="right")) % 2 == 1)


@dataclass(frozen=True)
class Piece:
    """An interval with one rate arc and one thrust level."""

    start: float
    end: float
    arc: RateArc
    thrust: float
    arc_index: int  #: which of the switching's rate arcs


def pieces(switching: Switching, thrust_bounds: tuple[float, float]) -> list[Piece]:
    lo, hi = thrust_bounds
    edges = switching.arc_edges
    T = edges[-1]
    cuts = np.unique(np.concatenate([edges, np.clip(switching.thrust_switches, 0.0, T)]))
    out = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        if b - a <= 0.0:
            continue
        mid = 0.5 * (a + b)
        index = min(int(np.searchsorted(edges, mid, side="right")) - 1, len(switching.arcs) - 1)
        out.append(Piece(float(a), float(b), switching.arcs[index], hi if switching.thrust_high(mid) else lo, index))
    return out


def _p2_p4(c: np.ndarray, t):
    return c[1] - c[0] * t, c[3] - c[2] * t


def pitch_on(piece: Piece, theta_start: float, c: np.ndarray, t):
    """The pitch at times ``t`` within ``piece``, from its value at the piece's start."""
    if piece.arc is not RateArc.SINGULAR:
        return theta_start + piece.arc.rate * (t - piece.start)
    p2a, p4a = _p2_p4(c, piece.start)
    p2, p4 = _p2_p4(c, t)
    return theta_start + np.arctan2(p4a * p2 - p2a * p4, p4a * p4 + p2a * p2)  # Eq. (22), continued


def singular_rate(c: np.ndarray, t):
    """Eq. (23): the pitch rate on a singular arc."""
    p2, p4 = _p2_p4(c, t)
    return (c[1] * c[2] - c[0] * c[3]) / (p2 ** 2 + p4 ** 2)


def _g(t, state, thrust):
    """H = 1 + g.c + Phi_R u_R (Eq. (14) with Eq. (17))."""
    s, co = math.sin(state[4]), math.cos(state[4])
    return np.array([state[1] - t * thrust * s, thrust * s, state[3] - t * (thrust * co - 1.0), thrust * co - 1.0])


def _h(t, theta, thrust):
    """Phi_R' = h.c (Eq. (31)'s last row)."""
    s, co = np.sin(theta), np.cos(theta)
    return np.array([t * thrust * co, -thrust * co, -t * thrust * s, thrust * s])


def _k(t, theta):
    """Phi_T = k.c (Eq. (54))."""
    s, co = math.sin(theta), math.cos(theta)
    return np.array([-t * s, s, -t * co, co])


def switching_function_thrust(c, t, theta):
    p2, p4 = _p2_p4(c, t)
    return p2 * np.sin(theta) + p4 * np.cos(theta)


@dataclass
class TrajectoryView:
    """What the costate conditions need of a trajectory, from the direct grid or from exact
    propagation: states at the rate arcs' edges, Phi_R''s integrand integrated over each arc,
    pitch on the singular arcs and at the thrust switches."""

    edges: np.ndarray
    edge_states: list
    edge_thrusts: list  #: u_T just after each edge (before the last)
    arc_integrals: list  #: integral of h over each arc
    singular_points: list = field(default_factory=list)  #: (t, theta, u_T)
    thrust_points: list = field(default_factory=list)  #: (t, theta)


def conditions(arcs: tuple[RateArc, ...], view: TrajectoryView) -> tuple[np.ndarray, np.ndarray]:
    """The linear conditions A c = r on the costates (Eqs. (47)-(57), (63)-(68))."""
    rows, rhs = [], []
    P = len(arcs)
    # Phi_R at each arc edge as alpha + beta.c: zero inside, from H = 0 (Eq. (49)) at t = 0 and T
    # when the arc there is a bang arc.
    alpha, beta = np.zeros(P + 1), np.zeros((P + 1, 4))
    for i in range(P + 1):
        g = _g(view.edges[i], view.edge_states[i], view.edge_thrusts[i])
        arc = arcs[0] if i == 0 else arcs[-1] if i == P else None
        if arc is not None and not arc.singular:
            alpha[i], beta[i] = -1.0 / arc.rate, -g / arc.rate
        else:  # Phi_R = 0 here: H = 0 gives g.c = -1
            rows.append(g)
            rhs.append(-1.0)
    for j in range(P):  # Eqs. (50)-(52), (64)
        rows.append(beta[j + 1] - beta[j] - view.arc_integrals[j])
        rhs.append(alpha[j] - alpha[j + 1])
    for t, theta, thrust in view.singular_points:  # Eq. (65)
        rows.append(_h(t, theta, thrust))
        rhs.append(0.0)
    for t, theta in view.thrust_points:  # Eq. (53)
        rows.append(_k(t, theta))
        rhs.append(0.0)
    return np.array(rows), np.array(rhs)


def phi_r_start(arcs, view: TrajectoryView, c: np.ndarray) -> float:
    """Phi_R(0) from H = 0 (Eq. (49)), zero on a singular start."""
    if arcs[0].singular:
        return 0.0
    return -(1.0 + _g(0.0, view.edge_states[0], view.edge_thrusts[0]) @ c) / arcs[0].rate


# -- step 2: the structure of a direct solution --------------------------------------------------

_BANG = {1: RateArc.POSITIVE, -1: RateArc.NEGATIVE}


def read_structure(direct: DirectSolution, vehicle: Vehicle2D) -> Switching:
    """Rate arcs and thrust switches off the direct solution's grid, each switch placed within
    its grid interval so that the interval's mean input is kept."""
    lo, hi = vehicle.thrust_bounds
    N = len(direct.rates)
    dt = direct.duration / N
    high = (direct.thrusts - lo) / (hi - lo)
    level = high >= 0.5
    switches = []
    for k in range(1, N):
        if level[k] != level[k - 1]:
            at_high = (high[k - 1] + high[k]) * dt
            switches.append(k * dt - dt + at_high if level[k - 1] else (k + 1) * dt - at_high)
    return Switching(*_rate_arcs(direct.rates, dt), bool(level[0]), np.array(switches))


def _rate_arcs(rates: np.ndarray, dt: float) -> tuple[tuple[RateArc, ...], np.ndarray]:
    kinds = np.where(rates >= BANG_THRESHOLD, 1, np.where(rates <= -BANG_THRESHOLD, -1, 0))
    runs = []  # [kind, rates of the run]
    for kind, rate in zip(kinds, rates):
        if runs and runs[-1][0] == kind:
            runs[-1][1].append(rate)
        else:
            runs.append([int(kind), [rate]])
    items = []  # (kind, duration, rates): a bang interval blended into a singular arc split off
    for kind, rs in runs:
        if kind or len(rs) < 3:
            items.append((kind, len(rs) * dt, rs))
            continue
        lead, trail = rs[0], rs[-1]
        split_lead = abs(lead) > 0.25 and abs(lead) > 3 * abs(rs[1])
        split_trail = abs(trail) > 0.25 and abs(trail) > 3 * abs(rs[-2])
        body = rs[int(split_lead):len(rs) - int(split_trail)]
        body_duration = (len(body) + (1 - abs(lead)) * split_lead + (1 - abs(trail)) * split_trail) * dt
        if split_lead:
            items.append((int(np.sign(lead)), abs(lead) * dt, []))
        items.append((0, body_duration, body))
        if split_trail:
            items.append((int(np.sign(trail)), abs(trail) * dt, []))
    arcs, durations = [], []
    for i, (kind, duration, rs) in enumerate(items):
        if kind == 0 and len(rs) <= 2 and 0 < i < len(items) - 1 and items[i - 1][0] == -items[i + 1][0] != 0:
            before = items[i - 1][0]  # a blend of two opposite bang arcs: the switch within it
            first = 0.5 * (duration + before * float(np.sum(rs)) * dt)
            durations[-1] += first
            items[i + 1] = (items[i + 1][0], items[i + 1][1] + duration - first, items[i + 1][2])
            continue
        arc = _BANG[kind] if kind else RateArc.STEADY if np.max(np.abs(rs)) < STEADY_THRESHOLD \
            else RateArc.SINGULAR
        if arcs and arcs[-1] is arc:
            durations[-1] += duration
        else:
            arcs.append(arc)
            durations.append(duration)
    return tuple(arcs), np.array(durations)


def grid_view(direct: DirectSolution, switching: Switching, vehicle: Vehicle2D,
              refine: int = 20) -> TrajectoryView:
    """The conditions' view of the direct solution: its node states interpolated."""
    lo, hi = vehicle.thrust_bounds
    t_nodes = direct.times
    t = np.linspace(0.0, direct.duration, (len(t_nodes) - 1) * refine + 1)
    states = np.column_stack([np.interp(t, t_nodes, direct.states[:, i]) for i in range(5)])
    thrust = np.array([hi if switching.thrust_high(ti) else lo for ti in t])
    h = _h(t, states[:, 4], thrust)  # (4, n)
    cumulative = np.concatenate([np.zeros((4, 1)), np.cumsum(0.5 * (h[:, 1:] + h[:, :-1]) * np.diff(t), axis=1)], axis=1)
    edges = switching.arc_edges * (direct.duration / switching.duration)

    def at(time):
        return np.array([np.interp(time, t, states[:, i]) for i in range(5)])

    def integral(time):
        return np.array([np.interp(time, t, cumulative[i]) for i in range(4)])

    view = TrajectoryView(edges, [at(e) for e in edges],
                          [hi if switching.thrust_high(min(e, edges[-1] * (1 - 1e-12))) else lo for e in edges],
                          [integral(b) - integral(a) for a, b in zip(edges[:-1], edges[1:])])
    for arc, a, b in zip(switching.arcs, edges[:-1], edges[1:]):
        if arc.singular:
            for ti in (a, 0.5 * (a + b), b):
                view.singular_points.append((ti, at(ti)[4], hi if switching.thrust_high(ti) else lo))
    view.thrust_points = [(ts, at(ts)[4]) for ts in switching.thrust_switches]
    return view


def extract_costates(arcs, view: TrajectoryView) -> tuple[np.ndarray, float]:
    """Eq. (57): c by least squares; the largest residual of A c = r."""
    A, r = conditions(arcs, view)
    c = np.linalg.lstsq(A, r, rcond=None)[0]
    return c, float(np.max(np.abs(A @ c - r)))


# -- exact propagation ---------------------------------------------------------------------------

@dataclass
class Propagation:
    """A switching and c integrated from a start state."""

    view: TrajectoryView
    final: np.ndarray
    pieces: list
    piece_starts: list  #: the state at each piece's start


def _advance(piece: Piece, a: float, b: float, state: np.ndarray, theta_piece_start: float, c):
    """The state at ``b`` from the state at ``a`` (both within ``piece``), and h's integral."""
    D = b - a
    s = a + 0.5 * D * (_XI + 1.0)
    w = 0.5 * D * _OMEGA
    theta = pitch_on(piece, theta_piece_start, c, s)
    ax, az = piece.thrust * np.sin(theta), piece.thrust * np.cos(theta) - 1.0
    out = np.array([state[0] + state[1] * D + w @ ((b - s) * ax), state[1] + w @ ax,
                    state[2] + state[3] * D + w @ ((b - s) * az), state[3] + w @ az,
                    float(pitch_on(piece, theta_piece_start, c, b))])
    return out, _h(s, theta, piece.thrust) @ w


def propagate(switching: Switching, c: np.ndarray, start: np.ndarray, vehicle: Vehicle2D) -> Propagation:
    ps = pieces(switching, vehicle.thrust_bounds)
    edges = switching.arc_edges
    lo, hi = vehicle.thrust_bounds
    T = edges[-1]
    state = np.asarray(start, float)
    starts, integrals = [], np.zeros((len(switching.arcs), 4))
    for piece in ps:
        starts.append(state)
        state, integral = _advance(piece, piece.start, piece.end, state, state[4], c)
        integrals[piece.arc_index] += integral

    def state_at(t: float) -> np.ndarray:
        for piece, s0 in zip(ps, starts):
            if t <= piece.end:
                return _advance(piece, piece.start, t, s0, s0[4], c)[0] if t > piece.start else s0
        return state

    def thrust_at(t: float) -> float:
        return hi if switching.thrust_high(min(t, T * (1 - 1e-12))) else lo

    edge_states = [state_at(e) for e in edges]
    view = TrajectoryView(edges, edge_states, [thrust_at(e) for e in edges], list(integrals))
    for arc, a, b in zip(switching.arcs, edges[:-1], edges[1:]):
        if arc.singular:  # Eq. (65) at both edges and the middle
            for t in (a, 0.5 * (a + b), b):
                view.singular_points.append((t, state_at(t)[4], thrust_at(t)))
    view.thrust_points = [(ts, state_at(min(ts, T))[4]) for ts in switching.thrust_switches]
    return Propagation(view, state, ps, starts)


# -- step 4: refinement and certificate ----------------------------------------------------------

def _unpack(z: np.ndarray, template: Switching) -> tuple[Switching, np.ndarray]:
    P, M = len(template.arcs), len(template.thrust_switches)
    switching = replace(template, durations=np.maximum(z[:P], 0.0), thrust_switches=np.sort(z[P:P + M]))
    return switching, z[P + M:]


def refine(switching: Switching, c: np.ndarray, start: np.ndarray, end: np.ndarray,
           vehicle: Vehicle2D, max_nfev: int = 100) -> tuple[Switching, np.ndarray]:
    """Eq. (69): the durations, thrust switches and c that zero the final-state error and the
    conditions together."""
    z0 = np.concatenate([switching.durations, switching.thrust_switches, c])
    P, M = len(switching.arcs), len(switching.thrust_switches)

    def residual(z):
        sw, cz = _unpack(z, switching)
        prop = propagate(sw, cz, start, vehicle)
        A, r = conditions(sw.arcs, prop.view)
        error = prop.final - end
        return np.concatenate([error, A @ cz - r])

    lower = np.concatenate([np.zeros(P + M), np.full(4, -np.inf)])
    result = least_squares(residual, z0, bounds=(lower, np.full(P + M + 4, np.inf)), xtol=1e-15,
                           ftol=1e-15, gtol=1e-15, max_nfev=max_nfev, x_scale="jac")
    return _unpack(result.x, switching)


@dataclass(frozen=True)
class Certificate:
    """How far a maneuver is from satisfying the minimum principle; all non-dimensional but the
    final state's, which is in SI units (m, m/s, rad)."""

    final_position: float
    final_velocity: float
    final_pitch: float
    conditions: float  #: largest |A c - r|
    hamiltonian: float  #: largest |H| on the dense grid (Eq. (15))
    rate_law: float  #: largest violation of Eq. (24)
    thrust_law: float  #: largest violation of Eq. (30)
    singular_rate: float  #: largest |u_R| beyond 1 on a singular arc

    TOLERANCE = {"final_position": 1e-6, "final_velocity": 1e-6, "final_pitch": 1e-6,
                 "conditions": 1e-6, "hamiltonian": 1e-6, "rate_law": 1e-6, "thrust_law": 1e-6,
                 "singular_rate": 1e-6}

    @property
    def failures(self) -> list[str]:
        return [name for name, tol in self.TOLERANCE.items() if not getattr(self, name) <= tol]

    @property
    def certified(self) -> bool:
        return not self.failures

    @property
    def total(self) -> float:
        """The residuals in units of their tolerances, summed: which of two is closer."""
        return sum(getattr(self, name) / tol for name, tol in self.TOLERANCE.items())

    def as_dict(self) -> dict:
        return {name: getattr(self, name) for name in self.TOLERANCE}


@dataclass
class Samples:
    """A maneuver on a grid, non-dimensional: times, states, inputs, switching functions, H."""

    t: np.ndarray
    states: np.ndarray
    rate: np.ndarray
    thrust: np.ndarray
    phi_r: np.ndarray
    phi_t: np.ndarray
    hamiltonian: np.ndarray
    arc: list


def sample(switching: Switching, c: np.ndarray, start: np.ndarray, vehicle: Vehicle2D,
           per_piece: int = 40, dt: float | None = None) -> Samples:
    """The maneuver at ``per_piece`` points in every piece (or every ``dt``, at least 2 per piece),
    with Phi_R integrated from Eq. (49)'s value at t = 0."""
    return _sample(switching, c, propagate(switching, c, start, vehicle), per_piece, dt)


def _sample(switching: Switching, c: np.ndarray, prop: Propagation, per_piece: int = 40,
            dt: float | None = None) -> Samples:
    phi = phi_r_start(switching.arcs, prop.view, c)
    t_all, s_all, r_all, u_all, f_all, arcs = [], [], [], [], [], []
    for piece, state0 in zip(prop.pieces, prop.piece_starts):
        n = per_piece if dt is None else max(2, int(math.ceil((piece.end - piece.start) / dt)) + 1)
        ts = np.linspace(piece.start, piece.end, n)
        state, prev = state0, piece.start
        for ti in ts:
            if ti > prev:
                state_next, integral = _advance(piece, prev, ti, state, state0[4], c)
                # _advance continues the pitch from the piece's start; positions from ``prev``
                state, phi, prev = state_next, phi + integral @ c, ti
            t_all.append(ti)
            s_all.append(state)
            r_all.append(float(singular_rate(c, ti)) if piece.arc is RateArc.SINGULAR else piece.arc.rate)
            u_all.append(piece.thrust)
            f_all.append(phi)
            arcs.append(piece.arc)
    t, states = np.array(t_all), np.array(s_all)
    rate, thrust, phi_r = np.array(r_all), np.array(u_all), np.array(f_all)
    p1, p3 = c[0], c[2]
    p2, p4 = _p2_p4(c, t)
    H = 1 + p1 * states[:, 1] + p2 * thrust * np.sin(states[:, 4]) + p3 * states[:, 3] \
        + p4 * (thrust * np.cos(states[:, 4]) - 1) + phi_r * rate
    return Samples(t, states, rate, thrust, phi_r, switching_function_thrust(c, t, states[:, 4]), H, arcs)


def certify(switching: Switching, c: np.ndarray, start: np.ndarray, end: np.ndarray,
            vehicle: Vehicle2D) -> Certificate:
    """Check a maneuver against the minimum principle on a dense grid."""
    prop = propagate(switching, c, start, vehicle)
    A, r = conditions(switching.arcs, prop.view)
    error = vehicle.to_si(prop.final) - vehicle.to_si(end)
    s = _sample(switching, c, prop)
    rate_law, thrust_law = _violations(s, vehicle)
    singular = np.array([a.singular for a in s.arc])
    over = np.concatenate([np.abs(s.rate[singular]) - 1.0, [0.0]])
    return Certificate(float(np.hypot(error[0], error[2])), float(np.hypot(error[1], error[3])),
                       float(abs(error[4])), float(np.max(np.abs(A @ c - r))) if len(r) else 0.0,
                       float(np.max(np.abs(s.hamiltonian))), float(np.max(rate_law)),
                       float(np.max(thrust_law)), float(max(np.max(over), 0.0)))


def _violations(s: Samples, vehicle: Vehicle2D) -> tuple[np.ndarray, np.ndarray]:
    """At every sample, how far the inputs break Eq. (24) and Eq. (30) (0 where they obey)."""
    singular = np.array([a.singular for a in s.arc])
    arc_sign = np.array([0.0 if a.singular else a.rate for a in s.arc])
    rate_law = np.where(singular, np.abs(s.phi_r), np.maximum(arc_sign * s.phi_r, 0.0))
    high = s.thrust == vehicle.thrust_bounds[1]
    thrust_law = np.where(high, np.maximum(s.phi_t, 0.0), np.maximum(-s.phi_t, 0.0))
    return rate_law, thrust_law


# -- structure repair ----------------------------------------------------------------------------

SEED = 1e-3  #: the non-dimensional length of an arc or thrust pulse inserted by a repair


def repairs(switching: Switching, c: np.ndarray, start: np.ndarray, vehicle: Vehicle2D) -> list[Switching]:
    """Structures to try when a refined maneuver breaks a switching law: where Phi_R or Phi_T
    has the wrong sign, the input there should be the other bound (or, for the rate, singular),
    so a short pulse of it is inserted at each stretch of violation, for the refinement to grow
    or collapse (Paper I Sec. 4: too many switches are harmless)."""
    s = sample(switching, c, start, vehicle)
    rate_law, thrust_law = _violations(s, vehicle)
    out = []
    peaks = _peaks(s.t, thrust_law, Certificate.TOLERANCE["thrust_law"])
    if peaks:
        out.append(_with_thrust_pulses(switching, peaks))
    bang = np.array([not a.singular for a in s.arc])
    peaks = _peaks(s.t, np.where(bang, rate_law, 0.0), Certificate.TOLERANCE["rate_law"])
    for kind in ("opposite", RateArc.SINGULAR):
        candidate = switching
        for t in reversed(peaks):  # latest first, so earlier arcs keep their indices
            candidate = _with_rate_pulse(candidate, t, kind)
        if candidate is not switching:
            out.append(candidate)
    return out


def _peaks(t: np.ndarray, violation: np.ndarray, tolerance: float) -> list[float]:
    """The time of the largest violation in each stretch where it exceeds ``tolerance``."""
    over = violation > tolerance
    peaks, k = [], 0
    while k < len(t):
        if not over[k]:
            k += 1
            continue
        end = k
        while end < len(t) and over[end]:
            end += 1
        peaks.append(float(t[k + int(np.argmax(violation[k:end]))]))
        k = end
    return peaks


def _with_thrust_pulses(switching: Switching, peaks: list[float]) -> Switching:
    T = switching.duration
    switches, high_first = list(switching.thrust_switches), switching.thrust_high_first
    for t in peaks:
        if t < SEED:  # the other bound first
            high_first = not high_first
            switches.append(SEED)
        elif t + SEED >= T:
            switches.append(T - SEED)
        else:
            switches += [t - SEED, t + SEED]
    return replace(switching, thrust_high_first=high_first, thrust_switches=np.sort(switches))


def _with_rate_pulse(switching: Switching, t: float, kind) -> Switching:
    edges = switching.arc_edges
    i = min(int(np.searchsorted(edges, t, side="right")) - 1, len(switching.arcs) - 1)
    arc, d = switching.arcs[i], switching.durations[i]
    if arc.singular or d <= 2 * SEED:
        return switching
    inserted = kind if isinstance(kind, RateArc) else \
        RateArc.NEGATIVE if arc is RateArc.POSITIVE else RateArc.POSITIVE
    before, after = t - edges[i] - SEED, edges[i + 1] - t - SEED
    if before <= 0:
        arcs, durations = (inserted, arc), [2 * SEED, d - 2 * SEED]
    elif after <= 0:
        arcs, durations = (arc, inserted), [d - 2 * SEED, 2 * SEED]
    else:
        arcs, durations = (arc, inserted, arc), [before, 2 * SEED, after]
    return replace(switching, arcs=switching.arcs[:i] + arcs + switching.arcs[i + 1:],
                   durations=np.concatenate([switching.durations[:i], durations, switching.durations[i + 1:]]))


SHORT = 1e-3  #: a non-dimensional arc or thrust pulse shorter than this is tried without


def simplifications(switching: Switching) -> list[Switching]:
    """The structure with one short arc or thrust pulse fewer, shortest first (Paper I App. A.2:
    switches at t = 0 or T, and pairs of switches at the same time, are dispensable). Left over
    by repairs whose pulse the refinement shrank to almost nothing."""
    options = []
    for i, d in enumerate(switching.durations):
        if d < SHORT and len(switching.arcs) > 1:
            options.append((d, _without_arc(switching, i)))
    T, switches = switching.duration, list(switching.thrust_switches)
    for j, t in enumerate(switches):
        if t < SHORT:
            options.append((t, replace(switching, thrust_high_first=not switching.thrust_high_first,
                                       thrust_switches=np.array(switches[:j] + switches[j + 1:]))))
        elif T - t < SHORT:
            options.append((T - t, replace(switching, thrust_switches=np.array(switches[:j] + switches[j + 1:]))))
        if j + 1 < len(switches) and switches[j + 1] - t < SHORT:
            options.append((switches[j + 1] - t,
                            replace(switching, thrust_switches=np.array(switches[:j] + switches[j + 2:]))))
    return [option for _, option in sorted(options, key=lambda entry: entry[0])]


def _without_arc(switching: Switching, i: int) -> Switching:
    arcs, durations = list(switching.arcs), list(switching.durations)
    d = durations.pop(i)
    arcs.pop(i)
    if 0 < i < len(arcs) and arcs[i - 1] is arcs[i]:  # the neighbours join
        durations[i - 1] += d + durations.pop(i)
        arcs.pop(i)
    elif i > 0:
        durations[i - 1] += d
    else:
        durations[0] += d
    return replace(switching, arcs=tuple(arcs), durations=np.array(durations))
