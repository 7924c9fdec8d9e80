"""Issue 18's fault matrix against the real SITL and daemon processes over loopback UDP.

Each row: ``skylap sitl`` in its own process, ``skylap serve --mission 0,0,-3`` (take off, hold
3 m up), the fault injected once the vehicle holds there, and the outcome watched on the
ground-station link for 8 s (the fault starts once the vehicle is within 0.1 m and 0.1 m/s): the worst distance from the hold point, the lowest height, the worst
tilt, the mode at the end, and whether anything touched the ground. A defined outcome is either
"held" (within 0.5 m throughout) or "handed back" (the autopilot's HOLD) with no ground contact.

    python bench/faults.py [--rows dropout-0.5,sigstop-2]
"""

from __future__ import annotations

import argparse
import math
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from protocol.frames import quat_to_rot  # noqa: E402
from protocol.mavlink import MAIN_OFFBOARD, mode_name, mode_of  # noqa: E402
from service.harness import running_sitl  # noqa: E402

HOLD_NED = np.array([0.0, 0.0, -3.0])
WATCH = 8.0  #: [s] after the fault starts


def _gps(sitl, kind: int) -> None:
    sitl.gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_INJECT_FAILURE, 0,
                                   mavlink.FAILURE_UNIT_SENSOR_GPS, kind, 0, 0, 0, 0, 0)


def dropout(seconds: float):
    def inject(sitl, daemon):
        _gps(sitl, mavlink.FAILURE_TYPE_OFF)
        yield seconds
        _gps(sitl, mavlink.FAILURE_TYPE_OK)
    return inject


def nan_estimates(sitl, daemon):
    _gps(sitl, mavlink.FAILURE_TYPE_GARBAGE)
    yield 1.0
    _gps(sitl, mavlink.FAILURE_TYPE_OK)


def flapping(sitl, daemon):
    for _ in range(10):  # 0.15 s off, 0.15 s on: every gap under the staleness grace
        _gps(sitl, mavlink.FAILURE_TYPE_OFF)
        yield 0.15
        _gps(sitl, mavlink.FAILURE_TYPE_OK)
        yield 0.15


def sigstop(seconds: float):
    def inject(sitl, daemon):
        daemon.send_signal(signal.SIGSTOP)
        yield seconds
        daemon.send_signal(signal.SIGCONT)
    return inject


def flood(count: int):
    def inject(sitl, daemon):
        """Random bytes, truncated and bit-flipped frames, and valid foreign messages into the
        daemon's MAVLink port, as fast as one socket sends them."""
        port = int(sitl.connect.rsplit(":", 1)[1])
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        odometry = mav.odometry_encode(0, 1, 8, 5.0, 5.0, -1.0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0,
                                       [math.nan] * 21, [math.nan] * 21, 0, 0, 100).pack(mav)
        rng = random.Random(0)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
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
                data = odometry  # a spoofed estimate 5 m away, from another address
            try:
                sock.sendto(data, ("127.0.0.1", port))
            except OSError:
                pass
            if k % 1000 == 0:
                yield 0.0
        sock.close()
    return inject


ROWS = {
    "dropout-0.1": (dropout(0.1), {}),
    "dropout-0.5": (dropout(0.5), {}),
    "dropout-2": (dropout(2.0), {}),
    "flapping": (flapping, {}),
    "nan": (nan_estimates, {}),
    "sigstop-0.5": (sigstop(0.5), {}),
    "sigstop-2": (sigstop(2.0), {}),
    "loss-20%": (None, {"packet_loss": 0.2}),
    "flood-100k": (flood(100_000), {}),
}


