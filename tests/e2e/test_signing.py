"""Signed MAVLink end to end: the daemon and ``skylap sitl`` both requiring signatures."""

import asyncio
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from protocol.autopilots import PX4
from protocol.frames import ned_to_zup
from protocol.mavlink import Codec
from protocol.signing import Policy, SigningSetup
from service.daemon import Service, ServiceConfig
from service.fly import FlySettings, fly_waypoints

pytestmark = pytest.mark.realtime


def ack_for(sock: socket.socket, codec: Codec, command: int, timeout: float = 1.5):
    """The COMMAND_ACK for ``command`` arriving on ``sock`` within ``timeout``, or None."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        sock.settimeout(max(0.01, deadline - time.monotonic()))
        try:
            data = sock.recv(65536)
        except socket.timeout:
            return None
        for msg in codec.decode(data):
            if msg.get_type() == "COMMAND_ACK" and msg.command == command:
                return msg
    return None


@pytest.mark.long(11)
async def test_signed_goto_and_unsigned_or_replayed_commands_are_ignored(signed_sitl, key_file, tmp_path):
    config = ServiceConfig(connect=signed_sitl.connect, zenoh=False, log_dir=str(tmp_path / "logs"),
                           signing="require", signing_key_file=key_file)
    service = Service(config)
    await service.start()
    try:
        await service.wait_vehicle()
        await fly_waypoints(service, [(0, 0, -3)], FlySettings(hold=0.5, land=False))
        summary = await fly_waypoints(service, [(3, 0, -4)], FlySettings(hold=1.0, land=False))
        port = signed_sitl.ports["offboard_local_port"]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind(("127.0.0.1", 0))
            unsigned = Codec(245, 190)
            land = unsigned.set_mode(1, PX4, "LAND")
            sock.sendto(land, ("127.0.0.1", port))  # unsigned: ignored, no ACK, still OFFBOARD
            unsigned_ack = await asyncio.to_thread(ack_for, sock, unsigned, mavlink.MAV_CMD_DO_SET_MODE)
            signer = Codec(245, 190, SigningSetup(Policy.REQUIRE, key_file, 7))
            request = signer.command_long(1, mavlink.MAV_CMD_REQUEST_MESSAGE,
                                          [mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION])
            sock.sendto(request, ("127.0.0.1", port))
            signed_ack = await asyncio.to_thread(ack_for, sock, signer, mavlink.MAV_CMD_REQUEST_MESSAGE)
            sock.sendto(request, ("127.0.0.1", port))  # the same bytes again: a replay
            replay_ack = await asyncio.to_thread(ack_for, sock, signer, mavlink.MAV_CMD_REQUEST_MESSAGE)
            roll = unsigned.rate_setpoint(1, (8.0, 0.0, 0.0), 0.9)  # a foreign setpoint stream
            worst = 0.0
            for _ in range(50):
                sock.sendto(roll, ("127.0.0.1", port))
                await asyncio.sleep(0.01)
                worst = max(worst, float(np.linalg.norm(service.estimate().pos - ned_to_zup([3, 0, -4]))))
        mode = await asyncio.to_thread(signed_sitl.mode)
        engaged = service.engaged
    finally:
        await service.stop()
    assert summary["reached"], summary
    assert summary["flight_time_s"] <= 1.25 * summary["first_plan_duration_s"], summary
    assert service.link.peer_signs and "signature_rejected" not in service.counters
    assert unsigned_ack is None and replay_ack is None
    assert worst < 0.1, worst  # the unsigned roll-rate stream did not move it
    assert signed_ack is not None and signed_ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert engaged and mode == "OFFBOARD"


async def test_a_daemon_without_the_key_refuses_offboard_and_says_why(signed_sitl, tmp_path):
    service = Service(ServiceConfig(connect=signed_sitl.connect, zenoh=False, log_dir=None))
    await service.start()
    try:
        with pytest.raises(RuntimeError, match="signs its MAVLink messages"):
            await service.engage()  # its handshake goes unanswered: it says why at once
    finally:
        await service.stop()
    assert not service.vehicle_armed
