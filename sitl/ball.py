"""A thrown ball for interception (issue 13, thesis Paper III Sec. 6): a point mass with gravity
and quadratic drag, thrown from a launcher with seeded random velocity, seen by a
motion-capture-like tracker (noisy positions at 200 Hz), with its closest approach to the
vehicle recorded as the ground truth of an interception.

Pure and clocked by the caller (simulation time), like the plant: the vehicle steps it and
publishes its measurements (:mod:`sitl.vehicle`, channel in :mod:`protocol.mavlink`). Frame:
local NED, ground at z = 0; a ball on the ground stops.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from protocol.frames import GRAVITY


@dataclass(frozen=True)
class BallConfig:
    """Throws: every ``interval`` seconds from ``first_throw`` on, ``throws`` in all (0: none)."""

    throws: int = 0
    first_throw: float = 2.0  #: [s] of simulation time
    interval: float = 6.0  #: [s] between throws
    launcher_ned: tuple[float, float, float] = (5.0, 0.0, -1.5)  #: [m]
    speed: float = 8.5  #: mean launch speed [m/s]
    speed_std: float = 0.4
    elevation_deg: float = 65.0  #: mean launch elevation above the horizon
    elevation_std_deg: float = 4.0
    azimuth_deg: float = 180.0  #: mean launch heading from north (180: towards -N)
    azimuth_std_deg: float = 12.0
    #: quadratic drag per unit mass [1/m]: rho C_d A / (2 m); 0.12 for a table-tennis ball
    drag: float = 0.12
    noise: float = 0.003  #: tracker position noise std [m]
    rate_hz: float = 200.0  #: tracker rate
    seed: int = 0

    def __post_init__(self) -> None:
        values = (self.first_throw, self.interval, self.speed, self.speed_std, self.elevation_deg,
                  self.elevation_std_deg, self.azimuth_deg, self.azimuth_std_deg, self.drag, self.noise,
                  self.rate_hz, *self.launcher_ned)
        if not all(math.isfinite(v) for v in values):
            raise ValueError("[ball] values must be finite")
        if not (isinstance(self.throws, int) and self.throws >= 0):
            raise ValueError(f"throws must be an integer >= 0, got {self.throws!r}")
        if self.interval <= 0 or self.speed <= 0 or self.rate_hz <= 0 or min(
                self.drag, self.noise, self.speed_std, self.elevation_std_deg, self.azimuth_std_deg) < 0:
            raise ValueError("[ball] interval, speed and rate_hz must be > 0, drag, noise and the spreads >= 0")
        if self.launcher_ned[2] > 0:
            raise ValueError(f"launcher_ned must be above the ground (D <= 0), got {self.launcher_ned}")


def acceleration(vel: np.ndarray, drag: float) -> np.ndarray:
    """Gravity and quadratic drag, NED [m/s^2]."""
    return np.array([0.0, 0.0, GRAVITY]) - drag * np.linalg.norm(vel) * vel


def rk4_step(pos: np.ndarray, vel: np.ndarray, drag: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One classical Runge-Kutta step of the ball's flight."""
    k1v, k1p = acceleration(vel, drag), vel
    k2v, k2p = acceleration(vel + 0.5 * dt * k1v, drag), vel + 0.5 * dt * k1v
    k3v, k3p = acceleration(vel + 0.5 * dt * k2v, drag), vel + 0.5 * dt * k2v
    k4v, k4p = acceleration(vel + dt * k3v, drag), vel + dt * k3v
    return (pos + dt / 6 * (k1p + 2 * k2p + 2 * k3p + k4p),
            vel + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v))


@dataclass
class Throw:
    """One ball in flight, and how close it came to the vehicle."""

    number: int
    start: float  #: [s] simulation time of the release
    pos: np.ndarray
    vel: np.ndarray
    flying: bool = True
    closest_m: float = math.inf  #: nearest distance to the vehicle's centre so far
    closest_time: float = math.nan

    def report(self) -> str:
        """The STATUSTEXT the SITL sends when the ball lands (:data:`LANDED`; within its 50
        characters up to throw 99,999)."""
        return f"ball {self.number} landed, closest {self.closest_m:.4f} m at {self.closest_time:.3f} s"


#: The landing report's pattern: the throw, the closest approach [m] and when [s, vehicle clock]
LANDED = re.compile(r"^ball (\d+) landed, closest ([\d.]+|inf) m at ([\d.]+|nan) s$")


class Ball:
    """``step`` the throws along with the vehicle; ``measurement`` when the tracker is due."""

    STEP = 0.001  #: [s] integration step

    def __init__(self, config: BallConfig):
        self.config = config
        self._rng = np.random.default_rng(config.seed)
        self.throws: list[Throw] = []
        self._next_measurement = 0.0

    @property
    def current(self) -> Throw | None:
        return self.throws[-1] if self.throws else None

    def _launch(self, now: float) -> Throw:
        c, rng = self.config, self._rng
        speed = c.speed + c.speed_std * rng.standard_normal()
        elevation = math.radians(c.elevation_deg + c.elevation_std_deg * rng.standard_normal())
        azimuth = math.radians(c.azimuth_deg + c.azimuth_std_deg * rng.standard_normal())
        vel = speed * np.array([math.cos(elevation) * math.cos(azimuth),
                                math.cos(elevation) * math.sin(azimuth), -math.sin(elevation)])
        return Throw(len(self.throws) + 1, now, np.array(c.launcher_ned, dtype=float), vel)

    def step(self, now: float, dt: float, vehicle_pos: np.ndarray) -> Throw | None:
        """Advance to ``now + dt``: release a due throw, fly the current one, track its approach;
        the throw that landed in this step, if one did."""
        c = self.config
        if len(self.throws) < c.throws and now >= c.first_throw + len(self.throws) * c.interval:
            self.throws.append(self._launch(now))
        ball = self.current
        if ball is None or not ball.flying:
            return None
        ball.pos, ball.vel = rk4_step(ball.pos, ball.vel, c.drag, dt)
        distance = float(np.linalg.norm(ball.pos - vehicle_pos))
        if distance < ball.closest_m:
            ball.closest_m, ball.closest_time = distance, now + dt
        if ball.pos[2] >= 0.0:  # on the ground
            ball.pos[2], ball.vel[:], ball.flying = 0.0, 0.0, False
            return ball
        return None

    def measurement(self, now: float) -> tuple[int, np.ndarray] | None:
        """(throw number, noisy position NED) when the tracker is due and a ball flies."""
        ball = self.current
        if ball is None or not ball.flying or now < self._next_measurement:
            return None
        self._next_measurement = max(self._next_measurement + 1.0 / self.config.rate_hz, now)
        return ball.number, ball.pos + self.config.noise * self._rng.standard_normal(3)
