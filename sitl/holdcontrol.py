"""The simulated autopilot's own position controller, flying HOLD, LAND and a level hover.

A PD law on position and velocity gives the wanted acceleration; the thrust vector it needs is
reached by turning the thrust axis at ``attitude_gain`` (body rates), yaw rate zero. Deliberately
simple: it only has to keep the vehicle safe when the offboard client is not flying it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from protocol.frames import GRAVITY, quat_to_rot

from .plant import PlantState


@dataclass(frozen=True)
class HoldGains:
    position: float = 2.0  #: [1/s^2]
    velocity: float = 2.5  #: [1/s]
    attitude: float = 6.0  #: thrust-axis alignment [1/s]
    land_speed: float = 0.7  #: descent rate in LAND [m/s]


def hold_command(state: PlantState, target: np.ndarray, gains: HoldGains,
                 landing: bool = False, level: bool = False) -> tuple[np.ndarray, float]:
    """Body rates (FRD, rad/s) and mass-normalised thrust holding ``target`` (NED), or, when
    ``landing``, holding its horizontal position while descending at ``land_speed``, or, when
    ``level``, levelling at zero climb rate wherever the vehicle drifts."""
    if level:
        acc = np.array([0.0, 0.0, gains.velocity * -state.vel[2]])
    else:
        vel_ref = np.array([0.0, 0.0, gains.land_speed if landing else 0.0])
        err = target - state.pos
        if landing:
            err[2] = 0.0
        acc = gains.position * err + gains.velocity * (vel_ref - state.vel)
    force = acc - np.array([0.0, 0.0, GRAVITY])  # specific force wanted, NED
    thrust = float(np.linalg.norm(force))
    R = quat_to_rot(state.quat)
    z, wanted = R[:, 2], -force / thrust
    turn = np.array([z[1] * wanted[2] - z[2] * wanted[1], z[2] * wanted[0] - z[0] * wanted[2],
                     z[0] * wanted[1] - z[1] * wanted[0]])  # z x wanted
    rates = gains.attitude * (R.T @ turn)
    rates[2] = 0.0
    return rates, thrust


def climb_command(state: PlantState, climb_rate: float, gains: HoldGains) -> float:
    """Mass-normalised thrust that climbs at ``climb_rate`` [m/s, up] at the present tilt."""
    acc_down = gains.velocity * (-climb_rate - state.vel[2])
    tilt_cos = max(quat_to_rot(state.quat)[2, 2], 0.3)
    return float((GRAVITY - acc_down) / tilt_cos)
