"""A thrown ball's state and drag from motion-capture sightings, and its predicted flight
(issue 13; thesis Paper III Sec. 6.1: "a Kalman filter combined with a drag coefficient
estimator", after its ref. [21]).

An extended Kalman filter on x = (p, v, k), local NED: p' = v, v' = g e_d - k |v| v, k' = 0 (a
slow random walk), with the sightings' positions as measurements. The drag k is per unit mass
[1/m]. The model is the service's own first-principles one, not the SITL's code: in flight the
ball is whatever the tracker sees. Pure, clocked by the sightings' own times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from protocol.frames import GRAVITY

DOWN = np.array([0.0, 0.0, GRAVITY])


@dataclass(frozen=True)
class TrackerSettings:
    position_noise: float = 0.003  #: [m] std of a sighting
    accel_noise: float = 0.2  #: [m/s^2] white acceleration noise (spin, unmodelled drag)
    drag_walk: float = 0.02  #: [1/(m sqrt(s))] random walk of the drag
    drag_prior: float = 0.1  #: [1/m] initial drag estimate
    drag_prior_std: float = 0.1
    speed_prior_std: float = 10.0  #: [m/s] initial velocity uncertainty (velocity 0)
    max_gap: float = 0.2  #: [s] a longer gap between sightings restarts the filter
    #: [m] a sighting this many standard deviations from the prediction is rejected
    gate_sigmas: float = 6.0


@njit(cache=True)
def _derivative(vel, drag, g):
    """v' of a ball with quadratic drag, NED: g e_d - k |v| v."""
    acc = -drag * math.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2]) * vel
    acc[2] += g
    return acc


@njit(cache=True)
def _flight(pos, vel, drag, g, horizon, step):
    """RK4 from ``pos``, ``vel`` (NED) for ``horizon`` seconds or until the ground: (times from 0,
    positions). Compiled: the mission predicts every tick, and in numpy the 300 steps of a flight
    took 6 ms."""
    n = int(horizon / step) + 2
    times, points = np.empty(n), np.empty((n, 3))
    times[0], points[0] = 0.0, pos
    p, v = pos.copy(), vel.copy()
    m = 1
    while m < n and times[m - 1] < horizon and p[2] < 0.0:
        a1 = _derivative(v, drag, g)
        a2 = _derivative(v + 0.5 * step * a1, drag, g)
        a3 = _derivative(v + 0.5 * step * a2, drag, g)
        a4 = _derivative(v + step * a3, drag, g)
        p = p + step * (v + step / 6 * (a1 + a2 + a3))
        v = v + step / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        times[m], points[m] = times[m - 1] + step, p
        m += 1
    return times[:m], points[:m]


@dataclass(frozen=True)
class BallEstimate:
    time: float
    pos: np.ndarray
    vel: np.ndarray
    drag: float
    pos_std: float  #: [m] largest position standard deviation
    vel_std: float
    sightings: int  #: since the filter (re)started

    def predict(self, horizon: float, step: float = 0.005) -> tuple[np.ndarray, np.ndarray]:
        """Times (from this estimate's, inclusive) and NED positions of the predicted flight over
        ``horizon`` seconds, or until it reaches the ground; RK4 at ``step``."""
        times, points = _flight(self.pos, self.vel, self.drag, GRAVITY, horizon, step)
        return self.time + times, points


def warm_up() -> None:
    """Compile (or load) the prediction's kernel now, not in a tick."""
    BallEstimate(0.0, np.array([0.0, 0.0, -1.0]), np.zeros(3), 0.1, 0.0, 0.0, 1).predict(0.01)


class BallTracker:
    """``update`` with each sighting; ``estimate`` once there is one."""

    def __init__(self, settings: TrackerSettings | None = None):
        self.settings = settings or TrackerSettings()
        self.throw: int | None = None
        self.rejected = 0
        self._x: np.ndarray | None = None
        self._P: np.ndarray | None = None
        self._time = -math.inf
        self._count = 0

    def _start(self, time: float, throw: int, pos: np.ndarray) -> None:
        s = self.settings
        self.throw, self._time, self._count = throw, time, 1
        self._x = np.concatenate((pos, np.zeros(3), [s.drag_prior]))
        self._P = np.diag([s.position_noise ** 2] * 3 + [s.speed_prior_std ** 2] * 3 + [s.drag_prior_std ** 2])

    def update(self, time: float, throw: int, pos: np.ndarray) -> bool:
        """Take one sighting; False if it was rejected (non-finite, out of order, or outside the
        gate). A new throw number or a long gap restarts the filter."""
        s = self.settings
        pos = np.asarray(pos, dtype=float)
        if not np.all(np.isfinite(pos)) or not math.isfinite(time):
            self.rejected += 1
            return False
        if self._x is None or throw != self.throw or time - self._time > s.max_gap:
            self._start(time, throw, pos)
            return True
        dt = time - self._time
        if dt <= 0:
            self.rejected += 1
            return False
        x, P = self._predict(dt)
        innovation = pos - x[:3]
        S = P[:3, :3] + s.position_noise ** 2 * np.eye(3)
        if innovation @ np.linalg.solve(S, innovation) > s.gate_sigmas ** 2:
            self.rejected += 1
            return False
        K = P[:, :3] @ np.linalg.inv(S)
        self._x = x + K @ innovation
        self._x[6] = max(self._x[6], 0.0)
        I_KH = np.eye(7)
        I_KH[:, :3] -= K
        self._P = I_KH @ P @ I_KH.T + s.position_noise ** 2 * K @ K.T  # Joseph form
        self._time, self._count = time, self._count + 1
        return True

    def _predict(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The state and covariance ``dt`` after the last update (one Euler step: dt ~ 5 ms)."""
        s, x = self.settings, self._x
        v, k = x[3:6], x[6]
        speed = math.sqrt(v @ v)
        acc = DOWN - k * speed * v
        predicted = np.concatenate((x[:3] + v * dt + 0.5 * acc * dt * dt, v + acc * dt, [k]))
        dacc_dv = -k * (speed * np.eye(3) + (np.outer(v, v) / speed if speed > 0 else 0.0))
        F = np.eye(7)
        F[:3, 3:6] = np.eye(3) * dt
        F[3:6, 3:6] += dacc_dv * dt
        F[3:6, 6] = -speed * v * dt
        Q = np.zeros((7, 7))
        qa = s.accel_noise ** 2
        Q[:3, :3] = np.eye(3) * qa * dt ** 3 / 3
        Q[:3, 3:6] = Q[3:6, :3] = np.eye(3) * qa * dt ** 2 / 2
        Q[3:6, 3:6] = np.eye(3) * qa * dt
        Q[6, 6] = s.drag_walk ** 2 * dt
        return predicted, F @ self._P @ F.T + Q

    def estimate(self) -> BallEstimate | None:
        if self._x is None:
            return None
        x, P = self._x, self._P
        return BallEstimate(self._time, x[:3].copy(), x[3:6].copy(), float(x[6]),
                            float(math.sqrt(max(np.diag(P)[:3]))), float(math.sqrt(max(np.diag(P)[3:6]))),
                            self._count)
