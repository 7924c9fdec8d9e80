"""The SITL vehicle's MAVLink endpoint: behaves like PX4's offboard and ground-station links.

Owns the sockets and the real-time loop; the physics is :class:`sitl.plant.Plant`. Ports follow
PX4 SITL: the offboard/API link sends from 14580+i to 14540+i, the ground-station link from
18570+i to 14550+i, system id 1+i. Link effects live here: estimate latency and noise, command
latency, command packet loss (seeded). Everything malformed is counted in ``stats``, never raised.
"""

from __future__ import annotations

import asyncio
import logging
import math
import socket
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from protocol.frames import quat_multiply, quat_to_rot
from protocol.mavlink import COMPONENT_AUTOPILOT, Codec

from .plant import GRAVITY, Plant, PlantConfig, PlantState

log = logging.getLogger("skylap.sitl")

# PX4 main modes (custom_mode bits 16-23) and AUTO sub modes (bits 24-31).
MAIN_POSCTL, MAIN_AUTO, MAIN_OFFBOARD = 3, 4, 6
SUB_LOITER, SUB_LAND = 3, 6
STREAMED = {
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    mavlink.MAVLINK_MSG_ID_ODOMETRY: 30.0, mavlink.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 5.0, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
}
MAX_RATE_HZ = 200.0
MAX_BODY_RATE = 50.0  #: setpoints beyond this [rad/s] are rejected as out of range


@dataclass(frozen=True)
class VehicleConfig:
    """Endpoint settings; ``None`` ports follow PX4's numbering for ``instance``."""

    instance: int = 0
    sysid: int | None = None
    host: str = "127.0.0.1"
    offboard_local_port: int | None = None
    offboard_remote_port: int | None = None
    gcs_local_port: int | None = None
    gcs_remote_port: int | None = None
    telemetry_hz: float = 50.0
    speed: float = 1.0  #: real-time factor
    offboard_loss_timeout: float = 1.0  #: COM_OF_LOSS_T [s]
    estimate_latency: float = 0.015  #: [s]; with command_latency, ~30 ms loop latency
    command_latency: float = 0.015
    pos_noise: float = 0.002  #: estimate noise std [m]
    vel_noise: float = 0.01  #: [m/s]
    att_noise: float = 0.002  #: [rad]
    packet_loss: float = 0.02  #: probability a SET_ATTITUDE_TARGET is dropped
    thrust_at_full: float = 20.0  #: mass-normalised thrust [m/s^2] at normalised thrust 1
    seed: int = 0
    plant: PlantConfig = field(default_factory=PlantConfig)

    def ports(self) -> dict[str, int]:
        def port(given: int | None, px4_base: int) -> int:
            return px4_base + self.instance if given is None else given

        return {"offboard_local": port(self.offboard_local_port, 14580),
                "offboard_remote": port(self.offboard_remote_port, 14540),
                "gcs_local": port(self.gcs_local_port, 18570),
                "gcs_remote": port(self.gcs_remote_port, 14550)}

    @property
    def system_id(self) -> int:
        return self.sysid if self.sysid is not None else 1 + self.instance


def loopback_ports() -> dict[str, int]:
    """Four free loopback UDP ports as VehicleConfig keys (for tests, benches and the demo)."""
    ports = {}
    for key in ("offboard_local_port", "offboard_remote_port", "gcs_local_port", "gcs_remote_port"):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            ports[key] = s.getsockname()[1]
    return ports


class _Link(asyncio.DatagramProtocol):
    def __init__(self, vehicle: "SimVehicle", name: str, remote: tuple[str, int]):
        self.vehicle, self.name, self.remote = vehicle, name, remote
        self.codec = Codec(vehicle.config.system_id, COMPONENT_AUTOPILOT)
        self.mav = self.codec.mav
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        for msg in self.codec.decode(data):  # malformed frames come back as BAD_DATA
            try:
                self.vehicle.handle(self, msg)
            except Exception:  # a bug in one handler must not take the vehicle down
                self.vehicle.count("handler_errors")
                log.exception("error handling %s", msg.get_type())

    def send(self, msg) -> None:
        if self.transport is not None:
            self.transport.sendto(msg.pack(self.mav), self.remote)


