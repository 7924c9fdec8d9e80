"""protocol.mavlink and protocol.monitor: URLs, encoding, robust decoding, tlogs, zenoh payloads."""

import json
from dataclasses import replace

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from protocol import monitor
from protocol.autopilots import ARDUPILOT, PX4, autopilot_named, heartbeat_mode
from protocol.mavlink import Codec, Endpoint, TlogWriter, attitude_of, position_of


@pytest.mark.parametrize("url,expected", [
    ("udpin:0.0.0.0:14540", Endpoint("udpin", "0.0.0.0", 14540)),
    ("udpin://127.0.0.1:14541", Endpoint("udpin", "127.0.0.1", 14541)),
    ("udp://:14540", Endpoint("udpin", "0.0.0.0", 14540)),
    ("udpout:127.0.0.1:14580", Endpoint("udpout", "127.0.0.1", 14580)),
])
def test_endpoint_urls(url, expected):
    assert Endpoint.parse(url) == expected


@pytest.mark.parametrize("url", ["tcp:1.2.3.4:5", "udpin:host", "udpin:0.0.0.0:99999", "14540"])
def test_bad_endpoint_urls_are_rejected(url):
    with pytest.raises(ValueError, match="connection URL"):
        Endpoint.parse(url)


def test_rate_setpoint_round_trips_with_mask_128():
    raw = Codec(1, 191).rate_setpoint(7, [0.1, -0.2, 0.3], 0.55)
    (msg,) = Codec(9, 1).decode(raw)
    assert msg.get_type() == "SET_ATTITUDE_TARGET" and msg.type_mask == 128
    assert (msg.target_system, msg.target_component) == (7, 1)
    np.testing.assert_allclose([msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate],
                               [0.1, -0.2, 0.3], rtol=1e-6)
    assert msg.thrust == pytest.approx(0.55)


@pytest.mark.parametrize("rates,thrust", [([np.nan, 0, 0], 0.5), ([0, 0, 0], 1.5), ([0, 0, 0], -0.1)])
def test_rate_setpoint_refuses_invalid_values(rates, thrust):
    with pytest.raises(ValueError):
        Codec().rate_setpoint(1, rates, thrust)


def test_set_mode_and_arm_commands():
    codec, peer = Codec(), Codec(1, 1)
    (mode,) = peer.decode(codec.set_mode(1, PX4, "LAND"))
    assert (mode.command, mode.param1, mode.param2, mode.param3) == (176, 1, 4, 6)  # AUTO.LAND
    (mode,) = peer.decode(codec.set_mode(1, ARDUPILOT, "GUIDED_NOGPS"))
    assert (mode.command, mode.param1, mode.param2, mode.param3) == (176, 1, 20, 0)
    with pytest.raises(ValueError, match="PX4 has no mode 'GUIDED_NOGPS'"):
        codec.set_mode(1, PX4, "GUIDED_NOGPS")
    (arm,) = peer.decode(codec.arm(1, True, confirmation=2))
    assert (arm.command, arm.param1, arm.confirmation) == (400, 1, 2)


def test_decoding_never_raises_and_does_not_carry_garbage_over():
    codec, sender = Codec(), Codec(1, 1)
    good = sender.heartbeat()
    assert [m.get_type() for m in codec.decode(good)] == ["HEARTBEAT"]
    assert all(m.get_type() == "BAD_DATA" for m in codec.decode(b"\xfd\x09garbage"))
    corrupted = bytearray(good)
    corrupted[-1] ^= 0xFF
    assert all(m.get_type() == "BAD_DATA" for m in codec.decode(bytes(corrupted)))
    assert [m.get_type() for m in codec.decode(good[:7])] in ([], ["BAD_DATA"])
    assert [m.get_type() for m in codec.decode(good)] == ["HEARTBEAT"]  # the truncation is forgotten


def test_modes_from_custom_mode_by_each_autopilots_numbers():
    assert PX4.mode_name(6 << 16) == "OFFBOARD" and PX4.mode_name((4 << 16) | (6 << 24)) == "LAND"
    assert PX4.mode_name((3 << 16) | (1 << 24)) == "POSCTL"  # a sub mode outside AUTO names nothing
    assert PX4.mode_name(4 << 16) == "mode 0x40000"  # AUTO without a known sub mode
    assert ARDUPILOT.mode_name(20) == "GUIDED_NOGPS" and ARDUPILOT.mode_name(9) == "LAND"
    for autopilot in (PX4, ARDUPILOT):
        for name, custom in autopilot.modes.items():
            assert autopilot.custom_of_set_mode(*autopilot.set_mode_params(custom)) == custom, name
    peer = mavlink.MAVLink(None, 1, 1)
    beat = peer.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 1, 5, 4)
    assert heartbeat_mode(beat) == "LOITER"
    beat.autopilot = mavlink.MAV_AUTOPILOT_GENERIC
    assert heartbeat_mode(beat) == "mode 0x5"
    with pytest.raises(ValueError, match="px4, ardupilot"):
        autopilot_named("betaflight")


