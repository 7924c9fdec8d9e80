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

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from protocol.frames import flu_to_frd, quat_multiply, rot_to_quat, rot_zup_to_ned


def attitude_setpoint(R_zup_flu: np.ndarray, rates_flu: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """The attitude (quaternion w, x, y, z, NED -> FRD) that the autopilot's P attitude loop with
    ``gains`` (roll, pitch, yaw [1/s]) turns into ``rates_flu`` from attitude ``R_zup_flu``."""
    phi = flu_to_frd(rates_flu) / np.asarray(gains, dtype=float)  # rotation vector, body FRD
    angle = float(np.linalg.norm(phi))
    turn = np.array([1.0, 0.0, 0.0, 0.0])
    if angle > 1e-12:
        turn = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * phi / angle])
    q = quat_multiply(rot_to_quat(rot_zup_to_ned(R_zup_flu)), turn)
    return q / np.linalg.norm(q)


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
        return attitude_setpoint(R_zup_flu, rates_flu, self.gains)
