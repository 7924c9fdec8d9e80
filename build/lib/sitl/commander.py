"""The simulated autopilot's commander: arming, flight modes, the offboard gate and loss rule.

Pure and clocked by the caller (simulation time), like PX4's commander as seen over MAVLink:

* arming is accepted at any time; disarming in flight is DENIED unless forced (21196);
* OFFBOARD is TEMPORARILY_REJECTED until setpoints have streamed at more than 2 Hz for more than
  1 s; once in OFFBOARD, ``offboard_loss_timeout`` (PX4 COM_OF_LOSS_T) without setpoints falls
  back to HOLD (AUTO.LOITER);
* HOLD and POSCTL hold the position where they were entered; LAND descends where it was entered
  and disarms 1 s after touchdown.
"""

from __future__ import annotations

from collections import deque
from enum import Enum

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from protocol.mavlink import FORCE_DISARM_MAGIC, MAIN_AUTO, MAIN_OFFBOARD, MAIN_POSCTL, SUB_LAND, SUB_LOITER, custom_mode

STREAM_MIN_HZ_GAP = 0.5  #: [s] a gap longer than this breaks the setpoint stream (PX4: > 2 Hz)
STREAM_MIN_DURATION = 1.0  #: [s] of unbroken stream before OFFBOARD is accepted
DISARM_AFTER_TOUCHDOWN = 1.0  #: [s] landed in LAND before auto-disarm


class Event(Enum):
    """What the time-driven rules did, for the log and the statistics."""

    OFFBOARD_LOST = "offboard setpoints lost: HOLD"
    LANDED_DISARMED = "landed: disarmed"


class Commander:
    """Arming and mode state of the simulated autopilot; every method takes the simulation time."""

    def __init__(self, offboard_loss_timeout: float = 1.0):
        self.offboard_loss_timeout = offboard_loss_timeout
        self.armed = False
        self.main_mode, self.sub_mode = MAIN_AUTO, SUB_LOITER
        self.hold_position = np.zeros(3)  #: NED, where HOLD/LAND entered
        self.offboard_losses = 0
        self._setpoint_times: deque[float] = deque()
        self._landed_since: float | None = None

    @property
    def offboard(self) -> bool:
        return self.main_mode == MAIN_OFFBOARD

    @property
    def landing(self) -> bool:
        return (self.main_mode, self.sub_mode) == (MAIN_AUTO, SUB_LAND)

    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode: PX4 main mode in bits 16-23, AUTO sub mode in bits 24-31."""
        return custom_mode(self.main_mode, self.sub_mode if self.main_mode == MAIN_AUTO else 0)

    # -- requests (COMMAND_LONG), each returning a MAV_RESULT ------------------------------------

    def arm(self, arm: bool, force: float, position: np.ndarray, landed: bool) -> int:
        if arm:
            if not self.armed:
                self.armed = True
                self.hold_position = position.copy()
            return mavlink.MAV_RESULT_ACCEPTED
        if self.armed and not landed and int(force) != FORCE_DISARM_MAGIC:
            return mavlink.MAV_RESULT_DENIED  # PX4 refuses to disarm in flight unless forced
        self.armed = False
        return mavlink.MAV_RESULT_ACCEPTED

    def set_mode(self, flags: int, main: int, sub: int, now: float, position: np.ndarray) -> int:
        if not flags & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_UNSUPPORTED
        if main == MAIN_OFFBOARD:
            if not self.stream_ready(now):
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            self.main_mode, self.sub_mode = MAIN_OFFBOARD, 0
        elif (main, sub) in ((MAIN_AUTO, SUB_LAND), (MAIN_AUTO, SUB_LOITER), (MAIN_POSCTL, 0)):
            self.main_mode, self.sub_mode = main, sub
            self.hold_position = position.copy()  # PX4 holds, or lands, where it is
        else:
            return mavlink.MAV_RESULT_UNSUPPORTED
        return mavlink.MAV_RESULT_ACCEPTED

    # -- the offboard stream ---------------------------------------------------------------------

    def setpoint_received(self, now: float) -> None:
        times = self._setpoint_times
        times.append(now)
        while times and now - times[0] > 2 * STREAM_MIN_DURATION:
            times.popleft()

    def stream_ready(self, now: float) -> bool:
        """Setpoints at > 2 Hz for > 1 s: PX4's condition for entering OFFBOARD."""
        times = self._setpoint_times
        if not times or now - times[-1] > STREAM_MIN_HZ_GAP:
            return False
        start = times[-1]
        for t in reversed(times):
            if start - t > STREAM_MIN_HZ_GAP:
                break
            start = t
        return now - start > STREAM_MIN_DURATION

    def update(self, now: float, position: np.ndarray, landed: bool) -> Event | None:
        """Apply the time-driven rules; what happened, if anything."""
        if self.offboard and (not self._setpoint_times
                              or now - self._setpoint_times[-1] > self.offboard_loss_timeout):
            self.offboard_losses += 1
            self.main_mode, self.sub_mode = MAIN_AUTO, SUB_LOITER
            self.hold_position = position.copy()
            return Event.OFFBOARD_LOST
        if self.landing and self.armed:
            if not landed:
                self._landed_since = None
            elif self._landed_since is None:
                self._landed_since = now
            elif now - self._landed_since > DISARM_AFTER_TOUCHDOWN:
                self.armed, self._landed_since = False, None
                self.main_mode, self.sub_mode = MAIN_AUTO, SUB_LOITER
                self.hold_position = position.copy()
                return Event.LANDED_DISARMED
        return None
