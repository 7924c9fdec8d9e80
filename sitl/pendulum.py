"""An inverted pendulum balanced on the vehicle (issue 14, thesis Paper VI Sec. 2.2): a point
mass at distance ``length`` from its base, placed by hand, held briefly, then free; it falls off
beyond ``fall_angle_deg`` from the vertical, and a motion-capture-like tracker sees it.

Paper VI Eqs. (8)-(14), with the base's acceleration as the input: r and s are the centre of
mass's offsets from the base along north and east, zeta = sqrt(L^2 - r^2 - s^2) its height
above it (Eq. (8)). The Euler-Lagrange equations of the Lagrangian (9) hold r'' and s'' in both
of Eqs. (13) and (14), so they are solved here as the 2x2 linear system they are
(:func:`acceleration`). The point mass's reaction on the vehicle is neglected, as in the paper
(the pendulum weighs under 5 % of the vehicle).

The base sits ``base_offset`` above the vehicle's centre of mass (the thesis' mount: about 5 cm,
named as its main model error), so the vehicle's rotation moves it: its acceleration is the
vehicle's plus the rotation's (:meth:`Pendulum.step` differentiates the base's velocity over
the plant's step, exact for the plant's explicit Euler integration). Pure and clocked by the
caller, like the plant and the ball.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
from numba import njit

from protocol.frames import GRAVITY


@dataclass(frozen=True)
class PendulumConfig:
    """``present``: a pendulum is placed ``place_at`` seconds after the vehicle first leaves the
    ground (a hand puts it on the hovering vehicle) and released ``hold_for`` later."""

    present: bool = False
    length: float = 0.565  #: L, base to centre of mass [m] (Paper VI; Paper V's pendulum: 0.59)
    base_offset: float = 0.05  #: [m] of the base above the vehicle's centre of mass; 0: Paper VI's model
    place_at: float = 1.0  #: [s] of simulation time after the vehicle is first airborne
    #: [s] the hand holds it upright (within ``placement_std``) before letting go
    hold_for: float = 0.6
    placement_std: float = 0.005  #: [m] spread of the offset (r, s) at which the hand lets go
    fall_angle_deg: float = 50.0  #: beyond this tilt it falls off the mount
    noise: float = 0.002  #: tracker noise std on each offset [m]
    rate_hz: float = 200.0  #: tracker rate
    seed: int = 0

    def __post_init__(self) -> None:
        values = (self.length, self.base_offset, self.place_at, self.hold_for, self.placement_std,
                  self.fall_angle_deg, self.noise, self.rate_hz)
        if not all(math.isfinite(v) for v in values):
            raise ValueError("[pendulum] values must be finite")
        if self.length <= 0 or self.rate_hz <= 0:
            raise ValueError(f"[pendulum] length and rate_hz must be > 0, got {self.length}, {self.rate_hz}")
        if min(self.place_at, self.hold_for, self.placement_std, self.noise) < 0:
            raise ValueError("[pendulum] place_at, hold_for, placement_std and noise must be >= 0")
        if not 0 < self.fall_angle_deg < 90:
            raise ValueError(f"fall_angle_deg must be in (0, 90), got {self.fall_angle_deg}")


@njit(cache=True)
def acceleration(offset: np.ndarray, rate: np.ndarray, base_accel_neu: np.ndarray,
                 length: float) -> np.ndarray:
    """(r'', s'') from Eqs. (10)-(14): ``offset`` (r, s) and ``rate`` (r', s') [m, m/s], the
    base's acceleration north, east, up [m/s^2].

    With q = (r, s) and zeta'' = -(q . q'')/zeta + c, c = -|q'|^2/zeta - (q . q')^2/zeta^3, the
    Euler-Lagrange equations are (I + q q^T / zeta^2) q'' = -b''_ne + q (c + b''_up + g)/zeta,
    whose matrix has the inverse I - q q^T / L^2."""
    zeta = math.sqrt(length * length - offset[0] ** 2 - offset[1] ** 2)
    along = offset[0] * rate[0] + offset[1] * rate[1]
    c = -(rate[0] ** 2 + rate[1] ** 2) / zeta - along * along / zeta**3
    rhs = -base_accel_neu[:2] + offset * (c + base_accel_neu[2] + GRAVITY) / zeta
    return rhs - offset * (offset[0] * rhs[0] + offset[1] * rhs[1]) / (length * length)


def tilt(offset: np.ndarray, length: float) -> float:
    """The pendulum's angle from the vertical [rad]."""
    return math.asin(min(1.0, math.hypot(offset[0], offset[1]) / length))