def run_row(name: str) -> dict:
    inject, vehicle = ROWS[name]
    with running_sitl(vehicle=vehicle) as sitl, tempfile.TemporaryDirectory() as logs:
        daemon = subprocess.Popen(
            [sys.executable, "-m", "service.cli", "serve", "--connect", sitl.connect, "--mission", "0,0,-3",
             "--no-zenoh", "--log-dir", logs, "-v"], stdout=subprocess.DEVNULL,
            stderr=open(os.path.join(tempfile.gettempdir(), f"skylap-fault-{name}.log"), "w"))
        try:
            watch = _Watch(sitl)
            if not watch.until(lambda w: w.mode == (MAIN_OFFBOARD, 0) and w.off() < 0.1 and w.speed < 0.1, 40):
                return {"row": name, "outcome": "never held at 3 m"}
            watch.reset()
            steps = iter(inject(sitl, daemon)) if inject else iter(())
            end = time.monotonic() + WATCH
            for pause in steps:
                watch.until(lambda w: False, pause)
            watch.until(lambda w: False, end - time.monotonic())
            return watch.summary(name)
        finally:
            daemon.send_signal(signal.SIGCONT)
            daemon.terminate()
            try:
                daemon.wait(timeout=10)
            except subprocess.TimeoutExpired:
                daemon.kill()


class _Watch:
    """The vehicle as the ground station sees it."""

    def __init__(self, sitl):
        self.gcs = sitl.gcs
        self.mode = None
        self.pos = None
        self.speed = math.inf
        self.reset()

    def reset(self) -> None:
        self.worst_off, self.lowest, self.worst_tilt, self.modes = 0.0, math.inf, 0.0, []

    def off(self) -> float:
        return math.inf if self.pos is None else float(np.linalg.norm(self.pos - HOLD_NED))

    def until(self, done, timeout: float) -> bool:
        deadline = time.monotonic() + max(timeout, 0.0)
        while True:
            msg = self.gcs.recv_match(blocking=True, timeout=0.05)
            if msg is not None:
                self._take(msg)
            if done(self):
                return True
            if time.monotonic() >= deadline:
                return False

    def _take(self, msg) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self.mode = mode_of(msg.custom_mode)
            if not self.modes or self.modes[-1] != self.mode:
                self.modes.append(self.mode)
        elif kind == "LOCAL_POSITION_NED":
            self.pos = np.array([msg.x, msg.y, msg.z])
            self.speed = math.hypot(msg.vx, msg.vy, msg.vz)
            self.worst_off = max(self.worst_off, self.off())
            self.lowest = min(self.lowest, -msg.z)
        elif kind == "ATTITUDE_QUATERNION":
            R = quat_to_rot([msg.q1, msg.q2, msg.q3, msg.q4])
            self.worst_tilt = max(self.worst_tilt, math.degrees(math.acos(min(1.0, max(-1.0, R[2, 2])))))

    def summary(self, name: str) -> dict:
        handed_back = any(m != (MAIN_OFFBOARD, 0) for m in self.modes)
        impact = self.lowest < 0.1
        held = self.worst_off < 0.5 and not handed_back
        outcome = "IMPACT" if impact else "held" if held else "handed back" if handed_back else "drifted"
        return {"row": name, "outcome": outcome, "worst_off_m": round(self.worst_off, 2),
                "lowest_m": round(self.lowest, 2), "worst_tilt_deg": round(self.worst_tilt, 1),
                "modes": " > ".join(mode_name(*m) for m in self.modes)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", default=",".join(ROWS), help="comma-separated: " + ", ".join(ROWS))
    args = parser.parse_args()
    print(f"{'row':<13} {'outcome':<12} {'worst off':>9} {'lowest':>7} {'tilt':>6}  modes after the fault")
    for name in args.rows.split(","):
        r = run_row(name)
        if "worst_off_m" not in r:
            print(f"{name:<13} {r['outcome']}")
            continue
        print(f"{name:<13} {r['outcome']:<12} {r['worst_off_m']:>7.2f} m {r['lowest_m']:>5.2f} m "
              f"{r['worst_tilt_deg']:>4.0f} deg  {r['modes'] or 'OFFBOARD'}", flush=True)


if __name__ == "__main__":
    main()
