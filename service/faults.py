"""Faults for the fault matrix (issue 18), and a ground-station view to judge their outcome.

Used by ``bench/faults.py`` and ``tests/e2e/test_faults.py`` against ``skylap sitl`` and
``skylap serve`` processes (:mod:`service.harness`). An injector is a generator: it acts on the
SITL (through its ground-station link) or on the daemon's process, and yields how long to watch
before its next step.
"""

from __future__ import annotations

import math
import random
import signal
import socket
import time
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from protocol.frames import quat_to_rot
from protocol.autopilots import heartbeat_mode

STEADY = 1.0  #: [s] within the hold bounds before :meth:`FlightWatch.holding` says so
Injector = Callable[[object, object], Iterator[float]]  #: (SitlProcess, daemon Popen) -> pauses


def _gps(sitl, kind: int) -> None:
    sitl.gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_INJECT_FAILURE, 0,
                                   mavlink.FAILURE_UNIT_SENSOR_GPS, kind, 0, 0, 0, 0, 0)


def estimate_failure(kind: int, seconds: float) -> Injector:
    """The SITL's position estimate failed (MAV_CMD_INJECT_FAILURE ``kind``) for ``seconds``."""
    def inject(sitl, daemon):
        _gps(sitl, kind)
        yield seconds
        _gps(sitl, mavlink.FAILURE_TYPE_OK)
    return inject


def dropout(seconds: float) -> Injector:
    """Position estimates off for ``seconds``."""
    return estimate_failure(mavlink.FAILURE_TYPE_OFF, seconds)


def nan_estimates(seconds: float) -> Injector:
    """Position estimates NaN for ``seconds``."""
    return estimate_failure(mavlink.FAILURE_TYPE_GARBAGE, seconds)


def flapping(cycles: int = 10, off: float = 0.15, on: float = 0.15) -> Injector:
    """Estimates off and on again, each gap shorter than the staleness grace."""
    def inject(sitl, daemon):
        for _ in range(cycles):
            _gps(sitl, mavlink.FAILURE_TYPE_OFF)
            yield off
            _gps(sitl, mavlink.FAILURE_TYPE_OK)
            yield on
    return inject


def sigstop(seconds: float) -> Injector:
    """The daemon's process stopped for ``seconds`` (a scheduler stall, a debugger)."""
    def inject(sitl, daemon):
        daemon.send_signal(signal.SIGSTOP)
        try:
            yield seconds
        finally:
            daemon.send_signal(signal.SIGCONT)
    return inject


def flood(count: int, seed: int = 0) -> Injector:
    """``count`` hostile datagrams into the daemon's MAVLink port from another address: random
    bytes, truncated and bit-flipped frames, and a valid ODOMETRY 5 m off the truth."""
    def inject(sitl, daemon):
        port = int(sitl.connect.rsplit(":", 1)[1])
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        odometry = mav.odometry_encode(0, 1, 8, 5.0, 5.0, -1.0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0,
                                       [math.nan] * 21, [math.nan] * 21, 0, 0, 100).pack(mav)
        rng = random.Random(seed)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            for k in range(count):
                kind = k % 4
                if kind == 0:
                    data = rng.randbytes(rng.randint(1, 300))
                elif kind == 1:
                    data = odometry[:rng.randint(1, len(odometry) - 1)]
                elif kind == 2:
                    flip = bytearray(odometry)
                    flip[rng.randrange(len(flip))] ^= 1 << rng.randrange(8)
                    data = bytes(flip)
                else:
                    data = odometry
                try:
                    sock.sendto(data, ("127.0.0.1", port))
                except OSError:
                    pass  # a full socket buffer: the flood goes on
                if k % 1000 == 0:
                    yield 0.0
    return inject


def sitl_restart(settle: float = 3.0) -> Injector:
    """The autopilot reboots mid-flight: the SITL killed and started again on the same ports (the
    new vehicle on the ground, disarmed)."""
    def inject(sitl, daemon):
        sitl.restart()
        yield settle
    return inject


