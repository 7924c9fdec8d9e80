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
from numba import njit

from protocol.frames import GRAVITY, quat_to_rot

from .ratecontrol import (AIRMODE_DISABLED, AIRMODE_ROLL_PITCH, AIRMODE_ROLL_PITCH_YAW, Airframe, attitude_loop,
                          rate_loop)


@dataclass(frozen=True)
class PlantConfig:
    airframe: Airframe = field(default_factory=Airframe)
    rate_tau: float = 0.02  #: closed rate-loop time constant [s]
    motor_tau: float = 0.025  #: motor thrust lag [s]; 0 disables
    #: PX4's MC_AIRMODE for the mixer (:func:`sitl.ratecontrol.mix_torques`): 0, PX4's own
    #: default and this SITL's, never raises the thrust to make room for the torques; 2 keeps
    #: every torque by raising it (README, "The SITL's mixer")
    airmode: int = 0
    rotor_drag: float = 0.3  #: k_r [1/s]; 0 disables
    body_drag: float = 0.01  #: c_b [kg/m]; 0 disables
    wind: tuple[float, float, float] = (0.5, 0.0, 0.0)  #: constant wind, NED [m/s]
    gust_std: float = 0.2  #: [m/s]; 0 disables gusts
    gust_tau: float = 2.0  #: [s]
    ground: bool = True
    dt: float = 0.001  #: integration step [s]
    seed: int = 0

    def __post_init__(self) -> None:
        if self.airmode not in (AIRMODE_DISABLED, AIRMODE_ROLL_PITCH, AIRMODE_ROLL_PITCH_YAW):
            raise ValueError(f"airmode must be 0, 1 or 2 (PX4's MC_AIRMODE), got {self.airmode!r}")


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
        c, af = self.config, self.config.airframe
        self._rng = np.random.default_rng(c.seed)
        self._gust = np.zeros(3)
        self._inertia = np.array(af.inertia, dtype=float)
        self._alloc = af.allocation()
        self._mix = np.linalg.inv(self._alloc)
        self._params = np.array([af.mass, af.a_min, af.a_max, af.rotor_thrust_min, af.rotor_thrust_max,
                                 c.rate_tau, c.motor_tau, c.rotor_drag, c.body_drag, *c.wind,
                                 c.gust_std, c.gust_tau, float(c.ground), c.dt, float(c.airmode)])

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
        self._run(max(1, int(round(duration / self.config.dt))), rates_cmd, accel_cmd, motors_on, _NO_RECORD,
                  _NO_ATTITUDE, _NO_ATTITUDE)

    def stretch(self, steps: int, rates_cmd, accel_cmd: float, motors_on: bool = True,
                attitude: np.ndarray | None = None, attitude_gains: np.ndarray | None = None) -> np.ndarray:
        """:meth:`step` over ``steps`` integration steps, the same to the bit as as many calls of
        one step each, and the state after each step: rows [x (17, as in the kernel), time,
        landed]. With an ``attitude``, each step's rates are the attitude loop's with
        ``attitude_gains``, as the autopilot would command them before the step."""
        trajectory = np.empty((steps, TRAJECTORY_COLUMNS))
        if attitude is None:
            attitude = attitude_gains = _NO_ATTITUDE
        self._run(steps, rates_cmd, accel_cmd, motors_on, trajectory, attitude, attitude_gains)
        return trajectory

    def _run(self, steps: int, rates_cmd, accel_cmd: float, motors_on: bool, trajectory: np.ndarray,
             attitude: np.ndarray, attitude_gains: np.ndarray) -> None:
        """``steps`` steps of the kernel from the state, which it updates; the time by repeated
        addition of the step, as one step at a time."""
        c, s = self.config, self.state
        noise = self._rng.standard_normal((steps, 3)) if c.gust_std > 0 else np.zeros((steps, 3))
        x = np.concatenate((s.pos, s.vel, s.quat, s.rates, s.rotor_thrust))
        landed, s.time = _integrate(x, self._gust, np.asarray(rates_cmd, dtype=float), float(accel_cmd),
                                    motors_on, noise, self._params, self._inertia, self._alloc, self._mix,
                                    s.time, trajectory, attitude, attitude_gains)
        s.pos, s.vel, s.quat, s.rates, s.rotor_thrust = x[0:3], x[3:6], x[6:10], x[10:13], x[13:17]
        s.landed = bool(landed)


# Indices into the kernel's parameter vector.
(_MASS, _A_MIN, _A_MAX, _LO, _HI, _RATE_TAU, _MOTOR_TAU, _ROTOR_DRAG, _BODY_DRAG, _WIND_N, _WIND_E,
 _WIND_D, _GUST_STD, _GUST_TAU, _GROUND, _DT, _AIRMODE) = range(17)
