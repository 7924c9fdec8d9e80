"""The simulated autopilot's commander: arming, flight modes, the offboard gate and loss rule.

Pure and clocked by the caller (simulation time). Two profiles, as each autopilot behaves over
MAVLink (:mod:`protocol.autopilots` has their wire numbers):

* PX4: OFFBOARD is TEMPORARILY_REJECTED until setpoints have streamed at more than 2 Hz for more
  than 1 s; once in OFFBOARD, ``offboard_loss_timeout`` (COM_OF_LOSS_T) without setpoints falls
  back to HOLD (AUTO.LOITER). After landing in LAND it disarms and shows HOLD.
* ArduPilot (Copter 4.x): GUIDED and GUIDED_NOGPS fly SET_ATTITUDE_TARGET and are entered at any
  time; ``offboard_loss_timeout`` (GUID_TIMEOUT) without setpoints levels the vehicle at zero
  climb rate, still in the mode, until setpoints return. It boots in STABILIZE and stays in LAND
  after landing.

In both, arming is accepted at any time and disarming in flight is DENIED unless forced (21196);
hold modes (PX4 HOLD and POSCTL, ArduPilot LOITER and BRAKE) hold the position where they were
entered, LAND descends where it was entered and disarms 1 s after touchdown, and the modes with no
pilot to fly them (ArduPilot STABILIZE and ALT_HOLD) level the vehicle at zero climb rate.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import Enum

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from protocol.autopilots import ARDUPILOT, PX4, Autopilot
from protocol.mavlink import FORCE_DISARM_MAGIC

STREAM_MIN_HZ_GAP = 0.5  #: [s] a gap longer than this breaks the setpoint stream (PX4: > 2 Hz)
STREAM_MIN_DURATION = 1.0  #: [s] of unbroken stream before OFFBOARD is accepted
DISARM_AFTER_TOUCHDOWN = 1.0  #: [s] landed in LAND before auto-disarm


class Behaviour(Enum):
    """What the vehicle's own controllers do."""

    SETPOINTS = "fly the companion's setpoints"
    HOLD = "hold position"
    LAND = "land in place"
    LEVEL = "level at zero climb rate"


@dataclass(frozen=True)
class Rules:
    """One autopilot's mode rules."""

    autopilot: Autopilot
    behaviours: dict[str, Behaviour]  #: the modes the SITL flies
    boot_mode: str
    stream_before_offboard: bool  #: PX4's > 1 s of setpoints before its offboard mode
    loss_mode: str | None  #: the mode the setpoint loss switches to; None: level in place
    after_landing: str  #: the mode once landed and disarmed
    loss_timeout: float  #: [s] the default COM_OF_LOSS_T or GUID_TIMEOUT


RULES = {
    "px4": Rules(PX4, {"OFFBOARD": Behaviour.SETPOINTS, "HOLD": Behaviour.HOLD, "POSCTL": Behaviour.HOLD,
                       "LAND": Behaviour.LAND},
                 boot_mode="HOLD", stream_before_offboard=True, loss_mode="HOLD", after_landing="HOLD",
                 loss_timeout=1.0),
    "ardupilot": Rules(ARDUPILOT, {"GUIDED": Behaviour.SETPOINTS, "GUIDED_NOGPS": Behaviour.SETPOINTS,
                                   "LOITER": Behaviour.HOLD, "BRAKE": Behaviour.HOLD,
                                   "LAND": Behaviour.LAND, "STABILIZE": Behaviour.LEVEL,
                                   "ALT_HOLD": Behaviour.LEVEL},
                       boot_mode="STABILIZE", stream_before_offboard=False, loss_mode=None,
                       after_landing="LAND", loss_timeout=3.0),
}


class Event(Enum):
    """What the time-driven rules did, for the log and the statistics."""

    OFFBOARD_LOST = "offboard setpoints lost"
    LANDED_DISARMED = "landed: disarmed"


