"""The SITL's MAVLink endpoint, driven with pymavlink over real UDP sockets on loopback."""

import math
import socket
import threading
import time

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from protocol.frames import GRAVITY
from sitl.vehicle import SimVehicle, VehicleConfig

HOVER = GRAVITY / 20.0


@pytest.fixture
def sitl(sitl_endpoint):
    """The vehicle behind the endpoint and an offboard client's pymavlink connection to it."""
    ports = sitl_endpoint.config.ports()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ports['offboard_remote']}",
                                      source_system=245, source_component=190)
    hb = conn.wait_heartbeat(timeout=30)  # a fresh checkout compiles the physics first
    assert hb is not None
    yield sitl_endpoint.vehicle, conn
    conn.close()


def rate_on_the_vehicle_clock(conn, mtype: str, count: int = 40) -> float:
    """The rate [Hz] of ``count`` consecutive ``mtype`` messages, timed by their time_boot_ms:
    what the vehicle streams, whatever the load on this machine does to the wall clock."""
    stamps = []
    while len(stamps) < count:
        msg = conn.recv_match(type=mtype, blocking=True, timeout=5)
        assert msg is not None, mtype
        stamps.append(msg.time_boot_ms)
    return (count - 1) / ((stamps[-1] - stamps[0]) / 1000.0)


def command(conn, cmd, *params, timeout=2.0, attempts=3):
    """Send COMMAND_LONG and wait for its ACK, resending like MAVSDK does."""
    params = list(params) + [0.0] * (7 - len(params))
    conn.seen = []
    for attempt in range(attempts):
        conn.mav.command_long_send(1, 1, cmd, attempt, *params)
        ack = _wait_ack(conn, cmd, timeout)
        if ack is not None:
            return ack
    raise AssertionError(f"no COMMAND_ACK for {cmd}")


def _wait_ack(conn, cmd, timeout):
    deadline = time.time() + timeout
    while time.time() < deadline:
        msg = conn.recv_match(blocking=True, timeout=0.2)
        if msg is None:
            continue
        conn.seen.append(msg.get_type())
        if msg.get_type() == "COMMAND_ACK" and msg.command == cmd:
            return msg
    return None


class SetpointStream:
    """Streams SET_ATTITUDE_TARGET at ``hz`` from its own socket in a background thread, as an
    offboard client (MAVSDK, the daemon) does while it waits for ACKs."""

    def __init__(self, vehicle_port, thrust=HOVER, hz=50.0):
        self.thrust, self.hz = thrust, hz
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.mav = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
        self.target = ("127.0.0.1", vehicle_port)
        self.running = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while self.running.is_set():
            msg = self.mav.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0, self.thrust)
            self.sock.sendto(msg.pack(self.mav), self.target)
            time.sleep(1.0 / self.hz)

    def __enter__(self):
        self.running.set()
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.running.clear()
        self.thread.join()
        self.sock.close()


