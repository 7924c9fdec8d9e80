"""Estimate assembly: LOCAL_POSITION_NED, ATTITUDE_QUATERNION and ODOMETRY into one estimate.

Pure (the receive time is passed in). ODOMETRY carries position, velocity and attitude of one
instant, so while it streams it is preferred and the separate messages are ignored. A message
with non-finite values or a degenerate quaternion is rejected and counted; the previous parts
stay in use, and the core's staleness check decides when they are too old.
"""

from __future__ import annotations

import numpy as np

from protocol.mavlink import PositionNed, attitude_of, position_of

from .core import Estimate

ESTIMATE_MESSAGES = ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "ODOMETRY")
ODOMETRY_PREFERRED_FOR = 0.5  #: [s] after an ODOMETRY during which the separate messages are ignored


class EstimateAssembler:
    def __init__(self) -> None:
        self._position: tuple[float, PositionNed] | None = None
        self._attitude: tuple[float, np.ndarray] | None = None
        self._odometry_time = -np.inf
        self._estimate: Estimate | None = None  #: built on demand, until a part changes

    def update(self, msg, now: float) -> str | None:
        """Take one estimate message received at ``now``; the reason if it was rejected."""
        kind = msg.get_type()
        if kind == "ODOMETRY":
            self._odometry_time = now
        elif now - self._odometry_time < ODOMETRY_PREFERRED_FOR:
            return None
        pos, att = position_of(msg), attitude_of(msg)
        if pos is not None and not (np.all(np.isfinite(pos.pos)) and np.all(np.isfinite(pos.vel))):
            return f"non-finite position or velocity in {kind}"
        if att is not None and not (np.all(np.isfinite(att)) and np.linalg.norm(att) > 0.5):
            return f"non-finite or degenerate attitude in {kind}"
        if pos is not None:
            self._position = (now, pos)
        if att is not None:
            self._attitude = (now, att)
        self._estimate = None
        return None

    def estimate(self) -> Estimate | None:
        """The newest complete estimate, stamped with the older part's receive time."""
        if self._estimate is None and self._position is not None and self._attitude is not None:
            (tp, pos), (ta, q) = self._position, self._attitude
            self._estimate = Estimate.from_ned(min(tp, ta), pos.pos, pos.vel, q)
        return self._estimate
