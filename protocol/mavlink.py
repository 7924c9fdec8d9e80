"""The MAVLink message set of the offboard link: connection URLs, decoding, encoding.

Frames stay MAVLink's here (local NED, body FRD); :mod:`protocol.frames` converts. Datagrams are
decoded one at a time with the parser reset in between, so a truncated frame never swallows the
next datagram, and nothing malformed raises: it comes back as ``BAD_DATA``.
"""

from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from .autopilots import PX4, Autopilot
from .frames import quat_to_rot
from .signing import SigningSetup

RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED",
                4: "FAILED", 5: "IN_PROGRESS", 6: "CANCELLED"}
# SET_ATTITUDE_TARGET type_mask bits, and the two masks skylap sends.
IGNORE_ROLL_PITCH_RATES = 0b11  #: bits a rate setpoint must leave clear
IGNORE_YAW_RATE = 4
ATTITUDE_IGNORE = 128
RATES_AND_THRUST = ATTITUDE_IGNORE  #: body rates + thrust
ATTITUDE_AND_THRUST = IGNORE_ROLL_PITCH_RATES | IGNORE_YAW_RATE  #: attitude + thrust (PX4 ignores rates then)
FORCE_DISARM_MAGIC = 21196  #: MAV_CMD_COMPONENT_ARM_DISARM param2 that forces a disarm in flight
COMPONENT_AUTOPILOT = 1
COMPONENT_ONBOARD_COMPUTER = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER


@dataclass(frozen=True)
class Endpoint:
    """A UDP endpoint: ``udpin`` listens on host:port and replies to the last sender, ``udpout``
    sends to host:port from an ephemeral port."""

    mode: str
    host: str
    port: int

    @classmethod
    def parse(cls, url: str) -> "Endpoint":
        """``udpin:HOST:PORT`` / ``udpin://HOST:PORT`` / ``udpout:...`` (``udp`` = ``udpin``)."""
        text = url.strip()
        scheme, sep, rest = text.partition(":")
        rest = rest[2:] if rest.startswith("//") else rest
        scheme = {"udp": "udpin"}.get(scheme, scheme)
        host, _, port = rest.rpartition(":")
        if not sep or scheme not in ("udpin", "udpout") or not port.isdigit() \
                or not 0 < int(port) < 65536:
            raise ValueError(f"connection URL must look like udpin:0.0.0.0:14540 or "
                             f"udpout:127.0.0.1:14580, got {url!r}")
        return cls(scheme, host or "0.0.0.0", int(port))


@dataclass(frozen=True)
class VehicleSnapshot:
    """What a vehicle's telemetry reports at one instant, in MAVLink's frames (local NED, body FRD)."""

    time: float  #: the vehicle's clock [s] (time_boot_ms, time_usec)
    pos: np.ndarray
    vel: np.ndarray
    quat: np.ndarray  #: (w, x, y, z), body FRD -> NED
    rates: np.ndarray  #: body FRD [rad/s]
    armed: bool
    custom_mode: int
    landed_state: int  #: MAV_LANDED_STATE_*
    position_ok: bool = True  #: the position estimate is healthy (SYS_STATUS's GPS bit)
    autopilot: Autopilot = PX4  #: whose heartbeat, modes and version the vehicle reports


SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)  #: what a PX4 quadrotor reports present