def test_estimates_from_position_attitude_and_odometry():
    mav = mavlink.MAVLink(None, 1, 1)
    lpn = mav.local_position_ned_encode(0, 1, 2, 3, 4, 5, 6)
    assert position_of(lpn).pos.tolist() == [1, 2, 3] and position_of(lpn).vel.tolist() == [4, 5, 6]
    att = mav.attitude_quaternion_encode(0, 1, 0, 0, 0, 0, 0, 0)
    assert attitude_of(att).tolist() == [1, 0, 0, 0] and position_of(att) is None
    # ODOMETRY with body-frame velocity: yawed 90 degrees, body forward is east.
    q = [np.sqrt(0.5), 0, 0, np.sqrt(0.5)]
    odo = mav.odometry_encode(0, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, 1, 2, 3, q,
                              2.0, 0, 0, 0, 0, 0, [0.0] * 21, [0.0] * 21, 0, 0, 100)
    np.testing.assert_allclose(position_of(odo).vel, [0, 2, 0], atol=1e-6)
    np.testing.assert_allclose(attitude_of(odo), q)


def test_tlog_is_readable_by_pymavlink(tmp_path):
    path = tmp_path / "flight.tlog"
    writer, codec = TlogWriter(str(path)), Codec(1, 191)
    writer.write(codec.heartbeat(), when=1000.0)
    writer.write(codec.rate_setpoint(1, [0, 0, 0.5], 0.5), when=1000.5)
    writer.close()
    log = mavutil.mavlink_connection(str(path))
    first, second = log.recv_match(), log.recv_match()
    assert first.get_type() == "HEARTBEAT" and second.get_type() == "SET_ATTITUDE_TARGET"
    assert second._timestamp == pytest.approx(1000.5)


def test_monitor_payloads():
    assert monitor.key("sysid1", "plan") == "skylap/sysid1/plan"
    with pytest.raises(ValueError):
        monitor.key("a/b", "plan")
    data = monitor.decode(monitor.encode("status", {"x": float("nan"), "y": [1.0]}), "status")
    assert data == {"schema": monitor.SCHEMA, "kind": "status", "x": None, "y": [1.0]}
    assert monitor.Target.from_json(monitor.Target([[1, 2, -3]], 90.0).to_json()) == \
        monitor.Target([[1, 2, -3]], 90.0)
    assert monitor.Target.from_json(b'{"schema": 1, "kind": "target", "ned": [1, 2, -3]}').waypoints == [[1, 2, -3]]
    conf = json.loads(monitor.zenoh_config_json(["tcp/127.0.0.1:1"], []))
    assert conf["scouting"]["multicast"]["enabled"] is False and conf["mode"] == "peer"


PLAN = monitor.PlanMessage(12.5, 2.5, [1.0, 2.0, -3.0], 45.0, 0.4,
                           [{"duration_s": 2.5, "switch_times": [0.5, 1.5], "jerk": 20.0}] * 3,
                           {"t": [0.0, 2.5], "ned": [[0.0, 0.0, -3.0], [1.0, 2.0, -3.0]]})
GOLDEN = [
    (monitor.Target([[1.0, 2.0, -3.0]], 90.0),
     b'{"schema":1,"kind":"target","waypoints":[[1.0,2.0,-3.0]],"heading_deg":90.0}'),
    (monitor.Ack(False, "outside the geofence"),
     b'{"schema":1,"kind":"ack","accepted":false,"reason":"outside the geofence","waypoints_ned":null,'
     b'"engaging":false,"flying":false}'),
    (monitor.Status("OFFBOARD", "terminal", {"ticks": 10}, armed=True, pos_ned=[0.0, 0.0, -5.0]),
     b'{"schema":1,"kind":"status","vehicle_mode":"OFFBOARD","core_mode":"terminal","loop":{"ticks":10},'
     b'"final":false,"armed":true,"engaged":false,"session":null,"failsafe":null,"handed_back":null,'
     b'"pos_ned":[0.0,0.0,-5.0],"speed_mps":null,"estimate_age_s":null,"target_ned":null,'
     b'"waypoints_left":0,"counters":{}}'),
    (PLAN,
     b'{"schema":1,"kind":"plan","t":12.5,"duration_s":2.5,"target_ned":[1.0,2.0,-3.0],"frame_yaw_deg":45.0,'
     b'"compute_ms":0.4,"axes":[' + b",".join([b'{"duration_s":2.5,"switch_times":[0.5,1.5],"jerk":20.0}'] * 3)
     + b'],"polyline":{"t":[0.0,2.5],"ned":[[0.0,0.0,-3.0],[1.0,2.0,-3.0]]},"intercept":null}'),
    (monitor.State(3.0, "plan", [1.0, 0.0, -2.0], None, [0.1, 0.0, 0.0], 0.49),
     b'{"schema":1,"kind":"state","t":3.0,"mode":"plan","pos_ned":[1.0,0.0,-2.0],"vel_ned":null,'
     b'"rates_frd":[0.1,0.0,0.0],"thrust":0.49}'),
    (monitor.Learning(2, 0.7, 0.05, 0.1, 1, 0.6, {"re": [[0.0]], "im": [[0.0]]}),
     b'{"schema":1,"kind":"learning","iteration":2,"speed":0.7,"rms_m":0.05,"peak_m":0.1,"order":1,'
     b'"step":0.6,"coefficients":{"re":[[0.0]],"im":[[0.0]]}}'),
]


