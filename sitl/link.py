"""Link effects between the simulated vehicle and its offboard client: latency, noise, loss.

Pure and clocked by the simulation time. Setpoints are dropped with ``packet_loss`` and act
``command_latency`` after arrival; estimates describe the vehicle ``estimate_latency`` ago, with
white noise on position, velocity and attitude. Seeded, so a flight is reproducible.
"""

from __future__ import annotations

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
        self._history: deque[PlantState] = deque()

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

    def record(self, state: PlantState) -> None:
        """Keep a copy of the true state, for the delayed estimate."""
        self._history.append(PlantState(state.pos.copy(), state.vel.copy(), state.quat.copy(),
                                        state.rates.copy(), state.rotor_thrust.copy(), state.landed,
                                        state.time))
        latest = state.time - self.effects.estimate_latency
        while len(self._history) > 1 and self._history[1].time <= latest:
            self._history.popleft()

    def estimate(self, current: PlantState) -> PlantState:
        """The delayed, noisy state the vehicle reports (``current`` before any history exists)."""
        fx = self.effects
        st = self._history[0] if self._history else current
        noise = self._rng.standard_normal(9)
        # A small body-frame rotation with angle att_noise * noise per axis.
        q = quat_multiply(st.quat, np.concatenate([[1.0], 0.5 * fx.att_noise * noise[6:9]]))
        rates = st.rates + fx.rate_noise * self._rng.standard_normal(3) if fx.rate_noise > 0 \
            else st.rates.copy()
        return PlantState(st.pos + fx.pos_noise * noise[:3], st.vel + fx.vel_noise * noise[3:6],
                          q / np.linalg.norm(q), rates, st.rotor_thrust, st.landed, st.time)
