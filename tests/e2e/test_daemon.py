"""End to end: the real daemon against the real SITL (a separate process) over UDP, zenoh on loopback."""

import asyncio
import csv
import json
import logging
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from protocol import monitor
from protocol.autopilots import ARDUPILOT, PX4
from service.daemon import Service, ServiceConfig
from service.fly import FlySettings, fly_waypoints
from service.harness import free_tcp_port

pytestmark = pytest.mark.realtime


def _service(sitl, tmp_path, **overrides) -> Service:
    config = ServiceConfig(connect=sitl.connect, log_dir=str(tmp_path / "logs"),
                           zenoh_listen=(f"tcp/127.0.0.1:{free_tcp_port()}",), **overrides)
    return Service(config)


def _subscriber(endpoint, topic, sink):
    import zenoh

    session = zenoh.open(zenoh.Config.from_json5(monitor.zenoh_config_json([], [endpoint])))
    sub = session.declare_subscriber(monitor.key("sysid1", topic),
                                     lambda s: sink.append((time.monotonic(), bytes(s.payload.to_bytes()))))
    return session, sub


@pytest.mark.long(14)
async def test_goto_from_hover_arrives_holds_and_publishes_plans(any_autopilot_sitl, tmp_path):
    """The same goto on both autopilots, each known from its heartbeat. ArduPilot is refused
    until a ground station sets GUID_OPTIONS bit 3 (its default reads the thrust as a climb
    rate), then flown in GUIDED_NOGPS and handed back in LOITER."""
    sitl = any_autopilot_sitl
    service = _service(sitl, tmp_path)
    await service.start()
    plans: list = []
    session = None
    try:
        await service.wait_vehicle()
        autopilot = service.autopilot
        if autopilot is ARDUPILOT:
            with pytest.raises(RuntimeError, match=r"GUID_OPTIONS = 0: without bit 3 \(8\)"):
                await service.engage()
            assert not service.vehicle_armed and service.vehicle.mode == "STABILIZE"
            sitl.gcs.mav.param_set_send(1, 1, b"GUID_OPTIONS", 8, mavlink.MAV_PARAM_TYPE_INT32)
        session, _ = await asyncio.to_thread(_subscriber, service.config.zenoh_listen[0], "plan", plans)
        takeoff = await fly_waypoints(service, [(0, 0, -5)], FlySettings(hold=1.0, land=False))
        assert takeoff["reached"]
        await asyncio.sleep(1.0)
        plans.clear()
        summary = await fly_waypoints(service, [(10, 0, -8)], FlySettings(hold=5.0, land=False))
        flying_mode = service.vehicle.mode
    finally:
        await service.stop()
        if session is not None:
            session.close()
    assert autopilot.name == sitl.autopilot
    assert flying_mode == autopilot.offboard_mode
    assert await asyncio.to_thread(sitl.wait_mode, autopilot.hold_mode, 3)
    assert summary["reached"], summary
    assert summary["final_pos_error_m"] < 0.1 and summary["final_speed_mps"] < 0.1
    assert summary["flight_time_s"] <= 1.25 * summary["first_plan_duration_s"], summary
    assert summary["hold"]["rms_speed_mps"] < 0.05 and summary["hold"]["rms_rates_radps"] < 1.5
    assert service.autopilot_params[autopilot.loss_timeout_param] == {"px4": 1.0, "ardupilot": 3.0}[autopilot.name]
    # An independent zenoh subscriber saw valid plans at >= 10 Hz while the service planned.
    stamps = [t for t, _ in plans]
    messages = [monitor.PlanMessage.from_json(p) for _, p in plans]  # each checked
    planning = [t for t, m in zip(stamps, messages) if m.target_ned == [10.0, 0.0, -8.0]]
    assert len(planning) >= 10
    span = summary["flight_time_s"]
    assert len(planning) / span >= 10.0, (len(planning), span)
    # Logs: a tlog pymavlink reads, and the numeric log.
    tlog, numeric = service.log_paths
    reader = mavutil.mavlink_connection(tlog)
    kinds = {reader.recv_match().get_type() for _ in range(200)}
    assert {"SET_ATTITUDE_TARGET", "HEARTBEAT"} <= kinds
    with open(numeric) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) > 500 and {r["mode"] for r in rows} >= {"plan", "terminal"}


