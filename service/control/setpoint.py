"""What is sent for a command: body rates, or an attitude that is safe to hold.

The feedback laws command body rates (Paper II; Paper IV Eq. (9)). A rate setpoint held by the
autopilot after the daemon stops keeps the vehicle turning until its offboard loss timeout
(1 s in PX4: a roll through 180 degrees). Sent as an attitude instead, the same command is the
attitude the vehicle would reach by turning at those rates for one time constant of the
autopilot's attitude loop, tau = 1 / gain (PX4: rates = MC_ROLL_P etc. times the attitude
error): the autopilot then asks for about the commanded rates while the setpoint is fresh, and
holds that attitude, with bounded tilt, once it goes stale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numba import njit

from protocol import frames


_shepperd = njit(cache=True, nogil=True)(frames.shepperd)


@njit(cache=True, nogil=True)
def attitude_setpoint(R_zup_flu: np.ndarray, rates_flu: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """The attitude (quaternion w, x, y, z, NED -> FRD) that the autopilot's P attitude loop with
    ``gains`` (roll, pitch, yaw [1/s]) turns into ``rates_flu`` from attitude ``R_zup_flu``:
    ``R_zup_flu`` in NED/FRD (:func:`protocol.frames.rot_zup_to_ned`) turned by the rotation
    vector rates / gains (FRD). Compiled: in numpy this was 30 us of every tick, 120 us in the
    daemon's cache-cold ticks."""
    phi = np.array([rates_flu[0], -rates_flu[1], -rates_flu[2]]) / gains  # rotation vector, body FRD
    angle = math.sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
    w2, x2, y2, z2 = 1.0, 0.0, 0.0, 0.0
    if angle > 1e-12:
        half = np.sin(angle / 2) * phi / angle
        w2, x2, y2, z2 = np.cos(angle / 2), half[0], half[1], half[2]
    ned = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            ned[i, j] = R_zup_flu[i, j] if (i == 0) == (j == 0) else -R_zup_flu[i, j]
    w1, x1, y1, z1 = _shepperd(ned)
    q = np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                  w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
    return q / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])


class SetpointKind(StrEnum):
    RATES = "rates"  #: body rates + thrust (type_mask 128)
    ATTITUDE = "attitude"  #: attitude + thrust (type_mask 7)


@dataclass(frozen=True)
class SetpointSettings:
    """How commands are sent; ``gains`` must be the autopilot's MC_ROLL_P, MC_PITCH_P, MC_YAW_P."""

    kind: SetpointKind = SetpointKind.ATTITUDE
    gains: tuple[float, float, float] = (6.5, 6.5, 2.8)  #: PX4's defaults

    def __post_init__(self) -> None:
        SetpointKind(self.kind)
        gains = np.asarray(self.gains, dtype=float)
        if gains.shape != (3,) or not np.all(np.isfinite(gains)) or not np.all(gains > 0):
            raise ValueError(f"attitude gains must be 3 finite numbers > 0, got {self.gains}")

    def attitude(self, R_zup_flu: np.ndarray | None, rates_flu: np.ndarray) -> np.ndarray | None:
        """The attitude to send for a command, or None to send its rates (the RATES kind, or no
        attitude known yet)."""
        if self.kind is SetpointKind.RATES or R_zup_flu is None:
            return None
        return attitude_setpoint(np.ascontiguousarray(R_zup_flu, dtype=float),
                                 np.asarray(rates_flu, dtype=float), np.asarray(self.gains, dtype=float))
