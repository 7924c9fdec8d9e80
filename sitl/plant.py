"""Simulated quadcopter: 6-DoF rigid body, first-order motors, drag, wind, ground contact.

World frame local NED (z down, ground at z = 0), body FRD, quaternion (w, x, y, z) body -> world.
Richer than the planner's model on purpose. Every effect below is on by default and can be
switched off on its own through :class:`PlantConfig`:

* motors: first-order lag ``motor_tau`` from commanded to actual rotor thrust, saturated to the
  airframe's [rotor_thrust_min, rotor_thrust_max] (speed saturation, expressed in thrust);
* rotor drag: a force -m k_r v_rel^perp, linear in the air-relative velocity orthogonal to the
  rotor axis;
* body drag: a quadratic force -c_b |v_rel| v_rel;
* wind: a constant vector plus gusts (Ornstein-Uhlenbeck, std ``gust_std``, correlation time
  ``gust_tau``);
* ground contact: no sinking below z = 0; horizontal friction; ``landed`` while resting there.

Estimate noise, latency and command loss belong to the link and live in :mod:`sitl.link`.
Deterministic for a given seed; ``step`` is pure fast-time stepping, no clock, no sockets.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from protocol.frames import GRAVITY, quat_multiply, quat_to_rot

from .ratecontrol import Airframe, RateController


@dataclass(frozen=True)
class PlantConfig:
    airframe: Airframe = field(default_factory=Airframe)
    rate_tau: float = 0.02  #: closed rate-loop time constant [s]
    motor_tau: float = 0.025  #: motor thrust lag [s]; 0 disables
    rotor_drag: float = 0.3  #: k_r [1/s]; 0 disables
    body_drag: float = 0.01  #: c_b [kg/m]; 0 disables
    wind: tuple[float, float, float] = (0.5, 0.0, 0.0)  #: constant wind, NED [m/s]
    gust_std: float = 0.2  #: [m/s]; 0 disables gusts
    gust_tau: float = 2.0  #: [s]
    ground: bool = True
    dt: float = 0.001  #: integration step [s]
    seed: int = 0


@dataclass
class PlantState:
    pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    rates: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotor_thrust: np.ndarray = field(default_factory=lambda: np.zeros(4))
    landed: bool = True
    time: float = 0.0


class Plant:
    """Steppable vehicle: ``step(duration, rates_cmd, accel_cmd)`` in fast time."""

    def __init__(self, config: PlantConfig | None = None, state: PlantState | None = None):
        self.config = config or PlantConfig()
        self.state = state or PlantState()
        self.controller = RateController(self.config.airframe, self.config.rate_tau)
        self._rng = np.random.default_rng(self.config.seed)
        self._gust = np.zeros(3)
        self._inertia = np.array(self.config.airframe.inertia)
        self._alloc = self.config.airframe.allocation()

    @classmethod
    def hovering(cls, config: PlantConfig | None = None, pos=(0.0, 0.0, -5.0)) -> "Plant":
        """Airborne at ``pos`` (NED), level, rotors at hover thrust."""
        config = config or PlantConfig()
        af = config.airframe
        state = PlantState(pos=np.array(pos, dtype=float), landed=False,
                           rotor_thrust=np.full(4, af.mass * GRAVITY / 4))
        return cls(config, state)

    @property
    def rotation(self) -> np.ndarray:
        return quat_to_rot(self.state.quat)

    def specific_force(self) -> float:
        """Actual mass-normalised collective thrust [m/s^2]."""
        return float(self.state.rotor_thrust.sum() / self.config.airframe.mass)

    def wind(self) -> np.ndarray:
        return np.array(self.config.wind) + self._gust

    def step(self, duration: float, rates_cmd, accel_cmd: float, motors_on: bool = True) -> None:
        """Advance ``duration`` seconds holding body-rate (FRD) and thrust (m/s^2) commands."""
        steps = max(1, int(round(duration / self.config.dt)))
        rates_cmd = np.asarray(rates_cmd, dtype=float)
        for _ in range(steps):
            self._step_once(rates_cmd, accel_cmd, motors_on)

    def _step_once(self, rates_cmd, accel_cmd, motors_on) -> None:
        c, s, af, dt = self.config, self.state, self.config.airframe, self.config.dt
        if motors_on:
            target = self.controller.update(s.rates, rates_cmd, accel_cmd)
        else:
            target = np.zeros(4)
        if c.motor_tau > 0:
            s.rotor_thrust = s.rotor_thrust + (target - s.rotor_thrust) * (1 - np.exp(-dt / c.motor_tau))
        else:
            s.rotor_thrust = target
        wrench = self._alloc @ s.rotor_thrust
        R = quat_to_rot(s.quat)
        body_z = R[:, 2]
        force = -wrench[0] * body_z + af.mass * GRAVITY * np.array([0.0, 0.0, 1.0])
        if c.gust_std > 0:
            a = np.exp(-dt / c.gust_tau)
            self._gust = a * self._gust + c.gust_std * np.sqrt(1 - a * a) * self._rng.standard_normal(3)
        v_rel = s.vel - self.wind()
        if c.rotor_drag > 0:
            v_perp = v_rel - body_z * (body_z @ v_rel)
            force -= af.mass * c.rotor_drag * v_perp
        if c.body_drag > 0:
            force -= c.body_drag * np.linalg.norm(v_rel) * v_rel
        torque = wrench[1:]
        ang_acc = (torque - np.cross(s.rates, self._inertia * s.rates)) / self._inertia
        s.vel = s.vel + force / af.mass * dt
        s.pos = s.pos + s.vel * dt
        s.rates = s.rates + ang_acc * dt
        angle = np.linalg.norm(s.rates) * dt
        if angle > 0:
            axis = s.rates / np.linalg.norm(s.rates)
            dq = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
            s.quat = quat_multiply(s.quat, dq)
            s.quat /= np.linalg.norm(s.quat)
        if c.ground and s.pos[2] >= 0.0:
            s.pos[2] = 0.0
            if s.vel[2] > 0:
                s.vel[2] = 0.0
            pushing_up = wrench[0] * body_z[2] < -af.mass * GRAVITY  # thrust up exceeds weight
            if not pushing_up:
                s.vel[:2] *= np.exp(-dt / 0.05)  # friction
                s.rates *= np.exp(-dt / 0.02)
                s.landed = True
            else:
                s.landed = False
        else:
            s.landed = False
        s.time += dt