async def test_target_from_zenoh_switched_mid_flight_is_reached(sitl, tmp_path):
    import zenoh

    service = _service(sitl, tmp_path)
    await service.start()
    try:
        await service.wait_vehicle()
        await fly_waypoints(service, [(0, 0, -4)], FlySettings(hold=0.5, land=False))
        # zenoh calls block: keep them off the daemon's event loop, as the daemon does.
        session = await asyncio.to_thread(zenoh.open, zenoh.Config.from_json5(
            monitor.zenoh_config_json([], [service.config.zenoh_listen[0]])))
        publisher = await asyncio.to_thread(session.declare_publisher, monitor.key("sysid1", "target"))
        await asyncio.sleep(0.5)
        publisher.put(monitor.Target([[6, 0, -4]]).to_json())
        first, second = np.array([6.0, 0, -4]), np.array([6.0, 6.0, -4])
        switched_at = None
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            await asyncio.sleep(0.01)
            pos = -np.array([-1, 1, 1]) * service.estimate().pos  # z-up -> NED
            if switched_at is None and np.linalg.norm(pos - first) < 1.0:
                switched_at = pos
                publisher.put(monitor.Target([second.tolist()]).to_json())
            if switched_at is not None and np.linalg.norm(pos - second) < 0.1 \
                    and np.linalg.norm(service.estimate().vel) < 0.1:
                break
        publisher.put(b"{not a target")  # rejected and logged, flight unaffected
        await asyncio.sleep(0.3)
        await asyncio.to_thread(session.close)
        final = -np.array([-1, 1, 1]) * service.estimate().pos
    finally:
        await service.stop()
    assert switched_at is not None
    assert np.linalg.norm(final - second) < 0.1
    assert service.counters.get("targets_rejected") == 1


@pytest.mark.parametrize("fault", [mavlink.FAILURE_TYPE_OFF, mavlink.FAILURE_TYPE_GARBAGE])
async def test_lost_or_nan_estimates_hand_the_vehicle_back_in_hold(sitl, tmp_path, fault):
    service = _service(sitl, tmp_path, zenoh=False)
    await service.start()
    try:
        await service.wait_vehicle()
        await fly_waypoints(service, [(0, 0, -3)], FlySettings(hold=0.5, land=False))
        assert service.engaged
        sitl.command(mavlink.MAV_CMD_INJECT_FAILURE, mavlink.FAILURE_UNIT_SENSOR_GPS, fault)
        deadline = time.monotonic() + 5
        while service.handed_back is None and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        held = await asyncio.to_thread(sitl.wait_mode, "HOLD", 3)
    finally:
        await service.stop()
    assert service.handed_back is not None and "stale" in service.handed_back
    assert held
    if fault == mavlink.FAILURE_TYPE_GARBAGE:
        assert service.counters["estimates_rejected_nonfinite"] > 0


def _send_from_elsewhere(port: int, datagrams, pause: float = 0.0) -> int:
    """Send each datagram to the daemon from another address; how many sends reported the
    kernel's refusal (ICMP port unreachable for an earlier datagram, rate-limited by the kernel)."""
    refused = 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect(("127.0.0.1", port))
        for raw in datagrams:
            try:
                s.send(raw)
            except ConnectionRefusedError:
                refused += 1
            time.sleep(pause or 0.001)
    return refused