class Commander:
    """Arming and mode state of the simulated autopilot; every method takes the simulation time."""

    def __init__(self, offboard_loss_timeout: float | None = None, autopilot: str = "px4"):
        self.rules = RULES[autopilot]
        self.offboard_loss_timeout = (self.rules.loss_timeout if offboard_loss_timeout is None
                                      else offboard_loss_timeout)
        self.armed = False
        self.mode = self.rules.boot_mode
        self.hold_position = np.zeros(3)  #: NED, where HOLD/LAND entered
        self.offboard_losses = 0
        self.setpoints_lost = False  #: ArduPilot: levelling until setpoints return
        self._setpoint_times: deque[float] = deque()
        self._entered = -np.inf  #: when the current mode was entered
        self._landed_since: float | None = None

    @property
    def autopilot(self) -> Autopilot:
        return self.rules.autopilot

    @property
    def behaviour(self) -> Behaviour:
        behaviour = self.rules.behaviours[self.mode]
        if behaviour is Behaviour.SETPOINTS and self.setpoints_lost:
            return Behaviour.LEVEL
        return behaviour

    @property
    def offboard(self) -> bool:
        """In a mode that flies the companion's setpoints."""
        return self.rules.behaviours[self.mode] is Behaviour.SETPOINTS

    @property
    def landing(self) -> bool:
        return self.behaviour is Behaviour.LAND

    def custom_mode(self) -> int:
        return self.autopilot.custom_mode(self.mode)

    def enter(self, mode: str, now: float, position: np.ndarray) -> None:
        """Switch to ``mode`` (one of the rules' modes) at ``position``; the setpoint loss rule
        counts from now at the earliest."""
        self.mode, self.setpoints_lost, self._entered = mode, False, now
        self.hold_position = position.copy()  # holds, or lands, where it is

    # -- requests (COMMAND_LONG), each returning a MAV_RESULT ------------------------------------

    def arm(self, arm: bool, force: float, position: np.ndarray, landed: bool) -> int:
        if arm:
            if not self.armed:
                self.armed = True
                self.hold_position = position.copy()
            return mavlink.MAV_RESULT_ACCEPTED
        if self.armed and not landed and int(force) != FORCE_DISARM_MAGIC:
            return mavlink.MAV_RESULT_DENIED  # both refuse to disarm in flight unless forced
        self.armed = False
        return mavlink.MAV_RESULT_ACCEPTED

    def set_mode(self, flags: int, custom_mode: int, now: float, position: np.ndarray) -> int:
        """A mode request (``custom_mode`` as HEARTBEAT reports it)."""
        if not flags & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_UNSUPPORTED
        mode = self.autopilot.mode_name(custom_mode)
        behaviour = self.rules.behaviours.get(mode)
        if behaviour is None:
            return mavlink.MAV_RESULT_UNSUPPORTED
        if behaviour is Behaviour.SETPOINTS and self.rules.stream_before_offboard \
                and not self.stream_ready(now):
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        self.enter(mode, now, position)
        return mavlink.MAV_RESULT_ACCEPTED

    # -- the offboard stream ---------------------------------------------------------------------

    def setpoint_received(self, now: float) -> None:
        times = self._setpoint_times
        times.append(now)
        while times and now - times[0] > 2 * STREAM_MIN_DURATION:
            times.popleft()
        self.setpoints_lost = False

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

    def last_setpoint(self) -> float:
        """From when the setpoint loss rule counts: the last setpoint, or entering the mode."""
        return max(self._setpoint_times[-1] if self._setpoint_times else -np.inf, self._entered)

    def update(self, now: float, position: np.ndarray, landed: bool) -> Event | None:
        """Apply the time-driven rules; what happened, if anything."""
        if self.offboard and not self.setpoints_lost and now - self.last_setpoint() > self.offboard_loss_timeout:
            self.offboard_losses += 1
            if self.rules.loss_mode is None:
                self.setpoints_lost = True
            else:
                self.enter(self.rules.loss_mode, now, position)
            return Event.OFFBOARD_LOST
        if self.landing and self.armed:
            if not landed:
                self._landed_since = None
            elif self._landed_since is None:
                self._landed_since = now
            elif now - self._landed_since > DISARM_AFTER_TOUCHDOWN:
                self.armed, self._landed_since = False, None
                self.enter(self.rules.after_landing, now, position)
                return Event.LANDED_DISARMED
        return None