class Codec:
    """Encoder/decoder for one link, identifying as ``system``/``component``, signing as
    ``signing`` says (:mod:`protocol.signing`; a frame that fails the policy decodes as BAD_DATA
    with a reason that names the signature)."""

    def __init__(self, system: int = 1, component: int = COMPONENT_ONBOARD_COMPUTER,
                 signing: SigningSetup | None = None):
        self.mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
        self.mav.robust_parsing = True
        self.signing = signing
        if signing is not None:
            signing.apply(self.mav)
        self._boot = time.monotonic()

    def save_signing_timestamp(self) -> None:
        """Persist the outgoing signing timestamp, so the next session starts above it."""
        if self.signing is not None and self.signing.enabled:
            self.signing.save_timestamp(self.mav.signing.timestamp)

    def decode(self, datagram: bytes) -> list:
        """Messages in one datagram; malformed frames come back as BAD_DATA, never raise."""
        self.mav.buf, self.mav.buf_index = bytearray(), 0
        self.mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        try:
            return self.mav.parse_buffer(datagram) or []
        except Exception:  # pymavlink raises on some malformed frames
            return [mavlink.MAVLink_bad_data(datagram, "unparseable datagram")]

    def _pack(self, msg) -> bytes:
        return msg.pack(self.mav)

    def time_boot_ms(self) -> int:
        return int((time.monotonic() - self._boot) * 1000) & 0xFFFFFFFF

    def telemetry(self, msg_id: int, snap: VehicleSnapshot) -> bytes:
        """One streamed message of a quadrotor (ODOMETRY's velocity in body FRD, like PX4's)."""
        mav, ms = self.mav, int(snap.time * 1000) & 0xFFFFFFFF
        if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                mavlink.MAV_MODE_FLAG_SAFETY_ARMED if snap.armed else 0)
            msg = mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, snap.autopilot.mav_autopilot, base,
                                       snap.custom_mode, mavlink.MAV_STATE_ACTIVE if snap.armed
                                       else mavlink.MAV_STATE_STANDBY)
        elif msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            msg = mav.attitude_quaternion_encode(ms, *snap.quat, *snap.rates)
        elif msg_id == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            msg = mav.local_position_ned_encode(ms, *snap.pos, *snap.vel)
        elif msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE:
            msg = mav.attitude_encode(ms, *euler_of(snap.quat), *snap.rates)
        elif msg_id == mavlink.MAVLINK_MSG_ID_ODOMETRY:
            nan21 = [math.nan] * 21
            msg = mav.odometry_encode(int(snap.time * 1e6), mavlink.MAV_FRAME_LOCAL_NED,
                                      mavlink.MAV_FRAME_BODY_FRD, *snap.pos, list(snap.quat),
                                      *(quat_to_rot(snap.quat).T @ snap.vel), *snap.rates, nan21,
                                      nan21, 0, 0, 100)
        elif msg_id == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
            health = SENSORS if snap.position_ok else SENSORS & ~mavlink.MAV_SYS_STATUS_SENSOR_GPS
            msg = mav.sys_status_encode(SENSORS, SENSORS, health, 500, 12000, -1, -1, 0, 0, 0, 0, 0, 0)
        elif msg_id == mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            msg = mav.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, snap.landed_state)
        elif msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            msg = mav.autopilot_version_encode(0, snap.autopilot.flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                               0, 0, 0)
        elif msg_id == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            msg = mav.home_position_encode(0, 0, 0, 0.0, 0.0, 0.0, [1, 0, 0, 0], 0.0, 0.0, 0.0)
        else:
            raise ValueError(f"no telemetry encoder for message id {msg_id}")
        return self._pack(msg)

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> bytes:
        return self._pack(self.mav.statustext_encode(severity, text.encode()[:50]))

    def ball_position(self, time_s: float, throw: int, pos_ned) -> bytes:
        """A tracked ball's position (see :func:`ball_of`)."""
        return self._pack(self.mav.debug_vect_encode(f"{BALL_NAME}{throw}".encode(), int(time_s * 1e6),
                                                     *(float(v) for v in pos_ned)))

    def pendulum_offset(self, time_s: float, offset_ned) -> bytes:
        """A tracked pendulum's centre of mass from its base (see :func:`pendulum_of`)."""
        return self._pack(self.mav.debug_vect_encode(PENDULUM_NAME.encode(), int(time_s * 1e6),
                                                     *(float(v) for v in offset_ned)))

    def param_value(self, name: str, value: float, param_type: int, count: int, index: int) -> bytes:
        return self._pack(self.mav.param_value_encode(name.encode(), float(value), param_type, count, index))

    def param_request_read(self, target_system: int, name: str) -> bytes:
        return self._pack(self.mav.param_request_read_encode(target_system, COMPONENT_AUTOPILOT,
                                                             name.encode(), -1))

    def command_ack(self, command: int, result: int, target_system: int, target_component: int) -> bytes:
        return self._pack(self.mav.command_ack_encode(command, result, 0, 0, target_system,
                                                      target_component))

    def heartbeat(self) -> bytes:
        return self._pack(self.mav.heartbeat_encode(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink.MAV_STATE_ACTIVE))

    def rate_setpoint(self, target_system: int, rates_frd, thrust: float) -> bytes:
        """SET_ATTITUDE_TARGET, type_mask 128: body rates FRD [rad/s], normalised thrust 0..1."""
        p, q, r = (float(x) for x in rates_frd)
        thrust = float(thrust)
        if not all(math.isfinite(v) for v in (p, q, r, thrust)) or not 0.0 <= thrust <= 1.0:
            raise ValueError(f"setpoint must be finite with thrust in [0, 1], got "
                             f"rates {rates_frd}, thrust {thrust}")
        return self._pack(self.mav.set_attitude_target_encode(
            self.time_boot_ms(), target_system, COMPONENT_AUTOPILOT, RATES_AND_THRUST,
            [1.0, 0.0, 0.0, 0.0], p, q, r, thrust))

    def attitude_setpoint(self, target_system: int, q_ned_frd, thrust: float) -> bytes:
        """SET_ATTITUDE_TARGET, attitude + thrust: a unit quaternion (w, x, y, z) NED -> FRD,
        normalised thrust 0..1."""
        q = [float(x) for x in q_ned_frd]
        thrust = float(thrust)
        if not all(math.isfinite(v) for v in (*q, thrust)) or not 0.0 <= thrust <= 1.0 \
                or abs(math.hypot(*q) - 1.0) > 1e-3:
            raise ValueError(f"setpoint must be a unit quaternion with thrust in [0, 1], got "
                             f"q {q_ned_frd}, thrust {thrust}")
        return self._pack(self.mav.set_attitude_target_encode(
            self.time_boot_ms(), target_system, COMPONENT_AUTOPILOT, ATTITUDE_AND_THRUST, q, 0.0, 0.0, 0.0,
            thrust))

    def command_long(self, target_system: int, command: int, params, confirmation: int = 0) -> bytes:
        params = list(params) + [0.0] * (7 - len(params))
        return self._pack(self.mav.command_long_encode(target_system, COMPONENT_AUTOPILOT, command,
                                                       confirmation, *params))

    def arm(self, target_system: int, arm: bool, confirmation: int = 0) -> bytes:
        return self.command_long(target_system, mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                                 [1.0 if arm else 0.0], confirmation)

    def set_mode(self, target_system: int, autopilot: Autopilot, mode: str, confirmation: int = 0) -> bytes:
        """MAV_CMD_DO_SET_MODE to ``mode``, by ``autopilot``'s name for it."""
        return self.command_long(target_system, mavlink.MAV_CMD_DO_SET_MODE,
                                 [mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                  *autopilot.set_mode_params(autopilot.custom_mode(mode))], confirmation)