def _serve(sitl, tmp_path, zport):
    return subprocess.Popen(
        [sys.executable, "-m", "service.cli", "serve", "--connect", sitl.connect, "--mission", "0,0,-3",
         "--log-dir", str(tmp_path / "logs"), "--zenoh-listen", f"tcp/127.0.0.1:{zport}"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_stopping_the_daemon_hands_back(sitl, tmp_path, sig):
    """SIGTERM: the daemon asks for HOLD itself. SIGKILL: the SITL's offboard-loss rule does.
    (Modes are read from the 1 Hz heartbeat, so only the SIGKILL case can be timed.)"""
    proc = _serve(sitl, tmp_path, free_tcp_port())
    try:
        assert sitl.wait_mode("OFFBOARD", 25), "the daemon never took OFFBOARD"
        time.sleep(1.0)
        killed = time.monotonic()
        proc.send_signal(sig)
        assert sitl.wait_mode("HOLD", 5)
        elapsed = time.monotonic() - killed
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    output = proc.stdout.read()
    if sig == signal.SIGTERM:
        # The daemon's own request switched it (the vehicle ACKed HOLD), not the loss rule.
        assert proc.returncode == 0 and "HOLD: ACCEPTED" in output and "loop:" in output
    else:
        assert elapsed >= 0.9  # only the loss rule (COM_OF_LOSS_T = 1 s) switched it


@pytest.mark.long(56)
def test_fly_lap_over_udp_with_the_daemon_learns(sitl, tmp_path, skylap):
    """The real daemon flies laps against the SITL process; learning messages arrive on zenoh,
    and every update, made and saved on the learning worker, is in the store."""
    zport = free_tcp_port()
    store = tmp_path / "learning.json"
    messages: list = []
    session, _ = _subscriber(f"tcp/127.0.0.1:{zport}", "learning", messages)
    try:
        out = skylap("fly", "lap", "circle", "--laps", "5", "--speed", "0.7", "--order", "4",
                     "--measure-laps", "1", "--connect", sitl.connect, "--json", "--store", str(store), "--no-land",
                     "--log-dir", str(tmp_path / "logs"), "--zenoh-listen", f"tcp/127.0.0.1:{zport}",
                     timeout=180)
    finally:
        session.close()
    assert out.returncode == 0, out.stderr[-3000:]
    rms = [lap["rms_m"] for lap in json.loads(out.stdout.strip().splitlines()[-1])["laps"]]
    assert len(rms) == 5
    # Falling: each of the first two updates cuts it, and it ends over 20x below the first lap
    # (later laps sit at the noise floor, about 2 cm, where they scatter).
    assert rms[1] < 0.2 * rms[0] and rms[2] < rms[1] and max(rms[2:]) < 0.05 * rms[0], rms
    assert np.polyfit(np.arange(5), np.log(rms), 1)[0] < 0, rms
    received = [monitor.Learning.from_json(p) for _, p in messages]
    assert [m.iteration for m in received] == list(range(5))
    np.testing.assert_allclose([m.rms_m for m in received], rms)
    from service.laps import LearningSetup, learning_key
    from service.learning.store import LearningStore

    saved = LearningStore(str(store)).get(learning_key(LearningSetup("circle", 0.7, 4, step="schedule")))
    assert saved["speeds"]["0.7000"]["iteration"] == 5


async def test_daemon_ignores_every_other_sender_once_bound(sitl, tmp_path):
    """Garbage, NaN or degenerate estimates and heartbeats of other systems, all from another
    address: refused by the kernel (the daemon's socket is connected to the autopilot once
    bound), never seen by the daemon, and the estimate and the binding untouched."""
    service = _service(sitl, tmp_path, zenoh=False)
    await service.start()
    try:
        await service.wait_vehicle()
        port = int(sitl.connect.rsplit(":", 1)[1])
        spoof = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        other = mavlink.MAVLink(None, srcSystem=42, srcComponent=1)
        nan = float("nan")
        datagrams = [b"\xfe\x09garbage", bytes(range(256)),
                     spoof.odometry_encode(0, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
                                           nan, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, [nan] * 21,
                                           [nan] * 21, 0, 0, 100).pack(spoof),
                     spoof.odometry_encode(0, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
                                           0, 0, 0, [0, 0, 0, 0], 0, 0, 0, 0, 0, 0, [nan] * 21,
                                           [nan] * 21, 0, 0, 100).pack(spoof),
                     other.heartbeat_encode(2, 12, 0, 0, 0).pack(other)]
        refused = await asyncio.to_thread(_send_from_elsewhere, port, datagrams * 5)
        await asyncio.sleep(0.5)
        est = service.estimate()
        alive = all(not task.done() for task in service._tasks)
    finally:
        await service.stop()
    assert alive and est is not None and est.finite
    assert refused >= 1 and "other_addresses" not in service.counters
    assert "estimates_rejected_nonfinite" not in service.counters
    assert service.target_system == 1


async def test_spoofed_estimates_and_heartbeats_do_not_move_the_vehicle(sitl, tmp_path):
    """Issue 18's attacks from another address while the vehicle holds: ODOMETRY with the
    vehicle's own ids 3 m off the truth, and heartbeats saying HOLD. The daemon keeps flying and
    the vehicle stays within 0.1 m of its target."""
    service = _service(sitl, tmp_path, zenoh=False)
    await service.start()
    goal = np.array([0.0, 0.0, -3.0])
    try:
        await service.wait_vehicle()
        await fly_waypoints(service, [goal], FlySettings(hold=1.0, land=False))
        port = int(sitl.connect.rsplit(":", 1)[1])
        spoof = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        nan = float("nan")
        worst = 0.0
        refused = 0
        for k in range(100):  # 2 s at 50 Hz
            lie = spoof.odometry_encode(k * 20000, mavlink.MAV_FRAME_LOCAL_NED,
                                        mavlink.MAV_FRAME_BODY_FRD, 3.0, 0, -3.0, [1, 0, 0, 0],
                                        0, 0, 0, 0, 0, 0, [nan] * 21, [nan] * 21, 0, 0, 100)
            hold = spoof.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                          mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                                          | mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
                                          PX4.custom_mode("HOLD"), 4)
            refused += await asyncio.to_thread(_send_from_elsewhere, port,
                                               [lie.pack(spoof), hold.pack(spoof)], 0.01)
            truth = -np.array([-1, 1, 1]) * service.estimate().pos  # z-up -> NED
            worst = max(worst, float(np.linalg.norm(truth - goal)))
        engaged = service.engaged
    finally:
        await service.stop()
    assert engaged and service.handed_back is not None and "stopping" in service.handed_back
    assert worst < 0.1, worst
    assert refused >= 1 and "other_addresses" not in service.counters


async def test_zenoh_targets_are_fenced_acknowledged_and_never_launch_an_idle_vehicle(sitl, tmp_path):
    """Issue 18: a target from anyone on the fabric armed and launched an idle daemon, one below
    the ground was flown into it, and [1e308, 0, -5] ended a flight. Now: each is answered on
    ``ack``; the idle vehicle stays on the ground."""

    service = _service(sitl, tmp_path)
    await service.start()
    acks: list = []
    try:
        await service.wait_vehicle()
        endpoint = service.config.zenoh_listen[0]
        session, _ = await asyncio.to_thread(_subscriber, endpoint, "ack", acks)
        publisher = await asyncio.to_thread(session.declare_publisher, monitor.key("sysid1", "target"))
        await asyncio.sleep(0.5)
        for target in ([5, 0, -3], [5, 0, 2], [1e308, 0, -5], [500, 0, -5]):
            publisher.put(monitor.Target([target]).to_json())
            await asyncio.sleep(0.3)
        await asyncio.sleep(1.5)
        streaming = service.session.streaming
        await asyncio.to_thread(session.close)
    finally:
        await service.stop()
    answers = [monitor.Ack.from_json(p) for _, p in acks]
    assert len(answers) == 4
    assert answers[0].accepted and not answers[0].engaging  # auto_arm is off by default
    for answer in answers[1:]:
        assert not answer.accepted and "outside the geofence" in answer.reason
    assert not streaming and not service.vehicle_armed
    assert service.counters["targets_rejected"] == 3


def _fake_autopilot(port: int, stop, system: int = 99) -> None:
    """Heartbeats of a PX4 autopilot, system ``system``, from another address, at 50 Hz; it never
    answers anything."""
    fake = mavlink.MAVLink(None, srcSystem=system, srcComponent=1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        while not stop.is_set():
            s.sendto(fake.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0,
                                           0, mavlink.MAV_STATE_STANDBY).pack(fake), ("127.0.0.1", port))
            time.sleep(0.02)


async def test_discovery_binds_the_autopilot_that_answers_not_the_first_that_speaks(sitl, tmp_path):
    """Issue 18: fake heartbeats sent before and among the real ones once won the discovery
    ("autopilot found: system 99"). Only the real autopilot answers the handshake."""
    import threading

    stop = threading.Event()
    port = int(sitl.connect.rsplit(":", 1)[1])
    faker = threading.Thread(target=_fake_autopilot, args=(port, stop), daemon=True)
    faker.start()
    service = _service(sitl, tmp_path, zenoh=False)
    try:
        await asyncio.sleep(0.3)  # the fake speaks first
        await service.start()
        await service.wait_vehicle()
        bound = service.target_system
    finally:
        stop.set()
        await service.stop()
    assert bound == 1


async def test_an_autopilot_at_another_address_than_the_configured_one_is_not_bound(sitl, tmp_path):
    service = _service(sitl, tmp_path, zenoh=False, autopilot_address="127.0.0.1:1")
    await service.start()
    try:
        await asyncio.sleep(2.5)  # two or three of the SITL's 1 Hz heartbeats
        bound = service.target_system
    finally:
        await service.stop()
    assert bound is None and service.counters["unexpected_autopilot_address"] >= 2


async def _read_autopilot_params(process, tmp_path, caplog, level, **options):
    """A service against ``process`` that reads the autopilot's parameters, logging at ``level``
    into ``caplog``, then stops; the service, for what it chose."""
    service = _service(process, tmp_path, **options)
    await service.start()
    try:
        await service.wait_vehicle()
        with caplog.at_level(level, logger="skylap.daemon"):
            await service.read_autopilot_params()
    finally:
        await service.stop()
    return service


async def test_a_thrust_at_full_the_autopilots_hover_thrust_disagrees_with_is_warned(tmp_path, caplog):
    """The SITL hovers at MPC_THR_HOVER = g / 24.5 (the heavy airframe's thrust); a daemon left
    at the default thrust_at_full 20 would send every thrust 22 % high."""
    from service.harness import running_sitl

    with running_sitl(airframe="heavy") as process:
        await _read_autopilot_params(process, tmp_path, caplog, logging.WARNING)
    warned = [r.getMessage() for r in caplog.records if "MPC_THR_HOVER" in r.getMessage()]
    assert warned and "thrust_at_full = 24.53" in warned[0], warned


@pytest.mark.parametrize("airmode, auto, planned", [(2, True, "split"), (0, False, "split"), (1, True, "split")])
async def test_jerk_bound_auto_keeps_the_configured_mode_beside_a_mixer_that_raises_the_thrust(
        tmp_path, caplog, airmode, auto, planned):
    """``[planner] jerk_bound = "auto"`` reads MC_AIRMODE: under 1 and 2 the mixer raises the
    thrust in a braking at the least thrust, so the core keeps ``split``; and a mode the service
    file names (``auto`` off) is never replaced."""
    from service.harness import running_sitl

    with running_sitl(plant={"airmode": airmode}) as process:
        service = await _read_autopilot_params(process, tmp_path, caplog, logging.INFO, jerk_bound_auto=auto)
    assert service.core.config.planner.jerk_bound.value == planned
    assert service.core.generator.settings.jerk_bound.value == planned
    said = [r.getMessage() for r in caplog.records if "jerk_bound auto" in r.getMessage()]
    assert said == ([f"jerk_bound auto: MC_AIRMODE = {airmode}, planning with split"] if auto else []), said


@pytest.mark.long(14)
async def test_jerk_bound_auto_flies_verified_beside_px4s_default_mixer(tmp_path, caplog):
    """Beside MC_AIRMODE 0 (PX4's default and the SITL's: the mixer never raises the thrust) the
    daemon plans with ``verified``, the fastest proven mode, and flies the goto test's move as
    well: the defaults on both sides."""
    from service.harness import running_sitl

    with running_sitl() as process:
        service = _service(process, tmp_path, jerk_bound_auto=True)
        await service.start()
        try:
            with caplog.at_level(logging.INFO, logger="skylap.daemon"):
                takeoff = await fly_waypoints(service, [(0, 0, -5)], FlySettings(hold=1.0, land=False))
            assert takeoff["reached"]
            summary = await fly_waypoints(service, [(10, 0, -8)], FlySettings(hold=5.0, land=False))
            flown = service.core.generator.settings.jerk_bound.value
        finally:
            await service.stop()
    assert any(r.getMessage() == "jerk_bound auto: MC_AIRMODE = 0, planning with verified" for r in caplog.records)
    assert flown == "verified"
    assert summary["reached"], summary
    assert summary["final_pos_error_m"] < 0.1 and summary["final_speed_mps"] < 0.1
    assert summary["flight_time_s"] <= 1.25 * summary["first_plan_duration_s"], summary
    assert summary["hold"]["rms_speed_mps"] < 0.05 and summary["hold"]["rms_rates_radps"] < 1.5


async def test_a_vehicle_announcing_another_autopilot_than_configured_is_not_flown(tmp_path):
    from service.harness import running_sitl

    with running_sitl(vehicle={"autopilot": "ardupilot", "guid_options": 8}) as process:
        service = _service(process, tmp_path, autopilot="px4")
        await service.start()
        try:
            await service.wait_vehicle()
            with pytest.raises(RuntimeError, match="announces ArduPilot, but autopilot is set to px4"):
                await service.engage()
            mode, armed = service.vehicle.mode, service.vehicle_armed
        finally:
            await service.stop()
    assert service.autopilot is None and mode == "STABILIZE" and not armed


@pytest.mark.long(12)
def test_fly_goto_cli_json_summary_and_its_logs_cover_the_landing(sitl, tmp_path, skylap):
    """``fly goto --json``'s summary; it says where its logs went; the CSV has the wall clock
    the tlog has, the target, the autopilot's mode and the attitude, and goes on after the
    hand-back (the landing); ``skylap log summary`` and ``plot`` read them."""
    logs = tmp_path / "logs"
    out = skylap("fly", "goto", "0,0,-2", "1,-1,-2", "--connect", sitl.connect, "--json", "--hold", "1",
                 "--log-dir", str(logs), "--no-zenoh", timeout=90)
    assert out.returncode == 0, out.stderr[-2000:]
    flown = json.loads(out.stdout.strip().splitlines()[-1])
    assert flown["reached"] and flown["final_pos_error_m"] < 0.1
    assert set(flown["loop"]) == {"rate_hz", "period_jitter_p99_ms", "latency_p99_ms",
                                  "compute_p99_ms", "ticks", "missed_deadlines"}
    assert flown["loop"]["ticks"] > 100 and flown["first_plan_duration_s"] > 0
    # the last leg, 1 m north-east at 2 m, has its own first plan, made after the switch to it
    leg = flown["last_leg"]
    assert 0 < leg["flight_time_s"] < flown["flight_time_s"] and 0 < leg["first_plan_duration_s"]
    assert "the last leg" in out.stderr
    assert f"logs: {logs}" in out.stderr
    csv_file, tlog = next(logs.glob("skylap-*.csv")), next(logs.glob("skylap-*.tlog"))
    summary = json.loads(skylap("log", "summary", str(csv_file), "--json").stdout)
    modes = {s["label"] for s in summary["modes"]}
    vehicle_modes = [s["label"] for s in summary["vehicle_modes"]]
    assert {"plan", "terminal", "idle"} <= modes
    assert "OFFBOARD" in vehicle_modes and vehicle_modes.index("LAND") > vehicle_modes.index("OFFBOARD")
    assert summary["modes"][-1]["label"] == "idle"  # rows after the hand-back: the landing
    assert summary["flight"]["final_ned"][2] > -0.3  # down on the ground
    assert summary["loop"]["ticks"] > 100 and summary["failsafe"]["episodes"] == 0
    with open(csv_file) as fh:
        rows = [r for r in csv.DictReader(fh) if r["mode"] == "terminal"]
    assert rows[-1]["target_n"] == "1.0000" and rows[-1]["roll"] != ""
    telemetry = json.loads(skylap("log", "summary", str(tlog), "--json").stdout)
    assert abs(float(rows[0]["unix_time"]) - time.time()) < 120
    assert telemetry["messages"]["SET_ATTITUDE_TARGET"] > 100
    assert any("OFFBOARD" in m["mode"] for m in telemetry["autopilot_modes"])
    plot = skylap("log", "plot", str(csv_file), "--out", str(tmp_path / "flight.png"))
    assert plot.returncode == 0 and (tmp_path / "flight.png").stat().st_size > 10_000
    bad = skylap("log", "summary", str(tmp_path / "flight.png"))
    assert bad.returncode == 2 and "not a skylap flight log" in bad.stderr


def test_two_vehicles_fly_through_one_hub_and_the_monitor_shows_both(skylap):
    """Issue 15's fleet in small: two SITLs, two daemons, one ``skylap hub``; ``skylap monitor
    --vehicle all`` through the hub lists both, flying. (bench/fleet.py runs larger fleets.)"""
    import contextlib

    from service.harness import running_sitl, serving

    hub_endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    hub = subprocess.Popen([sys.executable, "-m", "service.cli", "hub", "--listen", hub_endpoint,
                            "--report-every", "1"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        with contextlib.ExitStack() as stack:
            sitls = [stack.enter_context(running_sitl(vehicle={"instance": i})) for i in range(2)]
            for i, sitl in enumerate(sitls):
                stack.enter_context(serving(sitl, (2.0 * i, 0.0, -2.0), zenoh_hub=hub_endpoint))
            deadline = time.monotonic() + 40
            lines: list[str] = []
            while time.monotonic() < deadline:
                shown = skylap("monitor", "--vehicle", "all", "--zenoh-hub", hub_endpoint, "--duration", "2",
                               timeout=30).stdout.splitlines()
                lines = [line for line in shown if "OFFBOARD" in line]
                if {"sysid1", "sysid2"} <= {line.split()[0] for line in lines}:
                    break
    finally:
        hub.terminate()
        out, _ = hub.communicate(timeout=10)
    assert {"sysid1", "sysid2"} <= {line.split()[0] for line in lines}, lines
    assert "2 vehicle(s) live" in out