#: The SITL's reports (STATUSTEXT): released and fallen, with the simulation time
RELEASED = re.compile(r"^pendulum released at ([\d.]+) s$")
FELL = re.compile(r"^pendulum fell at ([\d.]+) s, tilt ([\d.]+) deg$")


class Pendulum:
    """``step`` it along with the vehicle; ``measurement`` when the tracker is due."""

    def __init__(self, config: PendulumConfig):
        self.config = config
        self._rng = np.random.default_rng(config.seed)
        self.offset = np.zeros(2)  #: (r, s) [m]
        self.rate = np.zeros(2)  #: (r', s') [m/s]
        self.placed = self.free = self.fallen = False
        self._release_offset = config.placement_std * self._rng.standard_normal(2)
        self._base_velocity: np.ndarray | None = None
        self._next_measurement = 0.0
        self._airborne_at: float | None = None
        self._release_at = math.inf

    def base_velocity(self, vel_ned: np.ndarray, quat: np.ndarray, rates_frd: np.ndarray) -> np.ndarray:
        """The base's velocity NED: the vehicle's plus omega x d, d the base above the centre of
        mass (attitude ``quat`` FRD -> NED)."""
        return _base_velocity(vel_ned, quat, rates_frd, self.config.base_offset)

    def step(self, now: float, dt: float, base_velocity_ned: np.ndarray, airborne: bool) -> str | None:
        """Advance to ``now + dt`` given the base's velocity at its end and whether the vehicle
        flies; the report of an event in this step (released, fell), if one happened."""
        c = self.config
        previous, self._base_velocity = self._base_velocity, base_velocity_ned
        if not self.placed:
            if airborne and self._airborne_at is None:
                self._airborne_at = now
            self.placed = self._airborne_at is not None and now + dt >= self._airborne_at + c.place_at
            self._release_at = now + dt + c.hold_for
            return None
        if self.fallen:
            return None
        if not self.free:  # in the hand: upright, moving with the base
            self.offset[:], self.rate[:] = self._release_offset, 0.0
            if now + dt >= self._release_at:
                self.free = True
                return f"pendulum released at {now + dt:.3f} s"
            return None
        accel = (base_velocity_ned - previous) / dt * np.array([1.0, 1.0, -1.0])
        _rk4(self.offset, self.rate, accel, c.length, dt)
        angle = tilt(self.offset, c.length)
        if angle > math.radians(c.fall_angle_deg):
            self.fallen = True
            return f"pendulum fell at {now + dt:.3f} s, tilt {math.degrees(angle):.1f} deg"
        return None

    def measurement(self, now: float) -> np.ndarray | None:
        """The centre of mass's offset from the base, NED [m] with the tracker's noise, when the
        tracker is due and the pendulum is on its mount."""
        if not self.placed or self.fallen or now < self._next_measurement:
            return None
        self._next_measurement = max(self._next_measurement + 1.0 / self.config.rate_hz, now)
        r, s = self.offset
        height = math.sqrt(self.config.length**2 - r * r - s * s)
        return np.array([r, s, -height]) + self.config.noise * self._rng.standard_normal(3)


def warm_up() -> None:
    """Compile (or load from the cache) the kernels now, not in a flight's first step."""
    offset, rate = np.array([0.01, 0.0]), np.zeros(2)
    _rk4(offset, rate, np.zeros(3), 0.5, 0.001)
    _base_velocity(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), 0.05)


@njit(cache=True)
def _base_velocity(vel, q, rates, offset):
    """vel + R(q) (rates x (0, 0, -offset)), FRD -> NED."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    arm = np.array([-rates[1] * offset, rates[0] * offset, 0.0])  # rates x (0, 0, -offset)
    return vel + np.array([
        (1 - 2 * (y * y + z * z)) * arm[0] + 2 * (x * y - w * z) * arm[1],
        2 * (x * y + w * z) * arm[0] + (1 - 2 * (x * x + z * z)) * arm[1],
        2 * (x * z - w * y) * arm[0] + 2 * (y * z + w * x) * arm[1]])


@njit(cache=True)
def _rk4(offset, rate, accel, length, dt):
    """One classical Runge-Kutta step in place, the base's acceleration held over it."""
    k1p, k1v = rate.copy(), acceleration(offset, rate, accel, length)
    k2p = rate + 0.5 * dt * k1v
    k2v = acceleration(offset + 0.5 * dt * k1p, k2p, accel, length)
    k3p = rate + 0.5 * dt * k2v
    k3v = acceleration(offset + 0.5 * dt * k2p, k3p, accel, length)
    k4p = rate + dt * k3v
    k4v = acceleration(offset + dt * k3p, k4p, accel, length)
    offset += dt / 6 * (k1p + 2 * k2p + 2 * k3p + k4p)
    rate += dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