@dataclass(frozen=True)
class PositionNed:
    """LOCAL_POSITION_NED or the position part of ODOMETRY: NED metres and m/s."""

    pos: np.ndarray
    vel: np.ndarray


def position_of(msg) -> PositionNed | None:
    """Position/velocity (NED) from LOCAL_POSITION_NED or ODOMETRY (local NED frame)."""
    kind = msg.get_type()
    if kind == "LOCAL_POSITION_NED":
        return PositionNed(np.array([msg.x, msg.y, msg.z]), np.array([msg.vx, msg.vy, msg.vz]))
    if kind == "ODOMETRY" and msg.frame_id == mavlink.MAV_FRAME_LOCAL_NED:
        vel = np.array([msg.vx, msg.vy, msg.vz])
        if msg.child_frame_id == mavlink.MAV_FRAME_BODY_FRD:
            q = np.asarray(msg.q, dtype=float)
            degenerate = not (np.all(np.isfinite(q)) and np.linalg.norm(q) > 0.5)
            vel = np.full(3, np.nan) if degenerate else quat_to_rot(q) @ vel
        return PositionNed(np.array([msg.x, msg.y, msg.z]), vel)
    return None


BALL_NAME = "ball"  #: DEBUG_VECT.name prefix of a ball sighting, followed by the throw number


