"""Estimate assembly: LOCAL_POSITION_NED, ATTITUDE_QUATERNION and ODOMETRY into one estimate.

Pure (the receive time is passed in). ODOMETRY carries position, velocity and attitude of one
instant, so while it streams it is preferred and the separate messages are ignored.

Every part passes two checks before it is used, and a rejected one leaves the previous parts in
use (the core's staleness check then decides when they are too old, and a failsafe follows):

- finiteness: non-finite values or a degenerate quaternion;
- an innovation gate (:class:`EstimateGate`): the new part must lie where the last accepted one
  could physically have gone in the time between them. A spoofed or glitched estimate a few
  metres off the truth is therefore never flown, whoever sent it; a true jump (an estimator
  reset) starves the core of estimates, which is a failsafe, and the gate re-opens on the next
  part once nothing has passed it for ``reopen_after``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.mavlink import PositionNed, attitude_of, body_rates_of, position_of

from .core import Estimate

ESTIMATE_MESSAGES = ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "ODOMETRY")
ODOMETRY_PREFERRED_FOR = 0.5  #: [s] after an ODOMETRY during which the separate messages are ignored


@dataclass(frozen=True)
class EstimateGate:
    """How far an estimate may move between two parts (NED metres, m/s, rad).

    Over ``dt`` the position may leave the last one's straight-line extrapolation by
    ``accel * dt^2 / 2 + position_noise``, the velocity change by ``accel * dt + velocity_noise``,
    the attitude turn by ``rate * dt + attitude_noise``. The defaults are twice what the default
    vehicle can do (thrust 20 m/s^2 plus gravity; 10 rad/s) plus the noise of a real estimator.
    """

    accel: float = 60.0  #: [m/s^2]
    rate: float = 20.0  #: [rad/s]
    position_noise: float = 0.3  #: [m]
    velocity_noise: float = 1.0  #: [m/s]
    attitude_noise: float = 0.2  #: [rad]
    reopen_after: float = 1.0  #: [s] without an accepted part, after which the next one is accepted

    def __post_init__(self) -> None:
        for name in ("accel", "rate", "position_noise", "velocity_noise", "attitude_noise", "reopen_after"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"estimate gate {name} must be finite and > 0, got {value}")

    def position_jump(self, last: tuple[float, PositionNed], new: PositionNed, now: float) -> str | None:
        """Why ``new`` (received at ``now``) cannot follow ``last``, or None."""
        t, old = last
        dt = max(now - t, 0.0)
        off = float(np.linalg.norm(new.pos - (old.pos + old.vel * dt)))
        dv = float(np.linalg.norm(new.vel - old.vel))
        if off > self.accel * dt * dt / 2 + self.position_noise:
            return f"position jumped {off:.2f} m in {dt:.3f} s"
        if dv > self.accel * dt + self.velocity_noise:
            return f"velocity jumped {dv:.2f} m/s in {dt:.3f} s"
        return None

    def attitude_jump(self, last: tuple[float, np.ndarray], new: np.ndarray, now: float) -> str | None:
        t, old = last
        dt = max(now - t, 0.0)
        cos_half = abs(float(np.dot(old, new))) / float(np.linalg.norm(old) * np.linalg.norm(new))
        angle = 2.0 * math.acos(min(cos_half, 1.0))
        if angle > self.rate * dt + self.attitude_noise:
            return f"attitude turned {math.degrees(angle):.0f} deg in {dt:.3f} s"
        return None


@dataclass(frozen=True)
class Rejection:
    category: str  #: the counter it is counted under
    reason: str


class EstimateAssembler:
    def __init__(self, gate: EstimateGate | None = None) -> None:
        self.gate = gate or EstimateGate()
        self._position: tuple[float, PositionNed] | None = None
        self._attitude: tuple[float, np.ndarray] | None = None
        self._rates: np.ndarray | None = None  #: FRD, from the message of ``_attitude``
        self._odometry_time = -np.inf
        self._estimate: Estimate | None = None  #: built on demand, until a part changes

    def update(self, msg, now: float) -> Rejection | None:
        """Take one estimate message received at ``now``; why it was rejected, or None."""
        kind = msg.get_type()
        if kind == "ODOMETRY":
            self._odometry_time = now
        elif now - self._odometry_time < ODOMETRY_PREFERRED_FOR:
            return None
        pos, att = position_of(msg), attitude_of(msg)
        if pos is not None and not (np.all(np.isfinite(pos.pos)) and np.all(np.isfinite(pos.vel))):
            return Rejection("estimates_rejected_nonfinite", f"non-finite position or velocity in {kind}")
        if att is not None and not (np.all(np.isfinite(att)) and np.linalg.norm(att) > 0.5):
            return Rejection("estimates_rejected_nonfinite", f"non-finite or degenerate attitude in {kind}")
        jump = None
        if pos is not None and self._gated(self._position, now):
            jump = self.gate.position_jump(self._position, pos, now)
        if jump is None and att is not None and self._gated(self._attitude, now):
            jump = self.gate.attitude_jump(self._attitude, att, now)
        if jump is not None:
            return Rejection("estimates_rejected_jump", f"{kind}: {jump}")
        if pos is not None:
            self._position = (now, pos)
        if att is not None:
            self._attitude = (now, att)
            rates = body_rates_of(msg)
            self._rates = rates if rates is not None and np.all(np.isfinite(rates)) else None
        self._estimate = None
        return None

    def _gated(self, last: tuple[float, object] | None, now: float) -> bool:
        return last is not None and now - last[0] < self.gate.reopen_after

    def estimate(self) -> Estimate | None:
        """The newest complete estimate, stamped with the older part's receive time."""
        if self._estimate is None and self._position is not None and self._attitude is not None:
            (tp, pos), (ta, q) = self._position, self._attitude
            self._estimate = Estimate.from_ned(min(tp, ta), pos.pos, pos.vel, q, self._rates)
        return self._estimate
