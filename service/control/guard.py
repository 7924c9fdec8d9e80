"""A guard against a limit cycle in the hold (issue 17).

The feedback law's lags and horizon are a model of the airframe. Where they are wrong for it, the
hold can turn into a limit cycle: on the ``micro`` profile (72 ms motors, an underdamped rate
loop) flown with lags of 77 ms (rate loop plus motors, the wrong recipe), measured in fast time,
5.5 rad/s RMS of commanded rates and 0.2 m/s RMS speed around the target, for as long as the
flight lasts. A circling vehicle is one motor failure or gust away from a crash, and it never
arrives. ``skylap identify`` measures the lags; the guard is for when nobody did.

The guard watches the commanded body rates while the vehicle stays near its target without
getting anywhere: over the ``window`` its mean velocity is less than ``progress`` times its RMS
speed (a cycle goes back and forth; an arrival, even a slow one with busy rates, goes one way).
When the rates' RMS over the window exceeds ``rates_rms`` (the default airframe holds at about
0.2 rad/s) it
*softens* the law: it lengthens the look-ahead horizon over which the thrust axis is turned, by
``soften`` each time, up to ``horizon_max``. That lowers the attitude loop's gain (about
1 / horizon), which is what the underdamped airframe needs; on the micro profile an 80 ms
horizon cycles and 120 ms holds at 0.15 rad/s. If it still cycles at ``horizon_max`` it gives
up, and the core commands its failsafe, so the session hands the vehicle back.

An earlier guard told an arrival from a cycle by speed (below 0.6 m/s: the micro cycle peaks at
about 0.4). Over UDP the default law on the ``heavy`` profile, planning with that airframe's
thrust range, cycled at 0.58 m/s RMS and 4.7 rad/s RMS after a 4 m climb, mostly above that
speed, and the guard never saw it in 35 s.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import Enum

import numpy as np


@dataclass(frozen=True)
class GuardSettings:
    rates_rms: float = 2.0  #: [rad/s] RMS commanded rates over ``window`` taken for a limit cycle
    window: float = 1.0  #: [s]
    radius: float = 0.5  #: [m] the vehicle must stay this near its target for the whole window ...
    progress: float = 0.5  #: ... and its mean velocity below this times its RMS speed there
    soften: float = 1.5  #: horizon factor per detection
    horizon_max: float = 0.24  #: [s]

    def __post_init__(self) -> None:
        for name in ("rates_rms", "window", "radius", "progress", "horizon_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"guard {name} must be a finite number > 0, got {value}")
        if not self.soften > 1:
            raise ValueError(f"guard soften must be > 1, got {self.soften}")


class Verdict(Enum):
    SOFTENED = "softened"
    GAVE_UP = "gave up"


class LimitCycleGuard:
    """Watches the hold for a limit cycle (see the module's docstring). The window's sums are
    Python floats: on the daemon's tick, after 9 ms asleep, a numpy call on a 3-vector costs
    several microseconds."""

    def __init__(self, settings: GuardSettings, horizon: float):
        self.settings = settings
        self.horizon = horizon  #: the look-ahead horizon [s] the law is to use now
        #: (time, |rates|^2, velocity x, y, z) of each tick while near
        self._ticks: deque[tuple[float, float, float, float, float]] = deque()
        self._sum = 0.0  #: of the rates' squares in ``_ticks``
        self._velocity = [0.0, 0.0, 0.0]  #: sum of the velocities in ``_ticks``
        self._speed_squares = 0.0  #: sum of their squares
        self.rms = 0.0  #: RMS commanded rates [rad/s] over the window, as of the last update

    def update(self, t: float, distance: float, velocity: np.ndarray, rates: np.ndarray) -> Verdict | None:
        """One tick's command ``rates`` at ``distance`` [m] from the target and ``velocity``
        [m/s]: None while no limit cycle is seen; SOFTENED when the horizon was lengthened (a
        new window starts); GAVE_UP, on every tick of a limit cycle, once the horizon is at its
        maximum. The RMS that decided is :attr:`rms`."""
        s = self.settings
        if distance > s.radius:
            self.restart()
            return None
        vx, vy, vz = (float(v) for v in velocity)
        wx, wy, wz = (float(w) for w in rates)
        square = wx * wx + wy * wy + wz * wz
        self._ticks.append((t, square, vx, vy, vz))
        self._sum += square
        total = self._velocity
        total[0] += vx
        total[1] += vy
        total[2] += vz
        self._speed_squares += vx * vx + vy * vy + vz * vz
        while self._ticks[0][0] < t - s.window:
            _, old_square, ox, oy, oz = self._ticks.popleft()
            self._sum -= old_square
            total[0] -= ox
            total[1] -= oy
            total[2] -= oz
            self._speed_squares -= ox * ox + oy * oy + oz * oz
        n = len(self._ticks)
        self.rms = math.sqrt(max(self._sum, 0.0) / n)
        if t - self._ticks[0][0] < 0.9 * s.window or self.rms <= s.rates_rms:
            return None  # not a full window yet, or calm
        mean_speed = math.hypot(*total) / n
        if mean_speed >= s.progress * math.sqrt(max(self._speed_squares, 0.0) / n):
            return None  # getting somewhere: an arrival
        if self.horizon < s.horizon_max:
            self.horizon = min(self.horizon * s.soften, s.horizon_max)
            self.restart()
            return Verdict.SOFTENED
        return Verdict.GAVE_UP

    def restart(self) -> None:
        """Forget the window: out of reach of the target, after a softening, or when the rates
        so far were a deliberate disturbance (an identification experiment), not the hold's."""
        self._ticks.clear()
        self._sum = 0.0
        self._velocity = [0.0, 0.0, 0.0]
        self._speed_squares = 0.0
