"""Balancing an inverted pendulum on the vehicle, at standstill and flying a circle (thesis
Paper VI Secs. 3-5; the state and inputs of Paper V Eq. (13)).

Frames: the z-up world (NWU) and FLU body of the rest of the service. The circle is described
in the frame C rotating at Omega about the up axis through its centre (Eq. (19)), the thrust
direction by the virtual body frame W = R_z(Omega t) R_y(mu) R_x(nu) (Eqs. (20)-(21)), the
pendulum by its centre of mass's offset (p, q) from its base in C (Eq. (29)). In C the circle
is a relative equilibrium and its linearisation time-invariant; standstill is the circle of
radius 0 at Omega = 0, where the axes decouple into Eqs. (34)-(40).

* :class:`Nominal`: the equilibrium, Eqs. (23)-(25) and (33), with Sec. 6.3's p0 = -R/2.
* :func:`linearisation`: Eqs. (41)-(45) as (A, B) over the 13 states
  x = (u, v, w, u', v', w', alpha, mu, nu, p, q, p', q') and 4 inputs (a, mu', nu', alpha').
* :func:`design`: the infinite-horizon LQR of Sec. 5: weights on the position and the inputs
  only, plus integral states of the position error (the fix Sec. 7 proposes for its 5 cm offset).
* :class:`Observer`: a Kalman filter on the linearisation (a Luenberger observer whose gain is
  the Riccati equation's), with latency compensation: the estimate of the state when the
  measurements were taken is carried forward with the inputs already sent (Paper V Sec. 4.1).
* :func:`measured_state`, :func:`body_rates`: between the world's measurements and commands and
  the rotating frame's states and inputs.
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from protocol.frames import GRAVITY

#: Indices of the 13 states (Paper V Eq. (13)) and of the 4 inputs
U, V, W, DU, DV, DW, YAW, MU, NU, P, Q, DP, DQ = range(13)
THRUST, DMU, DNU, DYAW = range(4)
STATES, INPUTS, INTEGRALS = 13, 4, 3
STATE_NAMES = ("u", "v", "w", "u'", "v'", "w'", "alpha", "mu", "nu", "p", "q", "p'", "q'")


@dataclass(frozen=True)
class Nominal:
    """The relative equilibrium flown: the vehicle on a circle of ``radius`` R (0: standstill)
    at the rate Omega that Eq. (33) gives for the lean p0 = ``lean`` (None: -R/2, Sec. 6.3).

    ``base_offset`` d: the pendulum's base sits d above the vehicle's centre of mass along the
    thrust axis (Paper VI's cup: about 5 cm; 0 is the paper's model). The base then circles at
    R + d sin(mu0), and the pendulum's actual lean from it, :attr:`p0`, is Eq. (33)'s solution
    at that radius and the same Omega: the circle and its lap time stay Paper VI's."""

    length: float = 0.565  #: L [m]
    radius: float = 0.0  #: R [m]
    lean: float | None = None  #: the design's p0 [m], which fixes Omega
    base_offset: float = 0.0  #: d [m]

    def __post_init__(self) -> None:
        L, R, d = self.length, self.radius, self.base_offset
        if not (math.isfinite(L) and L > 0 and math.isfinite(R) and R >= 0 and math.isfinite(d) and abs(d) < L):
            raise ValueError(f"pendulum length must be > 0, the radius >= 0 and |base offset| < L, got "
                             f"L {L}, R {R}, d {d}")
        if R > 0 and L <= R / 2:
            raise ValueError(f"the pendulum (L {L} m) must be longer than half the radius ({R / 2} m): "
                             "with p0 = -R/2 its centre of mass would lie below its base")
        lean = self.design_lean
        if not math.isfinite(lean) or (R > 0 and not -R < lean < 0) or (R == 0 and lean != 0) or abs(lean) >= L:
            raise ValueError(f"lean p0 must be in (-R, 0) on a circle (0 at standstill) and |p0| < L, "
                             f"got {lean} with R {R}, L {L}")
        if R > 0 and not self.base_radius > 0:
            raise ValueError(f"no equilibrium: the base would circle at {self.base_radius:.3f} m")

    @property
    def design_lean(self) -> float:
        return -self.radius / 2 if self.lean is None else self.lean

    @functools.cached_property
    def rate(self) -> float:
        """Omega [rad/s] from Eq. (33), Omega^2 (R + p0) + g p0 / zeta0 = 0, for the design's
        lean (0 at standstill)."""
        if self.radius == 0:
            return 0.0
        lean = self.design_lean
        return math.sqrt(-GRAVITY * lean / (math.sqrt(self.length**2 - lean**2) * (self.radius + lean)))

    @functools.cached_property
    def p0(self) -> float:
        """The pendulum's lean from its base [m]: Eq. (33) at the base's radius."""
        if self.radius == 0:
            return 0.0
        if self.base_offset == 0:
            return self.design_lean
        O2, Rb, L = self.rate**2, self.base_radius, self.length
        return scipy.optimize.brentq(lambda p: O2 * (Rb + p) + GRAVITY * p / math.sqrt(L * L - p * p),
                                     -min(Rb, 0.999 * L), 0.0, xtol=1e-14)

    @functools.cached_property
    def zeta0(self) -> float:
        return math.sqrt(self.length**2 - self.p0**2)

    @property
    def base_radius(self) -> float:
        return self.radius + self.base_offset * math.sin(self.mu0) if self.radius > 0 else 0.0

    @functools.cached_property
    def mu0(self) -> float:
        """Eq. (23): the thrust's tilt towards the centre [rad]."""
        return math.atan(-self.rate**2 * self.radius / GRAVITY)

    @functools.cached_property
    def thrust0(self) -> float:
        """Eq. (25): a0 [m/s^2]."""
        return math.hypot(GRAVITY, self.rate**2 * self.radius)

    @property
    def period(self) -> float:
        """[s] of one circle (inf at standstill)."""
        return 2 * math.pi / self.rate if self.rate > 0 else math.inf

    def state(self, yaw: float = 0.0) -> np.ndarray:
        """x0, the equilibrium's state (at yaw ``yaw``); its p is the centre of mass's offset from
        the vehicle's centre of mass, p0 + d sin(mu0)."""
        x = np.zeros(STATES)
        x[U], x[YAW], x[MU], x[P] = self.radius, yaw, self.mu0, self.p0 + self.base_offset * math.sin(self.mu0)
        return x

    def inputs(self) -> np.ndarray:
        """v0: the thrust a0 and no rates."""
        return np.array([self.thrust0, 0.0, 0.0, 0.0])


