"""The offboard session as a pure state machine: engage, supervise, hand back.

PX4's handshake (Design, "MAVLink contract"), which ArduPilot accepts too: stream setpoints for
``prestream`` seconds, arm if needed, ask for the offboard mode (PX4 OFFBOARD, ArduPilot
GUIDED_NOGPS; retrying while TEMPORARILY_REJECTED), fly. While flying, the session
hands the vehicle back (HOLD or LAND, then stops streaming) when

* the core has been in failsafe for more than ``failsafe_grace`` seconds in total within the last
  ``failsafe_window`` seconds: a flapping estimate is not a healthy one, so short episodes add up;
* the loop is overloaded: ticks lost to lateness add up to more than ``failsafe_grace`` within
  the window (late commands are not the plan's commands: hand back rather than fly on them);
* nothing has been heard from the autopilot for ``link_timeout``;
* the vehicle reports ground contact after it was seen in the air: it hit the ground in flight;

and stops streaming without asking anything when the autopilot leaves the offboard mode by itself (a pilot
or the autopilot's own failsafe took over: never fight it). The daemon sends the requests
:meth:`OffboardSession.update` returns and reports their outcome with :meth:`on_result`; time is
passed in, so the machine runs on a fake clock in the tests.
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass
from enum import Enum

from pymavlink.dialects.v20 import common as mavlink

from protocol.mavlink import RESULT_NAMES

log = logging.getLogger("skylap.offboard")


class Phase(Enum):
    IDLE = "idle"  #: not streaming
    PRESTREAM = "prestream"  #: streaming setpoints before asking for the offboard mode
    ARMING = "arming"  #: arm requested
    SWITCHING = "switching"  #: the offboard mode requested (or waiting to retry)
    ENGAGED = "engaged"  #: in the offboard mode, flying our setpoints
    HANDING_BACK = "handing back"  #: HOLD or LAND requested, still streaming until answered


class Request(Enum):
    """A COMMAND_LONG the session asks the daemon to send (the daemon knows the autopilot's
    names for the modes)."""

    ARM = "arm"
    OFFBOARD = "offboard mode"
    HOLD = "HOLD"
    LAND = "LAND"


STREAMING = (Phase.PRESTREAM, Phase.ARMING, Phase.SWITCHING, Phase.ENGAGED, Phase.HANDING_BACK)


@dataclass(frozen=True)
class VehicleView:
    """What the link knows of the autopilot, each part with the time it was received."""

    mode: str | None = None  #: the autopilot's name for its mode, from the last HEARTBEAT
    offboard: bool = False  #: that mode flies the companion's setpoints
    mode_time: float = float("-inf")
    armed: bool = False
    landed_state: int = mavlink.MAV_LANDED_STATE_UNDEFINED  #: from EXTENDED_SYS_STATE
    landed_time: float = float("-inf")
    last_heard: float | None = None  #: any message from the autopilot


@dataclass(frozen=True)
class OffboardSettings:
    prestream: float = 1.2  #: [s] of setpoints before asking for the offboard mode (PX4: > 1 s)
    offboard_attempts: int = 5  #: offboard mode requests while TEMPORARILY_REJECTED
    retry_delay: float = 0.5  #: [s] between them
    failsafe_grace: float = 0.5  #: [s] of failsafe within the window before handing back
    failsafe_window: float = 2.0  #: [s]
    link_timeout: float = 3.0  #: [s] without any message from the autopilot
    handback: str = "hold"  #: "hold" or "land", after a failsafe and on exit

    def __post_init__(self) -> None:
        if self.handback not in ("hold", "land"):
            raise ValueError(f"handback must be 'hold' or 'land', got {self.handback!r}")
        if not 0 < self.failsafe_grace < self.failsafe_window:
            raise ValueError(f"need 0 < failsafe_grace < failsafe_window, got "
                             f"{self.failsafe_grace}, {self.failsafe_window}")
        for name in ("prestream", "retry_delay", "link_timeout"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")


class SlidingTotal:
    """The sum of durations recorded within the last ``window`` seconds."""

    def __init__(self, window: float):
        self.window = window
        self.total = 0.0
        self._items: deque[tuple[float, float]] = deque()

    def add(self, now: float, duration: float) -> float:
        if duration > 0:
            self._items.append((now, duration))
            self.total += duration
        while self._items and self._items[0][0] <= now - self.window:
            self.total -= self._items.popleft()[1]
        return self.total

    def clear(self) -> None:
        self._items.clear()
        self.total = 0.0


class OffboardSession:
    def __init__(self, settings: OffboardSettings | None = None):
        self.settings = settings or OffboardSettings()
        self.phase = Phase.IDLE
        self.handed_back: str | None = None  #: why the vehicle was last handed back
        self.refused: str | None = None  #: why the last engagement failed
        self._since = 0.0  #: when the current phase began
        self._attempts = 0
        self._retry_at: float | None = None
        self._handback_reason = ""
        self._airborne = False
        self._failsafe = SlidingTotal(self.settings.failsafe_window)
        self._lost = SlidingTotal(self.settings.failsafe_window)  #: tick time lost to lateness
        self._last_failsafe = ""
        self._last_update: float | None = None

    @property
    def streaming(self) -> bool:
        return self.phase in STREAMING

    @property
    def engaged(self) -> bool:
        return self.phase is Phase.ENGAGED

    def _enter(self, phase: Phase, now: float) -> None:
        self.phase, self._since = phase, now

    # -- the daemon's requests -------------------------------------------------------------------

    def engage(self, now: float) -> None:
        """Start the handshake (from IDLE; otherwise already under way or flying)."""
        if self.phase is Phase.IDLE:
            self.handed_back = self.refused = None
            self._attempts, self._retry_at, self._airborne = 0, None, False
            self._failsafe.clear()
            self._lost.clear()
            self._enter(Phase.PRESTREAM, now)

    def hand_back(self, now: float, reason: str, kind: str | None = None) -> Request | None:
        """Ask for HOLD or LAND (``kind``, default the configured one); None when not streaming."""
        if not self.streaming or self.phase is Phase.HANDING_BACK:
            return None
        kind = kind or self.settings.handback
        log.warning("handing back (%s): %s", kind.upper(), reason)
        self._handback_reason = reason
        self._enter(Phase.HANDING_BACK, now)
        return Request.LAND if kind == "land" else Request.HOLD

    # -- the clock -------------------------------------------------------------------------------

    def update(self, now: float, vehicle: VehicleView, failsafe: str | None,
               lost: float = 0.0) -> Request | None:
        """One tick (``failsafe``: why the core is in failsafe this tick, if it is; ``lost``: the
        seconds of ticks the loop skipped before this one, being late); the request to send now,
        if any."""
        dt = 0.0 if self._last_update is None else max(0.0, now - self._last_update)
        self._last_update = now
        if self.phase is Phase.PRESTREAM and now - self._since >= self.settings.prestream:
            if vehicle.armed:
                self._enter(Phase.SWITCHING, now)
                return Request.OFFBOARD
            self._enter(Phase.ARMING, now)
            return Request.ARM
        if self.phase is Phase.SWITCHING and self._retry_at is not None and now >= self._retry_at:
            self._retry_at = None
            return Request.OFFBOARD
        if self.phase is Phase.ENGAGED:
            return self._supervise(now, vehicle, failsafe, dt, lost)
        return None

    def _supervise(self, now: float, vehicle: VehicleView, failsafe: str | None,
                   dt: float, lost: float) -> Request | None:
        s = self.settings
        if vehicle.mode_time > self._since and vehicle.mode is not None and not vehicle.offboard:
            self.handed_back = f"autopilot left the offboard mode for {vehicle.mode}"
            log.warning("%s: stopped streaming", self.handed_back)
            self._enter(Phase.IDLE, now)
            return None
        if vehicle.last_heard is not None and now - vehicle.last_heard > s.link_timeout:
            return self.hand_back(now, f"link lost: nothing from the vehicle for "
                                       f"{now - vehicle.last_heard:.1f} s")
        if vehicle.landed_time > self._since:
            if vehicle.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR:
                self._airborne = True
            elif vehicle.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND and self._airborne:
                return self.hand_back(now, "ground contact in flight", "land")
        if failsafe is not None:
            self._last_failsafe = failsafe
        if self._failsafe.add(now, dt if failsafe is not None else 0.0) > s.failsafe_grace:
            return self.hand_back(now, f"failsafe for {self._failsafe.total:.2f} s of the last "
                                       f"{s.failsafe_window:.1f} s, last: {self._last_failsafe}")
        if self._lost.add(now, lost) > s.failsafe_grace:
            return self.hand_back(now, f"overloaded: {self._lost.total:.2f} s of ticks lost to "
                                       f"lateness in the last {s.failsafe_window:.1f} s")
        return None

    # -- outcomes --------------------------------------------------------------------------------

    def on_result(self, request: Request, result: int | None, now: float) -> Request | None:
        """The autopilot's answer to ``request`` (None: no COMMAND_ACK after all attempts); the
        next request, if the handshake continues."""
        name = "no COMMAND_ACK" if result is None else RESULT_NAMES.get(result, str(result))
        if request in (Request.HOLD, Request.LAND):
            if result != mavlink.MAV_RESULT_ACCEPTED:
                log.error("%s: %s; the autopilot's offboard-loss failsafe takes over once the "
                          "setpoints stop", request.value, name)
            self.handed_back = self._handback_reason
            self._enter(Phase.IDLE, now)
            return None
        if request is Request.ARM and self.phase is Phase.ARMING:
            if result == mavlink.MAV_RESULT_ACCEPTED:
                self._enter(Phase.SWITCHING, now)
                return Request.OFFBOARD
            return self._refuse(now, f"arming refused: {name}")
        if request is Request.OFFBOARD and self.phase is Phase.SWITCHING:
            self._attempts += 1
            if result == mavlink.MAV_RESULT_ACCEPTED:
                self._enter(Phase.ENGAGED, now)
                log.info("offboard mode: flying")
            elif result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED \
                    and self._attempts < self.settings.offboard_attempts:
                self._retry_at = now + self.settings.retry_delay
            else:
                return self._refuse(now, f"offboard mode refused after {self._attempts} attempt(s): {name}")
        return None

    def _refuse(self, now: float, reason: str) -> None:
        log.error(reason)
        self.refused = reason
        self._enter(Phase.IDLE, now)
        return None
