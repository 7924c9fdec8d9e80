"""A guard against a limit cycle in the hold (issue 17).

The feedback law's lags and horizon are a model of the airframe. Where they are wrong for it, the
hold can turn into a limit cycle: on the ``micro`` profile (72 ms motors, an underdamped rate
loop) flown with lags of 77 ms (rate loop plus motors, the wrong recipe), measured in fast time,
5.5 rad/s RMS of commanded rates and 0.2 m/s RMS speed around the target, for as long as the
flight lasts. A circling vehicle is one motor failure or gust away from a crash, and it never
arrives. ``skylap identify`` measures the lags; the guard is for when nobody did.

The guard watches the commanded body rates while the vehicle stays near its target and slow (an
arrival passes through with more speed than a hold's cycle has). When their
RMS over ``window`` exceeds ``rates_rms`` (the default airframe holds at about 0.2 rad/s) it
*softens* the law: it lengthens the look-ahead horizon over which the thrust axis is turned, by
``soften`` each time, up to ``horizon_max``. That lowers the attitude loop's gain (about
1 / horizon), which is what the underdamped airframe needs; on the micro profile an 80 ms
horizon cycles and 120 ms holds at 0.15 rad/s. If it still cycles at ``horizon_max`` it gives
up, and the core commands its failsafe, so the session hands the vehicle back.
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
    speed: float = 0.6  #: [m/s] ... and this slow (the micro cycle peaks at about 0.4)
    soften: float = 1.5  #: horizon factor per detection
    horizon_max: float = 0.24  #: [s]

    def __post_init__(self) -> None:
        for name in ("rates_rms", "window", "radius", "speed", "horizon_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"guard {name} must be a finite number > 0, got {value}")
        if not self.soften > 1:
            raise ValueError(f"guard soften must be > 1, got {self.soften}")


class Verdict(Enum):
    SOFTENED = "softened"
    GAVE_UP = "gave up"


class LimitCycleGuard:
    def __init__(self, settings: GuardSettings, horizon: float):
        self.settings = settings
        self.horizon = horizon  #: the look-ahead horizon [s] the law is to use now
        self._ticks: deque[tuple[float, float]] = deque()  #: (time, |rates|^2) while near
        self._sum = 0.0  #: of the squares in ``_ticks``
        self.rms = 0.0  #: RMS commanded rates [rad/s] over the window, as of the last update

    def update(self, t: float, distance: float, speed: float, rates: np.ndarray) -> Verdict | None:
        """One tick's command ``rates`` at ``distance`` [m] from the target and ``speed``
        [m/s]: None while no limit cycle is seen; SOFTENED when the horizon was lengthened (a
        new window starts); GAVE_UP, on every tick of a limit cycle, once the horizon is at its
        maximum. The RMS that decided is :attr:`rms`."""
        s = self.settings
        if distance > s.radius or speed > s.speed:
            self.restart()
            return None
        square = float(np.dot(rates, rates))
        self._ticks.append((t, square))
        self._sum += square
        while self._ticks[0][0] < t - s.window:
            self._sum -= self._ticks.popleft()[1]
        self.rms = math.sqrt(max(self._sum, 0.0) / len(self._ticks))
        if t - self._ticks[0][0] < 0.9 * s.window or self.rms <= s.rates_rms:
            return None  # not a full window yet, or calm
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
