"""Paper I Sec. 6.2: the cascaded linear controller the minimum time benchmarks.

Hover linearisation (Eqs. (37)-(39)), a first-order pitch loop (Eq. (40)), PD loops on height
(Eq. (41), with the hover feed-forward g that the extracted text drops) and on horizontal
position through the desired pitch (Eq. (42)), saturated as the vehicle is (Table 1, and
|theta_d| <= pi/2), flown on the nonlinear model (Eqs. (3)-(5)). A maneuver ends when the
position error stays within 1 % of the distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .model import Vehicle2D


@dataclass(frozen=True)
class LinearGains:
    """Table 2, tuned by hand in the Flying Machine Arena."""

    tau_theta: float = 0.18
    tau_x: float = 0.35
    zeta_x: float = 0.95
    tau_z: float = 0.25
    zeta_z: float = 0.8


def settle_time(vehicle: Vehicle2D, x_target: float, z_target: float, gains: LinearGains = LinearGains(),
                dt: float = 1e-3, horizon: float = 30.0) -> float:
    """Seconds from rest at the origin until the position error stays within 1 % of the
    distance; inf if it has not by ``horizon``."""
    distance = math.hypot(x_target, z_target)
    if not distance > 0:
        raise ValueError("the target must differ from the start")
    g, band = vehicle.g, 0.01 * distance
    x = xd = z = zd = theta = 0.0
    last_outside = 0.0
    for k in range(int(horizon / dt)):
        t = k * dt
        if math.hypot(x - x_target, z - z_target) > band:
            last_outside = t
        elif t - last_outside > 5.0:  # settled for good: the loops are linear and damped here
            return last_outside
        theta_d = float(np.clip((-2 * gains.zeta_x / gains.tau_x * xd - (x - x_target) / gains.tau_x ** 2) / g,
                                -math.pi / 2, math.pi / 2))
        rate = float(np.clip((theta_d - theta) / gains.tau_theta, -vehicle.omega_max, vehicle.omega_max))
        thrust = float(np.clip(g - 2 * gains.zeta_z / gains.tau_z * zd - (z - z_target) / gains.tau_z ** 2,
                               vehicle.a_min, vehicle.a_max))
        # Eqs. (3)-(5), semi-implicit Euler at 1 ms
        xd += thrust * math.sin(theta) * dt
        zd += (thrust * math.cos(theta) - g) * dt
        x += xd * dt
        z += zd * dt
        theta += rate * dt
    return math.inf