class SimVehicle:
    """A simulated PX4 vehicle on UDP. ``await run()`` until ``stop()``."""

    def __init__(self, config: VehicleConfig | None = None):
        self.config = config or VehicleConfig()
        self.plant = Plant(self.config.plant, PlantState())
        self.stats: dict[str, int] = {}
        self.armed = False
        self.main_mode, self.sub_mode = MAIN_AUTO, SUB_LOITER
        self.hold_position = np.zeros(3)
        self._rng = np.random.default_rng(self.config.seed)
        self._setpoint: tuple[np.ndarray, float] | None = None  # (rates FRD, thrust m/s^2)
        self._setpoint_times: deque[float] = deque()
        self._pending: deque[tuple[float, np.ndarray, float]] = deque()
        self._history: deque[tuple[float, PlantState]] = deque()
        self._rates = dict(STREAMED)
        self._rates[mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION] = self.config.telemetry_hz
        self._rates[mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED] = self.config.telemetry_hz
        self._next_send = {mid: 0.0 for mid in self._rates}
        self._landed_since: float | None = None
        self.position_fault = mavlink.FAILURE_TYPE_OK  #: injected with MAV_CMD_INJECT_FAILURE
        self._stop = asyncio.Event()
        self.links: list[_Link] = []

    # -- bookkeeping ------------------------------------------------------------------------------

    def count(self, key: str) -> None:
        self.stats[key] = self.stats.get(key, 0) + 1

    def report(self) -> str:
        return "sitl statistics: " + ", ".join(f"{k}={v}" for k, v in sorted(self.stats.items()))

    @property
    def sim_time(self) -> float:
        return self.plant.state.time

    @property
    def offboard(self) -> bool:
        return self.main_mode == MAIN_OFFBOARD

    def custom_mode(self) -> int:
        sub = self.sub_mode if self.main_mode == MAIN_AUTO else 0
        return (self.main_mode << 16) | (sub << 24)

    # -- inbound --------------------------------------------------------------------------------

    def handle(self, link: _Link, msg) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.count("bad_crc_or_garbage")
            return
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.config.system_id):
            self.count("other_sysid")
            return
        if mtype == "SET_ATTITUDE_TARGET":
            self._on_setpoint(msg)
        elif mtype == "COMMAND_LONG":
            self._on_command(link, msg)
        elif mtype == "HEARTBEAT":
            self.count("heartbeats_in")
        else:
            self.count(f"ignored_{mtype.lower()}")

    def _on_setpoint(self, msg) -> None:
        if not msg.type_mask & 128 or msg.type_mask & 0b11:
            self.count("setpoint_unsupported_mask")
            return
        rates = np.array([msg.body_roll_rate, msg.body_pitch_rate,
                          0.0 if msg.type_mask & 4 else msg.body_yaw_rate])
        if not (np.all(np.isfinite(rates)) and math.isfinite(msg.thrust)) \
                or np.any(np.abs(rates) > MAX_BODY_RATE) or not 0.0 <= msg.thrust <= 1.0:
            self.count("setpoint_out_of_range")
            return
        self.accept_setpoint(rates, msg.thrust)

    def accept_setpoint(self, rates_frd: np.ndarray, thrust: float) -> None:
        """A valid rate setpoint (FRD rad/s, normalised thrust) arriving now: it may be lost, and
        acts after the command latency. The fast-time harness feeds setpoints in here."""
        if self._rng.random() < self.config.packet_loss:
            self.count("setpoint_dropped")
            return
        self.count("setpoints")
        now = self.sim_time
        self._setpoint_times.append(now)
        while self._setpoint_times and now - self._setpoint_times[0] > 2.0:
            self._setpoint_times.popleft()
        self._pending.append((now + self.config.command_latency, np.asarray(rates_frd, dtype=float),
                              thrust * self.config.thrust_at_full))

    def _stream_ready(self) -> bool:
        """Setpoints at > 2 Hz for > 1 s (PX4's condition for entering OFFBOARD)."""
        times = list(self._setpoint_times)
        if not times or self.sim_time - times[-1] > 0.5:
            return False
        start = times[-1]
        for t in reversed(times):
            if start - t > 0.5:
                break
            start = t
        return self.sim_time - start > 1.0

    def _on_command(self, link: _Link, msg) -> None:
        cmd = msg.command
        # MAVSDK sends NaN for unused parameters; read them as 0.
        p1, p2, p3 = (v if math.isfinite(v) else 0.0 for v in (msg.param1, msg.param2, msg.param3))
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            result = self._arm(p1 >= 0.5, int(p2) == 21196)
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            result = self._set_mode(int(p1), int(p2), int(p3))
        elif cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            result = self._request_message(link, int(p1))
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(int(p1), p2)
        elif cmd == mavlink.MAV_CMD_INJECT_FAILURE:
            result = self._inject_failure(int(p1), int(p2))
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
            self.count("unknown_commands")
        self.count(f"command_{cmd}")
        link.send(link.mav.command_ack_encode(cmd, result, 0, 0, msg.get_srcSystem(),
                                              msg.get_srcComponent()))

    def _arm(self, arm: bool, force: bool) -> int:
        if arm:
            if not self.armed:
                self.armed = True
                self.hold_position = self.plant.state.pos.copy()
                log.info("armed")
            return mavlink.MAV_RESULT_ACCEPTED
        if self.armed and not self.plant.state.landed and not force:
            return mavlink.MAV_RESULT_DENIED  # PX4 refuses to disarm in flight unless forced
        self.armed = False
        return mavlink.MAV_RESULT_ACCEPTED

    def _set_mode(self, flags: int, main: int, sub: int) -> int:
        if not flags & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_UNSUPPORTED
        if main == MAIN_OFFBOARD:
            if not self._stream_ready():
                self.count("offboard_refused_no_stream")
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            self.main_mode, self.sub_mode = MAIN_OFFBOARD, 0
        elif (main, sub) == (MAIN_AUTO, SUB_LAND):
            self.main_mode, self.sub_mode = MAIN_AUTO, SUB_LAND
        elif (main, sub) in ((MAIN_AUTO, SUB_LOITER), (MAIN_POSCTL, 0)):
            self._enter_hold(main, sub)
        else:
            return mavlink.MAV_RESULT_UNSUPPORTED
        log.info("mode %d/%d", self.main_mode, self.sub_mode)
        return mavlink.MAV_RESULT_ACCEPTED

    def _enter_hold(self, main: int = MAIN_AUTO, sub: int = SUB_LOITER) -> None:
        self.main_mode, self.sub_mode = main, sub
        self.hold_position = self.plant.state.pos.copy()

    def _request_message(self, link: _Link, msg_id: int) -> int:
        mav = link.mav
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            link.send(mav.autopilot_version_encode(0, 0x010F0000, 0, 0, 0, [0] * 8, [0] * 8,
                                                   [0] * 8, 0, 0, 0))
        elif msg_id == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            link.send(mav.home_position_encode(0, 0, 0, 0.0, 0.0, 0.0, [1, 0, 0, 0], 0.0, 0.0, 0.0))
        elif msg_id in self._rates:
            self._next_send[msg_id] = 0.0
        else:
            return mavlink.MAV_RESULT_UNSUPPORTED
        return mavlink.MAV_RESULT_ACCEPTED

    def _inject_failure(self, unit: int, kind: int) -> int:
        """PX4's failure injection for the position estimate (GPS or VIO): OK restores it, OFF
        stops LOCAL_POSITION_NED and ODOMETRY, GARBAGE fills them with NaN."""
        if unit not in (mavlink.FAILURE_UNIT_SENSOR_GPS, mavlink.FAILURE_UNIT_SENSOR_VIO) or kind not in (
                mavlink.FAILURE_TYPE_OK, mavlink.FAILURE_TYPE_OFF, mavlink.FAILURE_TYPE_GARBAGE):
            return mavlink.MAV_RESULT_UNSUPPORTED
        self.position_fault = kind
        log.warning("position estimate failure injected: type %d", kind)
        return mavlink.MAV_RESULT_ACCEPTED

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        if msg_id not in self._rates:
            return mavlink.MAV_RESULT_UNSUPPORTED
        if interval_us == -1:
            self._rates[msg_id] = 0.0
        elif interval_us == 0:
            self._rates[msg_id] = STREAMED[msg_id]
        elif interval_us > 0:
            self._rates[msg_id] = min(1e6 / interval_us, MAX_RATE_HZ)
        else:
            return mavlink.MAV_RESULT_DENIED
        return mavlink.MAV_RESULT_ACCEPTED

    # -- simulation -------------------------------------------------------------------------------

    def _hold_command(self, target: np.ndarray, descend: float | None = None):
        """Simple position hold (or a descent at ``descend`` m/s) for HOLD / LAND."""
        s = self.plant.state
        vel_ref = np.zeros(3) if descend is None else np.array([0.0, 0.0, descend])
        err = target - s.pos
        if descend is not None:
            err[2] = 0.0
        acc = 2.0 * err + 2.5 * (vel_ref - s.vel)
        force = acc - np.array([0.0, 0.0, GRAVITY])  # specific force wanted, NED
        thrust = float(np.linalg.norm(force))
        z_des = -force / thrust
        R = quat_to_rot(s.quat)
        rates = 6.0 * (R.T @ np.cross(R[:, 2], z_des))
        rates[2] = 0.0
        return rates, thrust

    def step(self, dt: float) -> None:
        """Advance the simulation by ``dt`` of sim time (1 ms steps)."""
        cfg = self.config
        now = self.sim_time
        while self._pending and self._pending[0][0] <= now:
            _, rates, thrust = self._pending.popleft()
            self._setpoint = (rates, thrust)
        if self.offboard and (not self._setpoint_times
                              or now - self._setpoint_times[-1] > cfg.offboard_loss_timeout):
            log.warning("offboard setpoints lost for %.1f s: switching to HOLD",
                        cfg.offboard_loss_timeout)
            self.count("offboard_loss")
            self._enter_hold()
        s = self.plant.state
        if not self.armed:
            rates, thrust, on = np.zeros(3), 0.0, False
        elif self.offboard and self._setpoint is not None:
            (rates, thrust), on = self._setpoint, True
        elif self.main_mode == MAIN_AUTO and self.sub_mode == SUB_LAND:
            (rates, thrust), on = self._hold_command(self.hold_position, descend=0.7), True
            if s.landed:
                self._landed_since = self._landed_since if self._landed_since is not None else now
                if now - self._landed_since > 1.0:
                    self.armed = False
                    self._enter_hold()
                    log.info("landed: disarmed")
            else:
                self._landed_since = None
        elif s.landed:
            rates, thrust, on = np.zeros(3), 0.0, True
        else:
            (rates, thrust), on = self._hold_command(self.hold_position), True
        self.plant.step(dt, rates, thrust, motors_on=on)
        snapshot = PlantState(s.pos.copy(), s.vel.copy(), s.quat.copy(), s.rates.copy(),
                              s.rotor_thrust.copy(), s.landed, s.time)
        self._history.append((s.time, snapshot))
        while len(self._history) > 1 and self._history[1][0] <= s.time - cfg.estimate_latency:
            self._history.popleft()

    def estimate(self) -> PlantState:
        """The delayed, noisy state the vehicle reports."""
        cfg = self.config
        st = self._history[0][1] if self._history else self.plant.state
        noise = self._rng.standard_normal(9)
        pos = st.pos + cfg.pos_noise * noise[:3]
        vel = st.vel + cfg.vel_noise * noise[3:6]
        # A small body-frame rotation with angle att_noise * noise per axis.
        q = quat_multiply(st.quat, np.concatenate([[1.0], 0.5 * cfg.att_noise * noise[6:9]]))
        return PlantState(pos, vel, q / np.linalg.norm(q), st.rates.copy(), st.rotor_thrust,
                          st.landed, st.time)

    def _telemetry(self) -> list:
        now = self.sim_time
        due = [mid for mid, hz in self._rates.items() if hz > 0 and now >= self._next_send[mid]]
        if not due:
            return []
        for mid in due:
            self._next_send[mid] = max(self._next_send[mid] + 1.0 / self._rates[mid], now)
        est = self.estimate()
        if self.position_fault == mavlink.FAILURE_TYPE_OFF:
            due = [m for m in due if m not in (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                                               mavlink.MAVLINK_MSG_ID_ODOMETRY)]
        elif self.position_fault == mavlink.FAILURE_TYPE_GARBAGE:
            est.pos, est.vel = np.full(3, np.nan), np.full(3, np.nan)
        ms = int(now * 1000) & 0xFFFFFFFF
        q, r = est.quat, est.rates
        R = quat_to_rot(q)
        roll = math.atan2(R[2, 1], R[2, 2])
        pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
        yaw = math.atan2(R[1, 0], R[0, 0])
        landed_state = 1 if est.landed else (4 if self.sub_mode == SUB_LAND and self.main_mode == MAIN_AUTO else 2)
        out = []
        for mid in due:
            if mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                    mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
                status = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
                out.append(("heartbeat_encode", (mavlink.MAV_TYPE_QUADROTOR,
                                                 mavlink.MAV_AUTOPILOT_PX4, base,
                                                 self.custom_mode(), status)))
            elif mid == mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
                out.append(("attitude_quaternion_encode", (ms, *q, *r)))
            elif mid == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                out.append(("local_position_ned_encode", (ms, *est.pos, *est.vel)))
            elif mid == mavlink.MAVLINK_MSG_ID_ATTITUDE:
                out.append(("attitude_encode", (ms, roll, pitch, yaw, *r)))
            elif mid == mavlink.MAVLINK_MSG_ID_ODOMETRY:
                out.append(("odometry_encode", (int(now * 1e6), mavlink.MAV_FRAME_LOCAL_NED,
                                                mavlink.MAV_FRAME_BODY_FRD, *est.pos, list(q),
                                                *(R.T @ est.vel), *r, [float("nan")] * 21,
                                                [float("nan")] * 21, 0, 0, 100)))
            elif mid == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
                out.append(("sys_status_encode", (0, 0, 0, 500, 12000, -1, -1, 0, 0, 0, 0, 0, 0)))
            elif mid == mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
                out.append(("extended_sys_state_encode", (0, landed_state)))
        return out

    async def run(self) -> None:
        """Open both links and simulate in real time (times ``speed``) until :meth:`stop`."""
        loop = asyncio.get_running_loop()
        cfg, ports = self.config, self.config.ports()
        for name, local, remote in (("offboard", ports["offboard_local"], ports["offboard_remote"]),
                                    ("gcs", ports["gcs_local"], ports["gcs_remote"])):
            link = _Link(self, name, (cfg.host, remote))
            await loop.create_datagram_endpoint(lambda link=link: link, local_addr=(cfg.host, local),
                                                family=socket.AF_INET)
            self.links.append(link)
        log.info("SITL sysid %d: offboard %d->%d, gcs %d->%d", cfg.system_id,
                 ports["offboard_local"], ports["offboard_remote"], ports["gcs_local"],
                 ports["gcs_remote"])
        wall0, sim0 = time.monotonic(), self.sim_time
        try:
            while not self._stop.is_set():
                target = sim0 + (time.monotonic() - wall0) * cfg.speed
                if target - self.sim_time > 0.1:
                    # Too slow for real time (a loaded machine): slip the clock rather than
                    # starve the links, and say so in the statistics.
                    self.count("realtime_overruns")
                    sim0 += target - self.sim_time - 0.02
                    target = self.sim_time + 0.02
                while self.sim_time < target - 1e-9:
                    self.step(self.plant.config.dt)
                    for method, args in self._telemetry():
                        for link in self.links:
                            link.send(getattr(link.mav, method)(*args))
                await asyncio.sleep(0.002)
        finally:
            for link in self.links:
                if link.transport is not None:
                    link.transport.close()
            log.info(self.report())

    def stop(self) -> None:
        self._stop.set()