_FRICTION_TAU, _SPIN_DOWN_TAU = 0.05, 0.02  #: [s] ground contact: sliding and rotation decay
TRAJECTORY_COLUMNS = 19  #: :meth:`Plant.stretch`'s rows: the kernel's x, time, landed
_NO_RECORD = np.empty((0, TRAJECTORY_COLUMNS))
_NO_ATTITUDE = np.empty(0)  #: the kernel's "rates, not an attitude" (and no gains)


@njit(cache=True)
def _integrate(x, gust, rates_cmd, accel_cmd, motors_on, noise, p, inertia, alloc, mix, time, trajectory,
               attitude, attitude_gains):
    """``len(noise)`` explicit-Euler steps of the rigid body in place; x = [pos, vel, quat (w, x,
    y, z), body rates, rotor thrusts] (NED, FRD), ``gust`` the wind gust state, from ``time``.
    Whether it ends resting on the ground, and the time then; each step's state into the rows of
    ``trajectory`` if it has any. With an ``attitude`` (NED -> FRD, w first), the rates are the
    autopilot's attitude loop's towards it (:func:`.ratecontrol.attitude_loop`), at each step."""
    mass, dt = p[_MASS], p[_DT]
    g_force = mass * GRAVITY
    motor_gain = 1.0 - np.exp(-dt / p[_MOTOR_TAU]) if p[_MOTOR_TAU] > 0 else 1.0
    gust_a = np.exp(-dt / p[_GUST_TAU]) if p[_GUST_TAU] > 0 else 0.0
    landed = False
    command = rates_cmd.copy()
    for k in range(noise.shape[0]):
        pos, vel, q, w, rotor = x[0:3], x[3:6], x[6:10], x[10:13], x[13:17]
        if attitude.shape[0]:
            command[:] = attitude_loop(q, attitude, attitude_gains)
        if motors_on:
            target = rate_loop(w, command, accel_cmd, inertia, mix, mass, p[_A_MIN], p[_A_MAX],
                               p[_LO], p[_HI], p[_RATE_TAU], int(p[_AIRMODE]))
        else:
            target = np.zeros(4)
        rotor += (target - rotor) * motor_gain
        wrench = alloc @ rotor
        qw, qx, qy, qz = q[0], q[1], q[2], q[3]
        body_z = np.array([2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)])
        force = -wrench[0] * body_z
        force[2] += g_force
        if p[_GUST_STD] > 0:
            gust[:] = gust_a * gust + p[_GUST_STD] * np.sqrt(1 - gust_a * gust_a) * noise[k]
        v_rel = vel - np.array([p[_WIND_N], p[_WIND_E], p[_WIND_D]]) - gust
        if p[_ROTOR_DRAG] > 0:
            force -= mass * p[_ROTOR_DRAG] * (v_rel - body_z * (body_z @ v_rel))
        if p[_BODY_DRAG] > 0:
            force -= p[_BODY_DRAG] * np.sqrt(v_rel @ v_rel) * v_rel
        iw = inertia * w
        gyro = np.array([w[1] * iw[2] - w[2] * iw[1], w[2] * iw[0] - w[0] * iw[2],
                         w[0] * iw[1] - w[1] * iw[0]])
        vel += force / mass * dt
        pos += vel * dt
        w += (wrench[1:] - gyro) / inertia * dt
        speed = np.sqrt(w @ w)
        if speed * dt > 0:
            half = speed * dt / 2
            s = np.sin(half) / speed
            dw, dx, dy, dz = np.cos(half), s * w[0], s * w[1], s * w[2]
            q[:] = np.array([qw * dw - qx * dx - qy * dy - qz * dz, qw * dx + qx * dw + qy * dz - qz * dy,
                             qw * dy - qx * dz + qy * dw + qz * dx, qw * dz + qx * dy - qy * dx + qz * dw])
            q /= np.sqrt(q @ q)
        landed = False
        if p[_GROUND] > 0 and pos[2] >= 0.0:
            pos[2] = 0.0
            vel[2] = min(vel[2], 0.0)
            if not wrench[0] * body_z[2] < -g_force:  # not pushing up harder than its weight
                vel[:2] *= np.exp(-dt / _FRICTION_TAU)
                w *= np.exp(-dt / _SPIN_DOWN_TAU)
                landed = True
        time += dt
        if trajectory.shape[0]:
            trajectory[k, :17] = x
            trajectory[k, 17] = time
            trajectory[k, 18] = landed
    return landed, time
