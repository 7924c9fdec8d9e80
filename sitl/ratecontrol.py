"""On-board body-rate loop and mixer, like an autopilot's rate controller (PX4 rate_control).

Pure and compiled: :func:`rate_loop` takes measured and commanded body rates (FRD, rad/s) and a
commanded mass-normalised collective thrust, and returns per-rotor thrusts (N) after allocation
and saturation; the plant calls it every physics step. The loop asks for the angular
acceleration (w_cmd - w) / tau, so with fast motors the closed rate loop is first order with time
constant ``tau`` (Paper II footnote 5: about 20 ms).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass(frozen=True)
class Airframe:
    """Quadrotor in X configuration, body FRD; rotor k at 45 + 90 k degrees, alternating spin."""

    mass: float = 0.5
    arm: float = 0.175  #: centre to rotor [m]: 35 cm between opposite rotors
    inertia: tuple[float, float, float] = (2.5e-3, 2.5e-3, 4.5e-3)
    rotor_thrust_max: float = 2.5  #: [N]; 4 rotors: a_max = 20 m/s^2 at 0.5 kg
    rotor_thrust_min: float = 0.125  #: [N]; a_min = 1 m/s^2
    torque_coeff: float = 0.016  #: rotor drag torque per thrust [m]

    def positions(self) -> np.ndarray:
        ang = np.radians([45.0, 135.0, 225.0, 315.0])
        return self.arm * np.stack([np.cos(ang), np.sin(ang)], axis=1)

    def spins(self) -> np.ndarray:
        return np.array([1.0, -1.0, 1.0, -1.0])

    def allocation(self) -> np.ndarray:
        """[collective thrust, tau_x, tau_y, tau_z] = A @ rotor thrusts (thrust along -z_FRD)."""
        pos = self.positions()
        return np.vstack([np.ones(4), -pos[:, 1], pos[:, 0], self.spins() * self.torque_coeff])

    @property
    def a_max(self) -> float:
        return 4 * self.rotor_thrust_max / self.mass

    @property
    def a_min(self) -> float:
        return 4 * self.rotor_thrust_min / self.mass


#: PX4's MC_AIRMODE values the mixer models (:func:`mix_torques`)
AIRMODE_DISABLED, AIRMODE_ROLL_PITCH, AIRMODE_ROLL_PITCH_YAW = 0, 1, 2


@njit(cache=True)
def rate_loop(rates: np.ndarray, rates_cmd: np.ndarray, accel_cmd: float, inertia: np.ndarray,
              mix: np.ndarray, mass: float, a_min: float, a_max: float, lo: float, hi: float,
              tau: float, airmode: int) -> np.ndarray:
    """Per-rotor thrust commands [N] for the commanded rates (FRD) and mass-normalised thrust.

    The loop asks for the angular acceleration (w_cmd - w) / tau plus the gyroscopic term; ``mix``
    is the inverse of :meth:`Airframe.allocation`, [lo, hi] the rotor thrust range, ``airmode``
    PX4's MC_AIRMODE (:func:`mix_torques`).
    """
    iw = inertia * rates
    torque = np.empty(3)
    torque[0] = inertia[0] * (rates_cmd[0] - rates[0]) / tau + rates[1] * iw[2] - rates[2] * iw[1]
    torque[1] = inertia[1] * (rates_cmd[1] - rates[1]) / tau + rates[2] * iw[0] - rates[0] * iw[2]
    torque[2] = inertia[2] * (rates_cmd[2] - rates[2]) / tau + rates[0] * iw[1] - rates[1] * iw[0]
    collective = min(max(accel_cmd, a_min), a_max) * mass
    return mix_torques(mix, collective, torque, lo, hi, airmode)


@njit(cache=True)
def mix_torques(mix: np.ndarray, collective: float, torque: np.ndarray, lo: float, hi: float,
                airmode: int) -> np.ndarray:
    """Rotor thrusts [N] for a collective thrust [N] and body torques, desaturated as PX4's
    mixer does (ControlAllocationSequentialDesaturation) for its MC_AIRMODE:

    * 0, PX4's default: roll, pitch and thrust mixed; the thrust only ever reduced to unsaturate,
      never raised to make room for the torques; then roll and pitch reduced. Yaw is mixed last
      and reduced to fit (with 15 % headroom at the top), and the thrust reduced again if needed.
    * 1: as 0, but the thrust may also be raised for roll and pitch.
    * 2: every torque kept by shifting the thrust as far as the rotor range allows, the torques
      scaled down only when their spread alone exceeds it.

    Under 1 and 2, braking at low thrust raises the thrust above the command to keep the roll
    and pitch torques (in a 4 m climb's braking, a median 0.9 m/s^2 above it under 2, 0.2 under
    0), which the plans do not expect.
    """
    if airmode == AIRMODE_ROLL_PITCH_YAW:
        thrusts = np.empty(4)
        for i in range(4):
            thrusts[i] = mix[i, 0] * collective + mix[i, 1] * torque[0] + mix[i, 2] * torque[1] \
                + mix[i, 3] * torque[2]
        if thrusts.min() < lo or thrusts.max() > hi:
            diff = thrusts - collective / 4
            spread = diff.max() - diff.min()
            if spread > hi - lo:
                diff *= (hi - lo) / spread
            base = min(max(collective / 4, lo - diff.min()), hi - diff.max())
            thrusts = base + diff
        return np.minimum(np.maximum(thrusts, lo), hi)
    thrusts = mix[:, 0] * collective + mix[:, 1] * torque[0] + mix[:, 2] * torque[1]
    up = mix[:, 0] * collective
    _desaturate(thrusts, up, lo, hi, airmode == AIRMODE_DISABLED)
    _desaturate(thrusts, mix[:, 1] * torque[0], lo, hi, False)
    _desaturate(thrusts, mix[:, 2] * torque[1], lo, hi, False)
    yaw = mix[:, 3] * torque[2]
    thrusts += yaw
    _desaturate(thrusts, yaw, lo, hi + 0.15 * (hi - lo), False)
    _desaturate(thrusts, up, lo, hi, True)
    return np.minimum(np.maximum(thrusts, lo), hi)


@njit(cache=True)
def _desaturation_gain(thrusts: np.ndarray, direction: np.ndarray, lo: float, hi: float) -> float:
    """The gain k that best brings ``thrusts + k direction`` into [lo, hi] (PX4's
    ControlAllocationSequentialDesaturation::computeDesaturationGain)."""
    k_min, k_max = 0.0, 0.0
    for i in range(4):
        if abs(direction[i]) < 1e-12:
            continue
        if thrusts[i] < lo:
            k = (lo - thrusts[i]) / direction[i]
            k_min, k_max = min(k_min, k), max(k_max, k)
        if thrusts[i] > hi:
            k = (hi - thrusts[i]) / direction[i]
            k_min, k_max = min(k_min, k), max(k_max, k)
    return k_min + k_max


@njit(cache=True)
def _desaturate(thrusts: np.ndarray, direction: np.ndarray, lo: float, hi: float,
                reduce_only: bool) -> None:
    """PX4's desaturateActuators: two passes along ``direction``, the second at half gain;
    ``reduce_only`` refuses a gain that would add to the direction's quantity."""
    gain = _desaturation_gain(thrusts, direction, lo, hi)
    if reduce_only and gain > 0.0:
        return
    thrusts += gain * direction
    thrusts += 0.5 * _desaturation_gain(thrusts, direction, lo, hi) * direction


@njit(cache=True)
def attitude_loop(q: np.ndarray, q_sp: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """Body-rate setpoint (FRD, rad/s) turning attitude ``q`` towards ``q_sp`` (both NED -> FRD,
    w first): ``gains`` (roll, pitch, yaw; PX4's MC_ROLL_P, MC_PITCH_P, MC_YAW_P) times the
    rotation vector of q^-1 q_sp, the shorter way round. A held attitude setpoint is thus a
    stable attitude, not a spin."""
    w1, x1, y1, z1 = q[0], -q[1], -q[2], -q[3]
    w2, x2, y2, z2 = q_sp[0], q_sp[1], q_sp[2], q_sp[3]
    w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    v = np.array([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                  w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
    if w < 0.0:
        w, v = -w, -v
    s = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if s < 1e-12:
        return np.zeros(3)
    return gains * (2.0 * np.arctan2(s, w) / s) * v