def linearisation(nominal: Nominal) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of x~' = A x~ + B v~: Eqs. (41)-(45) (Eq. (43)'s "2 nu~' Omega" read as
    2 Omega v~', from Eq. (22)); mu, nu and alpha are integrators of their rate inputs.

    With a base offset d (:func:`offset_terms`) the pendulum's (p, q) are its centre of mass's
    offsets from the vehicle's centre of mass, not from the base."""
    L, g, O = nominal.length, GRAVITY, nominal.rate
    p0, z0, mu0, a0 = nominal.p0, nominal.zeta0, nominal.mu0, nominal.thrust0
    s, c = math.sin(mu0), math.cos(mu0)
    A, B = np.zeros((STATES, STATES)), np.zeros((STATES, INPUTS))
    for pos, vel in ((U, DU), (V, DV), (W, DW), (P, DP), (Q, DQ)):
        A[pos, vel] = 1.0
    B[YAW, DYAW] = B[MU, DMU] = B[NU, DNU] = 1.0
    # Eq. (43), (44), (45): the vehicle in C
    A[DU, U], A[DU, DV], A[DU, MU], B[DU, THRUST] = O**2, 2 * O, a0 * c, s
    A[DV, V], A[DV, DU], A[DV, NU] = O**2, -2 * O, -a0
    A[DW, MU], B[DW, THRUST] = -a0 * s, c
    # Eq. (41), (42): the pendulum in C
    k = z0**2 / L**2
    A[DP, P], A[DP, DQ] = k * (O**2 + g * L**2 / z0**3), k * 2 * O
    A[DP, MU], B[DP, THRUST] = k * (-(p0 / z0) * a0 * s - a0 * c), k * ((p0 / z0) * c - s)
    A[DQ, Q], A[DQ, DP], A[DQ, NU] = O**2 + g / z0, -2 * O, a0
    if nominal.base_offset:
        A, B = offset_terms(nominal, A, B)
    return A, B


