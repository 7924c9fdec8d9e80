"""Link effects between the simulated vehicle and its offboard client: latency, noise, loss.

Pure and clocked by the simulation time. Setpoints are dropped with ``packet_loss`` and act
``command_latency`` after arrival; estimates describe the vehicle ``estimate_latency`` ago, with
white noise on position, velocity and attitude. Seeded, so a flight is reproducible.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from protocol.frames import quat_multiply

from .plant import PlantState


@dataclass(frozen=True)
class LinkEffects:
    """The link's settings (their defaults and documentation are :class:`sitl.vehicle.VehicleConfig`'s)."""

    estimate_latency: float
    command_latency: float
    pos_noise: float
    vel_noise: float
    att_noise: float
    rate_noise: float
    packet_loss: float


@dataclass(frozen=True)
class Setpoint:
    """A setpoint as the autopilot's controllers see it: body rates FRD [rad/s] or, when
    ``attitude`` (NED -> FRD, w first) is given, that attitude, which takes precedence as in PX4;
    mass-normalised thrust [m/s^2], or, when ``climb_rate`` [m/s, up] is given, the thrust that
    climb rate needs (ArduPilot's reading of SET_ATTITUDE_TARGET without GUID_OPTIONS bit 3)."""

    rates: np.ndarray
    thrust: float
    attitude: np.ndarray | None = None
    climb_rate: float | None = None


class Link:
    """Delays setpoints and estimates, drops setpoints, adds estimate noise."""

    def __init__(self, effects: LinkEffects, seed: int = 0):
        self.effects = effects
        self._rng = np.random.default_rng(seed)
        self._pending: deque[tuple[float, Setpoint]] = deque()
        self._history: deque[tuple[float, bool, np.ndarray]] = deque()  #: (time, landed, kernel x)

    def send_setpoint(self, now: float, setpoint: Setpoint) -> bool:
        """A setpoint arriving now; False if the link lost it."""
        if self._rng.random() < self.effects.packet_loss:
            return False
        self._pending.append((now + self.effects.command_latency, setpoint))
        return True

    def arrived_setpoint(self, now: float) -> Setpoint | None:
        """The newest setpoint whose latency has elapsed by ``now``, if any arrived since last asked."""
        newest = None
        while self._pending and self._pending[0][0] <= now:
            newest = self._pending.popleft()[1]
        return newest

    def next_arrival(self) -> float:
        """When the oldest setpoint in transit arrives (inf: none is)."""
        return self._pending[0][0] if self._pending else math.inf

    def record(self, state: PlantState) -> None:
        """Keep a copy of the true state, for the delayed estimate."""
        self._history.append((state.time, state.landed, np.concatenate(
            (state.pos, state.vel, state.quat, state.rates, state.rotor_thrust))))
        self._forget(state.time)

    def record_stretch(self, trajectory: np.ndarray) -> None:
        """:meth:`record` each row of :meth:`sitl.plant.Plant.stretch`'s trajectory in turn."""
        for row in trajectory:
            self._history.append((row[17], bool(row[18]), row[:17]))
        self._forget(trajectory[-1, 17])

    def _forget(self, now: float) -> None:
        """Drop the states no estimate can reach back to any more (the newest one as old as the
        latency stays)."""
        latest = now - self.effects.estimate_latency
        while len(self._history) > 1 and self._history[1][0] <= latest:
            self._history.popleft()

    def estimate(self, current: PlantState) -> PlantState:
        """The delayed, noisy state the vehicle reports (``current`` before any history exists)."""
        fx = self.effects
        if self._history:
            time, landed, x = self._history[0]
            pos, vel, quat, rates, rotor_thrust = x[0:3], x[3:6], x[6:10], x[10:13], x[13:17]
        else:
            time, landed = current.time, current.landed
            pos, vel, quat, rates, rotor_thrust = (current.pos, current.vel, current.quat, current.rates,
                                                   current.rotor_thrust)
        noise = self._rng.standard_normal(9)
        # A small body-frame rotation with angle att_noise * noise per axis.
        q = quat_multiply(quat, np.concatenate([[1.0], 0.5 * fx.att_noise * noise[6:9]]))
        rates = rates + fx.rate_noise * self._rng.standard_normal(3) if fx.rate_noise > 0 else rates.copy()
        return PlantState(pos + fx.pos_noise * noise[:3], vel + fx.vel_noise * noise[3:6],
                          q / np.linalg.norm(q), rates, rotor_thrust, landed, time)