def process_killed(process) -> Injector:
    """Another process the flight depends on (a zenoh router) killed."""
    def inject(sitl, daemon):
        process.kill()
        yield 0.0
    return inject


@dataclass(frozen=True)
class Outcome:
    held: bool  #: within ``hold_radius`` throughout, never handed back
    handed_back: bool  #: the autopilot left OFFBOARD
    impact: bool  #: below ``ground`` metres at any time
    worst_off_m: float
    lowest_m: float
    worst_tilt_deg: float
    modes: tuple[str, ...]
    armed_at_end: bool | None

    @property
    def kind(self) -> str:
        if self.impact:
            return "IMPACT"
        return "held" if self.held else "handed back" if self.handed_back else "drifted"


class FlightWatch:
    """The vehicle as the ground station sees it: mode, position, speed, tilt."""

    def __init__(self, sitl, hold_ned):
        self.gcs = sitl.gcs
        self.hold_ned = np.asarray(hold_ned, dtype=float)
        self.mode: str | None = None
        self.pos: np.ndarray | None = None
        self.speed = math.inf
        self._steady_since: float | None = None
        self.armed: bool | None = None
        self.reset()

    def reset(self) -> None:
        self.worst_off, self.lowest, self.worst_tilt = 0.0, math.inf, 0.0
        self.modes: list[str] = []

    def off(self) -> float:
        return math.inf if self.pos is None else float(np.linalg.norm(self.pos - self.hold_ned))

    def holding(self) -> bool:
        """In OFFBOARD, within 0.1 m and 0.1 m/s of the hold point for the last ``STEADY``
        seconds: a hold, not the apex of the arrival, where the command is anything but
        hover (a stall caught there sank the vehicle by 1.5 m)."""
        return (self.mode == "OFFBOARD" and self._steady_since is not None
                and time.monotonic() - self._steady_since >= STEADY)

    def watch(self, seconds: float, until: Callable[["FlightWatch"], bool] | None = None) -> bool:
        """Read the link for ``seconds``, or until ``until(self)``; whether it came true."""
        deadline = time.monotonic() + max(seconds, 0.0)
        while True:
            msg = self.gcs.recv_match(blocking=True, timeout=0.05)
            if msg is not None:
                self._take(msg)
            if until is not None and until(self):
                return True
            if time.monotonic() >= deadline:
                return False

    def run(self, inject: Injector, sitl, daemon, seconds: float) -> None:
        """Inject, watching between its steps, then watch until ``seconds`` after it began."""
        end = time.monotonic() + seconds
        for pause in inject(sitl, daemon):
            self.watch(pause)
        self.watch(end - time.monotonic())

    def _take(self, msg) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self.mode = heartbeat_mode(msg)
            self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if not self.modes or self.modes[-1] != self.mode:
                self.modes.append(self.mode)
        elif kind == "LOCAL_POSITION_NED":
            self.pos = np.array([msg.x, msg.y, msg.z])
            self.speed = math.hypot(msg.vx, msg.vy, msg.vz)
            if self.off() < 0.1 and self.speed < 0.1:
                self._steady_since = self._steady_since or time.monotonic()
            else:
                self._steady_since = None
            self.worst_off = max(self.worst_off, self.off())
            self.lowest = min(self.lowest, -msg.z)
        elif kind == "ATTITUDE_QUATERNION":
            R = quat_to_rot([msg.q1, msg.q2, msg.q3, msg.q4])
            self.worst_tilt = max(self.worst_tilt, math.degrees(math.acos(min(1.0, max(-1.0, R[2, 2])))))

    def outcome(self, hold_radius: float = 0.5, ground: float = 0.1) -> Outcome:
        handed_back = any(m != "OFFBOARD" for m in self.modes)
        return Outcome(held=self.worst_off < hold_radius and not handed_back, handed_back=handed_back,
                       impact=self.lowest < ground, worst_off_m=self.worst_off, lowest_m=self.lowest,
                       worst_tilt_deg=self.worst_tilt, modes=tuple(self.modes),
                       armed_at_end=self.armed)
