"""The cascaded feedback-linearising tracking controller of Paper IV Sec. 2.2, Eqs. (5)-(9).

Per axis a second-order position loop gives the desired acceleration (5); the thrust enforces the
vertical one (6); the desired thrust-axis components R13, R23 (7) are reached as first-order
systems with time constant tau_rp (8), converted to body rates by inverting the kinematics (9);
the heading is held by a proportional loop on the yaw. The on-board rate loop (10) is the
autopilot's. Frames: z-up world, FLU body; R is body -> world, R_ij row i, column j.

The closed loop from the set point to the position is approximately Eq. (11), three decoupled
second-order systems with (tau_i, zeta_i): :func:`service.learning.ilc.simple_model`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from protocol.frames import GRAVITY as G


@njit(cache=True)
def heading_of(R: np.ndarray) -> float:
    """Heading [rad] of the body x axis in the z-up world (counter-clockwise from north)."""
    return math.atan2(R[1, 0], R[0, 0])


@njit(cache=True)
def heading_rate(gain: float, heading: float, R: np.ndarray) -> float:
    """Proportional heading hold: wz [rad/s] from the wrapped heading error."""
    return gain * ((heading - heading_of(R) + math.pi) % (2 * math.pi) - math.pi)


@dataclass(frozen=True)
class TrackingGains:
    tau_xy: float = 0.35  #: horizontal position loop time constant [s]
    zeta_xy: float = 0.7
    tau_z: float = 0.3
    zeta_z: float = 0.8
    tau_rp: float = 0.1  #: reduced-attitude loop time constant [s] (Eq. (8))
    heading_gain: float = 2.0  #: [1/s]
    feed_forward: bool = False  #: add the reference's velocity/acceleration (Sec. 2.2 end); off as in the thesis
    thrust_min: float = 1.0  #: [m/s^2] the airframe's range (the SITL: 1..20), with
    thrust_max: float = 19.5  #: a little headroom left for attitude control at the top
    rate_max: float = 10.0  #: [rad/s] body-rate command limit (the airframe's)

    def __post_init__(self) -> None:
        if not 0 < self.thrust_min < G < self.thrust_max:
            raise ValueError(f"need 0 < thrust_min < g < thrust_max, got {self.thrust_min}, {self.thrust_max}")
        for name in ("tau_xy", "zeta_xy", "tau_z", "zeta_z", "tau_rp", "heading_gain"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")


def demanded_acceleration(gains: TrackingGains, pos: np.ndarray, vel: np.ndarray, set_pos: np.ndarray,
                          set_vel=None, set_acc=None) -> np.ndarray:
    """Eq. (5)'s desired acceleration (z-up), before the thrust range limits it."""
    tau = np.array([gains.tau_xy, gains.tau_xy, gains.tau_z])
    zeta = np.array([gains.zeta_xy, gains.zeta_xy, gains.zeta_z])
    vel_err = vel if set_vel is None or not gains.feed_forward else vel - set_vel
    acc = (set_pos - pos) / tau**2 - 2 * zeta / tau * vel_err
    if gains.feed_forward and set_acc is not None:
        acc = acc + set_acc
    return acc


def track(gains: TrackingGains, pos: np.ndarray, vel: np.ndarray, R: np.ndarray,
          set_pos: np.ndarray, heading: float, set_vel=None, set_acc=None) -> tuple[np.ndarray, float]:
    """Body rates (FLU) and mass-normalised thrust for the set point (Eqs. (5)-(9))."""
    return command_for(gains, demanded_acceleration(gains, pos, vel, set_pos, set_vel, set_acc), R, heading)


def command_for(gains: TrackingGains, acc: np.ndarray, R: np.ndarray, heading: float) -> tuple[np.ndarray, float]:
    """Eqs. (6)-(9): body rates (FLU) and thrust for Eq. (5)'s acceleration ``acc`` (limited in
    place to what the thrust range allows)."""
    # Saturation, altitude first: the vertical specific force within the thrust range, the
    # horizontal acceleration within what the remaining thrust allows.
    a_min, a_max = gains.thrust_min, gains.thrust_max
    fz = min(max(acc[2] + G, a_min), a_max * 0.98)
    horizontal = math.hypot(acc[0], acc[1])
    room = math.sqrt(a_max**2 - fz**2)
    if horizontal > room:
        acc[0:2] *= room / horizontal
    R33 = max(R[2, 2], 0.2)  # never divide by a vehicle on its side
    thrust = float(np.clip(fz / R33, a_min, a_max))  # (6)
    norm_f = math.sqrt(fz**2 + min(horizontal, room) ** 2)
    R13_set, R23_set = acc[0] / norm_f, acc[1] / norm_f  # (7), on the feasible thrust vector
    R13_dot = (R13_set - R[0, 2]) / gains.tau_rp  # (8)
    R23_dot = (R23_set - R[1, 2]) / gains.tau_rp
    wx, wy = np.array([[R[1, 0], -R[0, 0]], [R[1, 1], -R[0, 1]]]) @ [R13_dot, R23_dot] / R33  # (9)
    tilt_rate = math.hypot(wx, wy)
    if tilt_rate > gains.rate_max:  # saturate along the wanted direction, not per axis
        wx, wy = wx * gains.rate_max / tilt_rate, wy * gains.rate_max / tilt_rate
    wz = heading_rate(gains.heading_gain, heading, R)
    return np.array([wx, wy, float(np.clip(wz, -gains.rate_max, gains.rate_max))]), thrust