@dataclass(frozen=True)
class BallSighting:
    """A motion-capture sighting of a thrown ball (issue 13): DEBUG_VECT named ``ball<N>`` from
    the vehicle, time_usec on the vehicle's clock, x, y, z local NED [m]. MAVLink rather than
    zenoh, so that it arrives on the bound, signed autopilot link: a ball decides where the
    vehicle flies, and an unauthenticated sender must not be able to invent one. No autopilot
    acts on DEBUG_VECT."""

    time: float  #: [s] the vehicle's clock
    throw: int
    pos: np.ndarray


def ball_of(msg) -> BallSighting | None:
    """The sighting a DEBUG_VECT carries (None for any other message, or a malformed one)."""
    name = _debug_vect_name(msg)
    if name is None or not name.startswith(BALL_NAME) or not name[len(BALL_NAME):].isdigit():
        return None
    pos = np.array([msg.x, msg.y, msg.z], dtype=float)
    if not np.all(np.isfinite(pos)):
        return None
    return BallSighting(msg.time_usec / 1e6, int(name[len(BALL_NAME):]), pos)


PENDULUM_NAME = "pendulum"  #: DEBUG_VECT.name of a pendulum sighting


@dataclass(frozen=True)
class PendulumSighting:
    """A motion-capture sighting of the pendulum on the vehicle (issue 14): DEBUG_VECT named
    ``pendulum``, time_usec on the vehicle's clock, x, y, z its centre of mass from its base,
    local NED [m]. On the autopilot's link for the ball's reason: it steers the vehicle."""

    time: float  #: [s] the vehicle's clock
    offset: np.ndarray


def _debug_vect_name(msg) -> str | None:
    if msg.get_type() != "DEBUG_VECT":
        return None
    name = msg.name if isinstance(msg.name, str) else msg.name.decode(errors="replace")
    return name.rstrip("\x00")


def pendulum_of(msg) -> PendulumSighting | None:
    """The sighting a DEBUG_VECT carries (None for any other message, or a non-finite one)."""
    if _debug_vect_name(msg) != PENDULUM_NAME:
        return None
    offset = np.array([msg.x, msg.y, msg.z], dtype=float)
    return PendulumSighting(msg.time_usec / 1e6, offset) if np.all(np.isfinite(offset)) else None


def param_name(msg) -> str:
    """The parameter id of PARAM_VALUE / PARAM_REQUEST_READ, as text without padding."""
    raw = msg.param_id
    return (raw if isinstance(raw, str) else raw.decode(errors="replace")).rstrip("\x00")


def euler_of(q) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad], ZYX, of a quaternion body FRD -> NED (the ATTITUDE message's)."""
    R = quat_to_rot(q)
    return (math.atan2(R[2, 1], R[2, 2]), -math.asin(max(-1.0, min(1.0, R[2, 0]))),
            math.atan2(R[1, 0], R[0, 0]))


def attitude_of(msg) -> np.ndarray | None:
    """Quaternion (w, x, y, z), body FRD -> local NED, from ATTITUDE_QUATERNION or ODOMETRY."""
    kind = msg.get_type()
    if kind == "ATTITUDE_QUATERNION":
        return np.array([msg.q1, msg.q2, msg.q3, msg.q4])
    if kind == "ODOMETRY" and msg.frame_id == mavlink.MAV_FRAME_LOCAL_NED:
        return np.array(msg.q, dtype=float)
    return None


def body_rates_of(msg) -> np.ndarray | None:
    """Body rates FRD [rad/s] from ATTITUDE_QUATERNION or ODOMETRY (the gyro's, filtered)."""
    if msg.get_type() == "ATTITUDE_QUATERNION" or (
            msg.get_type() == "ODOMETRY" and msg.frame_id == mavlink.MAV_FRAME_LOCAL_NED):
        return np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed], dtype=float)
    return None


class TlogWriter:
    """A MAVLink telemetry log: each message as a big-endian uint64 microsecond UNIX time followed
    by its raw bytes (the format of MAVProxy / QGroundControl .tlog files)."""

    def __init__(self, path: str):
        self._file = open(path, "ab")

    def write(self, raw: bytes, when: float | None = None) -> None:
        stamp = int((time.time() if when is None else when) * 1e6)
        self._file.write(struct.pack(">Q", stamp) + raw)

    def tell(self) -> int:
        return self._file.tell()

    def close(self) -> None:
        self._file.close()