def offset_terms(nominal: Nominal, A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. (41)-(42) for a base d above the vehicle's centre of mass, along the thrust axis n.

    The base moves as u + d n, so its acceleration adds d n'' (in C: n'' + 2 Omega e_z x n' +
    Omega^2 e_z x (e_z x n), n = R_y(mu) R_x(nu) e_z), which enters the pendulum through
    H = d(p'', q'')/d(base acceleration) at the equilibrium. n'' holds mu'' and nu'', derivatives
    of the inputs; in the coordinates p_c = p + d n_x, q_c = q + d n_y (the centre of mass from the
    vehicle's, as motion capture sees it) they cancel from q_c exactly and from p_c but for
    d (cos(mu0) p0^2 - p0 zeta0 sin(mu0)) / L^2 mu'' (0 at standstill, -0.14 d at R = 0.5 m),
    which is neglected. At standstill this is exact: r_c'' = g/L r_c - g (1 + d/L) beta."""
    L, O, d = nominal.length, nominal.rate, nominal.base_offset
    p0, z0, mu0 = nominal.p0, nominal.zeta0, nominal.mu0
    s, c = math.sin(mu0), math.cos(mu0)
    H = np.array([[-z0**2 / L**2, 0.0, p0 * z0 / L**2], [0.0, -1.0, 0.0]])
    spin = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # e_z x
    tilt = {MU: np.array([c, 0.0, -s]), NU: np.array([0.0, -1.0, 0.0])}  # dn/dmu, dn/dnu
    rate_input = {MU: DMU, NU: DNU}
    A, B = A.copy(), B.copy()
    rows = [DP, DQ]
    for angle, dn in tilt.items():
        A[rows, angle] += d * H @ (O**2 * spin @ spin @ dn)
        B[rows, rate_input[angle]] += d * H @ (2 * O * spin @ dn)
    # in the pendulum's equations, p = p_c - d c mu~, q = q_c + d nu~, and their rates with the rate inputs
    A0 = A[rows].copy()
    A[rows, MU] -= d * c * A0[:, P]
    A[rows, NU] += d * A0[:, Q]
    B[rows, DMU] -= d * c * A0[:, DP]
    B[rows, DNU] += d * A0[:, DQ]
    return A, B


def lateral_axis(length: float) -> tuple[np.ndarray, np.ndarray]:
    """One standstill lateral axis, Eqs. (34), (36), (38): states (x, x', beta, r, r'), input
    omega_y (the other axis, (35), (37), (39), is its mirror image)."""
    g = GRAVITY
    A = np.zeros((5, 5))
    A[0, 1], A[1, 2], A[3, 4] = 1.0, g, 1.0
    A[4, 3], A[4, 2] = g / length, -g
    return A, np.array([[0.0], [0.0], [1.0], [0.0], [0.0]])


@dataclass(frozen=True)
class Weights:
    """Sec. 5's LQR weights: the position error (horizontal, vertical), its integral, the yaw,
    and the inputs (thrust [m/s^2], thrust direction rates and yaw rate [rad/s]); nothing on
    the pendulum. Their ratio is the tuning knob; these fly the built-in SITL without saturating
    its rates (``skylap fly pendulum``)."""

    horizontal: float = 3.0
    vertical: float = 4.0
    integral: float = 2.0
    yaw: float = 1.0
    thrust: float = 0.2
    tilt_rate: float = 0.1
    yaw_rate: float = 1.0

    def __post_init__(self) -> None:
        values = (self.horizontal, self.vertical, self.integral, self.yaw, self.thrust, self.tilt_rate,
                  self.yaw_rate)
        if not all(math.isfinite(v) for v in values) or min(values) < 0 or min(
                self.thrust, self.tilt_rate, self.yaw_rate, self.horizontal, self.vertical) <= 0:
            raise ValueError(f"LQR weights must be finite, the position and input weights > 0, got {self}")


def augmented(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The linearisation with the integrals of the position error (u, v, w) appended."""
    n = A.shape[0]
    Aa = np.zeros((n + INTEGRALS, n + INTEGRALS))
    Aa[:n, :n] = A
    Aa[n:, :INTEGRALS] = np.eye(INTEGRALS)
    return Aa, np.vstack([B, np.zeros((INTEGRALS, B.shape[1]))])


def design(nominal: Nominal, weights: Weights = Weights(), integral: bool = True) -> np.ndarray:
    """The LQR gain K (4 x 16; the integral columns zero when ``integral`` is off) such that
    v~ = -K (x~, integral of (u~, v~, w~)) minimises the integral of x^T Q x + v^T R v."""
    A, B = augmented(*linearisation(nominal))
    q = np.zeros(STATES + INTEGRALS)
    q[[U, V]], q[W], q[YAW] = weights.horizontal, weights.vertical, weights.yaw
    q[STATES:] = weights.integral * np.array([weights.horizontal, weights.horizontal, weights.vertical])
    r = np.array([weights.thrust, weights.tilt_rate, weights.tilt_rate, weights.yaw_rate])
    keep = np.arange(STATES + (INTEGRALS if integral else 0))
    A, B, Q = A[np.ix_(keep, keep)], B[keep], np.diag(q[keep])
    X = scipy.linalg.solve_continuous_are(A, B, Q, np.diag(r))
    K = np.zeros((INPUTS, STATES + INTEGRALS))
    K[:, keep] = (B.T @ X) / r[:, None]
    return K


def closed_loop(nominal: Nominal, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A + B K-feedback, B) of the augmented loop, Paper V Eqs. (15)-(16): what an input added
    to the controller's does to the states."""
    A, B = augmented(*linearisation(nominal))
    return A - B @ K, B


# -- the world and the rotating frame -------------------------------------------------------------


def rot_z(angle: float) -> np.ndarray:
    """R_z(angle), Eq. (4): C's axes at ``angle`` in the world's (its transpose turns world vectors into C)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def thrust_angles(direction: np.ndarray) -> tuple[float, float]:
    """(mu, nu) of a thrust direction given in C: R_y(mu) R_x(nu) e_z = (s_mu c_nu, -s_nu, c_mu c_nu)."""
    return math.atan2(direction[0], direction[2]), -math.asin(float(np.clip(direction[1], -1.0, 1.0)))


def euler_zyx(R: np.ndarray) -> tuple[float, float, float]:
    """(yaw alpha, pitch beta, roll gamma) of R = R_z(alpha) R_y(beta) R_x(gamma), Eq. (1)."""
    return (math.atan2(R[1, 0], R[0, 0]), -math.asin(float(np.clip(R[2, 0], -1.0, 1.0))),
            math.atan2(R[2, 1], R[2, 2]))


def measured_state(pos: np.ndarray, vel: np.ndarray, R: np.ndarray, offset: np.ndarray,
                   centre: np.ndarray, angle: float, rate: float, base_offset: float = 0.0) -> np.ndarray:
    """The 13 states (pendulum rates zero: they are not measured) from a world-frame estimate
    (position, velocity, attitude FLU -> z-up) and the pendulum's offset (x, y) from its base
    ``base_offset`` above the centre of mass along the thrust axis, with C at ``angle`` = Omega t,
    turning at ``rate``, about ``centre``."""
    Rc = rot_z(-angle)
    rel = Rc @ (pos - centre)
    moving = Rc @ vel - rate * np.array([-rel[1], rel[0], 0.0])  # x - c = R_z(Omega t) u
    mu, nu = thrust_angles(Rc @ R[:, 2])
    x = np.zeros(STATES)
    x[U:W + 1], x[DU:DW + 1] = rel, moving
    x[YAW], x[MU], x[NU] = euler_zyx(R)[0], mu, nu
    x[P:Q + 1] = Rc[:2, :2] @ (offset + base_offset * R[:2, 2])
    return x


def attitude(yaw: float, mu: float, nu: float, angle: float) -> np.ndarray:
    """The attitude (FLU -> z-up) of yaw ``yaw`` whose thrust axis is (mu, nu) in C at ``angle``."""
    n = rot_z(angle) @ np.array([math.sin(mu) * math.cos(nu), -math.sin(nu), math.cos(mu) * math.cos(nu)])
    beta, gamma = thrust_angles(rot_z(-yaw) @ n)
    cb, sb, cg, sg = math.cos(beta), math.sin(beta), math.cos(gamma), math.sin(gamma)
    return rot_z(yaw) @ np.array([[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]]) \
        @ np.array([[1.0, 0.0, 0.0], [0.0, cg, -sg], [0.0, sg, cg]])


def body_rates(inputs: np.ndarray, R: np.ndarray, angle: float, rate: float) -> np.ndarray:
    """FLU body rates that turn the thrust axis of attitude ``R`` as the inputs (mu', nu') ask in
    C at ``angle``, turning at ``rate``; the body yaw rate is the input alpha' itself.

    The thrust direction n = R_z(Omega t) R_y(mu) R_x(nu) e_z (Eq. (21)) moves at n' = R (omega x e_z)
    = R (omega_y, -omega_x, 0), whatever omega_z. Holding alpha exactly would take omega_z =
    (c_beta alpha' - s_gamma omega_y) / c_gamma (Eq. (6)), which on a circle swings at Omega
    (about 1 rad/s at R = 0.3 m); the yaw torque that asks for saturates the rotors and steals
    collective thrust from the mixer. The yaw does not enter the dynamics (Eqs. (41)-(45)), so it
    is left free, as Paper V has it, and only pulled back by alpha'."""
    mu, nu = thrust_angles(rot_z(-angle) @ R[:, 2])
    sm, cm, sn, cn = math.sin(mu), math.cos(mu), math.sin(nu), math.cos(nu)
    n_c = np.array([sm * cn, -sn, cm * cn])
    dn_c = inputs[DMU] * np.array([cm * cn, 0.0, -sm * cn]) + inputs[DNU] * np.array([-sm * sn, -cn, -cm * sn]) \
        + rate * np.array([-n_c[1], n_c[0], 0.0])
    b = R.T @ (rot_z(angle) @ dn_c)
    return np.array([-b[1], b[0], inputs[DYAW]])


# -- the observer ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class ObserverNoise:
    """The Kalman filter's noise model: measurement stds (the SITL's estimate and tracker
    noise) and process noise, as accelerations [m/s^2] and rates [rad/s] per sqrt(s)."""

    position: float = 0.003
    velocity: float = 0.02
    angle: float = 0.005
    pendulum: float = 0.003
    vehicle_accel: float = 1.0
    pendulum_accel: float = 0.3
    angle_rate: float = 0.5

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) and v > 0 for v in vars(self).values()):
            raise ValueError(f"observer noise levels must be finite and > 0, got {self}")


#: The measured states: the vehicle's from its estimate, the pendulum's offsets from the tracker
VEHICLE_MEASURED = np.array([U, V, W, DU, DV, DW, YAW, MU, NU])
PENDULUM_MEASURED = np.array([P, Q])


@dataclass(frozen=True)
class Design:
    """One equilibrium's controller: the LQR gain and the discretised linearisation the
    observer runs on (zero-order hold over a tick of ``dt``)."""

    nominal: Nominal
    gain: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray

    @classmethod
    def of(cls, nominal: Nominal, dt: float, weights: Weights = Weights(), integral: bool = True) -> "Design":
        A, B = linearisation(nominal)
        M = scipy.linalg.expm(np.block([[A, B], [np.zeros((INPUTS, STATES + INPUTS))]]) * dt)
        return cls(nominal, design(nominal, weights, integral), M[:STATES, :STATES], M[:STATES, STATES:])


def rebase(deviation: np.ndarray, old: Nominal, new: Nominal, yaw: float) -> np.ndarray:
    """The deviation from ``old``'s equilibrium as one from ``new``'s, in a frame C whose angle
    is continuous across the change: the rotating frame's rates change by (Omega_old -
    Omega_new) e_z x position."""
    x = deviation + old.state(yaw)
    turn = old.rate - new.rate
    x[[DU, DV]] += turn * np.array([-x[V], x[U]])
    x[[DP, DQ]] += turn * np.array([-x[Q], x[P]])
    return x - new.state(yaw)


class Observer:
    """Kalman filter over the deviations x~ on a :class:`Design`'s discretised linearisation at
    period ``dt``, with ``delay_steps`` ticks from a measurement's state to when a command sent
    now acts."""

    def __init__(self, first: Design, dt: float, delay_steps: int, noise: ObserverNoise = ObserverNoise()):
        self.design = first
        w = np.zeros(STATES)
        w[[DU, DV, DW]] = noise.vehicle_accel
        w[[DP, DQ]] = noise.pendulum_accel
        w[[YAW, MU, NU]] = noise.angle_rate
        self.process = np.diag(w**2 * dt)
        self.noise = {"vehicle": np.diag(np.r_[np.full(3, noise.position), np.full(3, noise.velocity),
                                               np.full(3, noise.angle)] ** 2),
                      "pendulum": np.diag(np.full(2, noise.pendulum) ** 2)}
        self.x = np.zeros(STATES)
        self.cov = np.eye(STATES)
        self.inputs: deque = deque([np.zeros(INPUTS)] * delay_steps, maxlen=max(delay_steps, 1))
        self.delay_steps = delay_steps

    def reset(self, x: np.ndarray) -> None:
        """Start from the deviations ``x`` (the pendulum's rates unknown)."""
        self.x, self.cov = x.copy(), np.diag(np.r_[np.full(11, 1e-4), 0.1, 0.1])
        self.inputs.extend([np.zeros(INPUTS)] * self.delay_steps)

    def use(self, design: Design, yaw: float) -> None:
        """Continue on another equilibrium's model, the estimate rebased onto it."""
        self.x = rebase(self.x, self.design.nominal, design.nominal, yaw)
        self.design = design

    def update(self, vehicle: np.ndarray | None, pendulum: np.ndarray | None) -> None:
        """Correct with this tick's new measurements of the deviations (either may be None)."""
        for measured, y, kind in ((VEHICLE_MEASURED, vehicle, "vehicle"), (PENDULUM_MEASURED, pendulum, "pendulum")):
            if y is None:
                continue
            S = self.cov[np.ix_(measured, measured)] + self.noise[kind]
            gain = self.cov[:, measured] @ np.linalg.inv(S)
            self.x = self.x + gain @ (y - self.x[measured])
            self.cov = self.cov - gain @ self.cov[measured, :]

    def predicted(self) -> np.ndarray:
        """The deviations when a command sent now acts: the estimate carried forward over the
        delay with the inputs sent meanwhile (the latency compensation)."""
        x, Ad, Bd = self.x, self.design.Ad, self.design.Bd
        for v in list(self.inputs)[:self.delay_steps]:
            x = Ad @ x + Bd @ v
        return x

    def advance(self, sent: np.ndarray) -> None:
        """The tick's input deviation was sent: step the estimate of the measured time on by the
        one that acts on it now (sent ``delay_steps`` ticks ago)."""
        acting = self.inputs[0] if self.delay_steps else sent
        self.inputs.append(sent.copy())
        Ad = self.design.Ad
        self.x = Ad @ self.x + self.design.Bd @ acting
        self.cov = Ad @ self.cov @ Ad.T + self.process