@pytest.mark.parametrize("message,golden", GOLDEN, ids=[m.KIND for m, _ in GOLDEN])
def test_payloads_match_their_golden_json_both_ways(message, golden):
    """The wire format is a contract with other programs: a change here must be deliberate."""
    assert message.to_json() == golden
    assert type(message).from_json(golden) == message
    assert monitor.MESSAGES[message.KIND] is type(message)


def test_a_payload_missing_a_field_or_with_a_bad_value_is_refused():
    with pytest.raises(monitor.PayloadError, match="needs 'loop'"):
        monitor.Status.from_json(b'{"schema":1,"kind":"status","vehicle_mode":"HOLD","core_mode":null}')
    with pytest.raises(monitor.PayloadError, match="sorted"):
        monitor.PlanMessage.from_json(GOLDEN[3][1].replace(b"[0.5,1.5]", b"[1.5,0.5]", 1))
    meets = {"role": "candidate", "t_hat_s": 0.8, "q_hat_ned": [1.0, 0.0, -2.5]}
    assert monitor.PlanMessage.from_json(replace(PLAN, intercept=meets).to_json()).intercept == meets
    for bad, match in (({**meets, "role": "guess"}, "role among"), ({**meets, "t_hat_s": None}, "t_hat_s"),
                       ({**meets, "q_hat_ned": [1.0, "x", 0.0]}, "q_hat_ned")):
        with pytest.raises(monitor.PayloadError, match=match):
            monitor.PlanMessage.from_json(replace(PLAN, intercept=bad).to_json())
    assert monitor.PlanMessage.from_json(GOLDEN[3][1].replace(b',"intercept":null', b"")) == PLAN  # an older sender
    newer = GOLDEN[1][1][:-1] + b',"priority":3}'  # a field from a newer sender is ignored
    assert monitor.Ack.from_json(newer) == GOLDEN[1][0]


@pytest.mark.parametrize("payload,message", [
    (b"not json", "not JSON"),
    (b'{"schema": 99, "kind": "target", "ned": [1,2,3]}', "schema"),
    (b'{"schema": 1, "kind": "target", "ned": [1, 2]}', "3 finite"),
    (b'{"schema": 1, "kind": "target", "ned": [1, 2, NaN]}', "finite"),
    (b'{"schema": 1, "kind": "target"}', "needs"),
    (b'{"schema": 1, "kind": "plan", "ned": [1,2,3]}', "expected kind"),
])
def test_bad_targets_are_rejected_with_the_reason(payload, message):
    with pytest.raises(monitor.PayloadError, match=message):
        monitor.Target.from_json(payload)


def test_monitor_cli_shows_what_a_vehicle_publishes(skylap):
    """``skylap monitor`` against a real zenoh peer that publishes plan and status messages."""
    import threading
    import time

    import zenoh

    from service.harness import free_tcp_port

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    session = zenoh.open(zenoh.Config.from_json5(monitor.zenoh_config_json([endpoint], [])))
    plan_pub = session.declare_publisher(monitor.key("sysid7", "plan"))
    status_pub = session.declare_publisher(monitor.key("sysid7", "status"))
    stop = threading.Event()

    def publish():
        while not stop.is_set():
            plan_pub.put(PLAN.to_json())
            status_pub.put(monitor.Status("OFFBOARD", "plan", {"compute_p99_ms": 1.25}, armed=True,
                                          pos_ned=[1.0, 2.0, -3.5], speed_mps=0.5).to_json())
            time.sleep(0.1)

    thread = threading.Thread(target=publish, daemon=True)
    thread.start()
    try:
        out = skylap("monitor", "--vehicle", "sysid7", "--zenoh-connect", endpoint, "--duration", "3",
                     timeout=30)
    finally:
        stop.set()
        thread.join()
        session.close()
    assert out.returncode == 0, out.stderr
    last = out.stdout.strip().splitlines()[-1]
    assert "last plan 2.50 s to [1.0, 2.0, -3.0]" in last and "OFFBOARD plan armed" in last
    assert "alt 3.50 m" in last and "0.50 m/s" in last
    assert int(last.split("plans")[1].split()[0]) >= 10