def heartbeat_with_main_mode(conn, main_mode, timeout):
    """The first heartbeat reporting ``main_mode``; heartbeats buffered before the change are skipped."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=1.5)
        if hb is not None and (hb.custom_mode >> 16) & 0xFF == main_mode:
            return hb
    raise AssertionError(f"no heartbeat in main mode {main_mode} within {timeout} s")


def wait_for(predicate, timeout):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return False


def latest(conn, mtype, timeout=1.0):
    msg = conn.recv_match(type=mtype, blocking=True, timeout=timeout)
    assert msg is not None, mtype
    while True:
        newer = conn.recv_match(type=mtype, blocking=False)
        if newer is None:
            return msg
        msg = newer


def test_heartbeat_and_streams_look_like_px4(sitl):
    _, conn = sitl
    hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4 and hb.type == mavlink.MAV_TYPE_QUADROTOR
    assert hb.get_srcComponent() == 1 and not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert rate_on_the_vehicle_clock(conn, "LOCAL_POSITION_NED") == pytest.approx(50.0, rel=0.03)
    assert rate_on_the_vehicle_clock(conn, "ATTITUDE_QUATERNION") == pytest.approx(50.0, rel=0.03)
    for mtype in ("ATTITUDE_QUATERNION", "ODOMETRY", "EXTENDED_SYS_STATE", "SYS_STATUS"):
        assert conn.recv_match(type=mtype, blocking=True, timeout=2) is not None
    assert latest(conn, "EXTENDED_SYS_STATE").landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND


def test_arm_offboard_handshake_climb_and_offboard_loss(sitl):
    vehicle, conn = sitl
    assert command(conn, 400, 1).result == mavlink.MAV_RESULT_ACCEPTED
    # OFFBOARD is refused until setpoints have streamed for more than 1 s (of the vehicle's clock).
    assert command(conn, 176, 1, 6).result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    with SetpointStream(vehicle.config.ports()["offboard_local"]) as stream:
        started = vehicle.sim_time
        assert wait_for(lambda: vehicle.sim_time - started > 1.3, timeout=10)
        assert command(conn, 176, 1, 6).result == mavlink.MAV_RESULT_ACCEPTED
        hb = heartbeat_with_main_mode(conn, 6, timeout=3)
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        z0 = latest(conn, "LOCAL_POSITION_NED").z
        stream.thrust = 0.6
        climb_start = vehicle.sim_time
        assert wait_for(lambda: vehicle.sim_time - climb_start > 1.5, timeout=10)
        z1 = latest(conn, "LOCAL_POSITION_NED").z
        assert z1 < z0 - 0.3  # NED: climbing is z decreasing
    # The stream stopped: after the 1 s loss timeout the vehicle leaves OFFBOARD for HOLD.
    t_stop = vehicle.sim_time
    hb = heartbeat_with_main_mode(conn, 4, timeout=3)
    assert (hb.custom_mode >> 24) & 0xFF == 3  # AUTO.LOITER (HOLD)
    assert vehicle.sim_time - t_stop > 0.9  # not before the 1 s loss timeout
    assert vehicle.stats.get("offboard_loss") == 1
    assert command(conn, 400, 0).result == mavlink.MAV_RESULT_DENIED  # in flight
    assert command(conn, 176, 1, 4, 6).result == mavlink.MAV_RESULT_ACCEPTED  # LAND


def test_requests_and_intervals(sitl):
    _, conn = sitl
    assert command(conn, 512, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0
    assert "AUTOPILOT_VERSION" in conn.seen
    assert command(conn, 512, mavlink.MAVLINK_MSG_ID_HOME_POSITION).result == 0
    assert command(conn, 511, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1e6 / 100).result == 0
    latest(conn, "LOCAL_POSITION_NED")
    assert rate_on_the_vehicle_clock(conn, "LOCAL_POSITION_NED") == pytest.approx(100.0, rel=0.03)
    assert command(conn, 511, 9999, 1e5).result == mavlink.MAV_RESULT_UNSUPPORTED
    assert command(conn, 31000).result == mavlink.MAV_RESULT_UNSUPPORTED


def test_bad_input_is_counted_never_fatal(sitl):
    vehicle, conn = sitl
    ports = vehicle.config.ports()
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target = ("127.0.0.1", ports["offboard_local"])
    raw.sendto(b"\x00garbage\xff" * 10, target)
    frame = bytearray(conn.mav.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0, 0.5)
                      .pack(conn.mav))
    frame[-1] ^= 0xFF  # break the CRC
    raw.sendto(bytes(frame), target)
    raw.sendto(bytes(frame[:7]), target)  # truncated
    conn.mav.set_attitude_target_send(0, 7, 1, 128, [1, 0, 0, 0], 0, 0, 0, 0.5)  # other vehicle
    conn.mav.set_attitude_target_send(0, 1, 1, 128, [1, 0, 0, 0], math.nan, 0, 0, 0.5)
    conn.mav.set_attitude_target_send(0, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0, 1.5)
    time.sleep(0.3)
    assert vehicle.stats.get("bad_crc_or_garbage", 0) >= 1
    assert vehicle.stats.get("other_sysid") == 1
    assert vehicle.stats.get("setpoint_out_of_range") == 2
    assert conn.recv_match(type="HEARTBEAT", blocking=True, timeout=2) is not None
    raw.close()


def test_instance_offsets_ports_and_sysid_like_px4():
    cfg = VehicleConfig(instance=2)
    assert cfg.ports() == {"offboard_local": 14582, "offboard_remote": 14542, "gcs_local": 18572,
                           "gcs_remote": 14552}
    assert cfg.system_id == 3


def test_estimate_noise_has_the_configured_spread():
    vehicle = SimVehicle(VehicleConfig(pos_noise=0.01, vel_noise=0.02, att_noise=0.005, seed=3))
    vehicle.step(0.05)  # level and at rest on the ground
    est = [vehicle.estimate() for _ in range(4000)]
    pos = np.array([e.pos for e in est])
    vel = np.array([e.vel for e in est])
    angles = 2 * np.array([e.quat[1:] * np.sign(e.quat[0]) for e in est])  # small-angle rotation
    assert pos.std(axis=0) == pytest.approx([0.01] * 3, rel=0.1)
    assert vel.std(axis=0) == pytest.approx([0.02] * 3, rel=0.1)
    assert angles.std(axis=0) == pytest.approx([0.005] * 3, rel=0.1)


def test_parameters_home_and_sensor_health_like_px4(sitl):
    """Issue 15: a ground station asks for parameters and home and reads sensor health."""
    vehicle, conn = sitl
    conn.mav.param_request_list_send(1, 1)
    values = {}
    deadline = time.time() + 3
    while len(values) < 9 and time.time() < deadline:
        msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if msg is not None:
            values[msg.param_id] = (msg.param_value, msg.param_count)
    assert values["COM_OF_LOSS_T"] == (pytest.approx(1.0), 9)
    assert values["MC_AIRMODE"][0] == 0  # PX4's default mixer: the thrust is never raised for the torques
    assert values["MPC_THR_HOVER"][0] == pytest.approx(HOVER, rel=1e-6)
    gains = [values[name][0] for name in ("MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P")]
    assert gains == pytest.approx([6.5, 6.5, 2.8])
    conn.mav.param_request_read_send(1, 1, b"MAV_SYS_ID", -1)
    msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
    assert msg.param_id == "MAV_SYS_ID" and msg.param_value == 1.0
    assert command(conn, mavlink.MAV_CMD_GET_HOME_POSITION).result == mavlink.MAV_RESULT_ACCEPTED
    assert "HOME_POSITION" in conn.seen
    status = latest(conn, "SYS_STATUS", timeout=2)
    gps = mavlink.MAV_SYS_STATUS_SENSOR_GPS
    assert status.onboard_control_sensors_present & gps and status.onboard_control_sensors_health & gps
    command(conn, mavlink.MAV_CMD_INJECT_FAILURE, mavlink.FAILURE_UNIT_SENSOR_GPS, mavlink.FAILURE_TYPE_OFF)
    time.sleep(0.3)
    assert not latest(conn, "SYS_STATUS", timeout=2).onboard_control_sensors_health & gps


def _param(conn, name, timeout=2.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if msg is not None and msg.param_id == name:
            return msg.param_value
    return None


def test_a_ground_station_sets_the_parameters_the_sitl_flies_by(sitl):
    """Issue 15: PARAM_SET of COM_OF_LOSS_T and MC_ROLL_P is flown and read back; a read-only or
    out-of-range one is answered with the value it still has."""
    vehicle, conn = sitl
    conn.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 0.5, mavlink.MAV_PARAM_TYPE_REAL32)
    assert _param(conn, "COM_OF_LOSS_T") == pytest.approx(0.5)
    assert vehicle.commander.offboard_loss_timeout == pytest.approx(0.5)
    conn.mav.param_set_send(1, 1, b"MC_ROLL_P", 5.0, mavlink.MAV_PARAM_TYPE_REAL32)
    assert _param(conn, "MC_ROLL_P") == pytest.approx(5.0)
    conn.mav.param_set_send(1, 1, b"MPC_THR_HOVER", 0.9, mavlink.MAV_PARAM_TYPE_REAL32)
    assert _param(conn, "MPC_THR_HOVER") == pytest.approx(HOVER, rel=1e-6)
    conn.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", -1.0, mavlink.MAV_PARAM_TYPE_REAL32)
    assert _param(conn, "COM_OF_LOSS_T") == pytest.approx(0.5)
    assert vehicle.stats["params_refused"] == 2
