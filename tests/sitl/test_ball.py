"""The thrown ball (issue 13): its flight, the throws, the tracker's sightings and the ground truth."""

import asyncio
import math
import threading
import time

import numpy as np
import pytest
from pymavlink import mavutil

from protocol.frames import GRAVITY
from protocol.mavlink import ball_of
from service.harness import loopback_ports
from sitl.ball import Ball, BallConfig
from sitl.endpoint import VehicleEndpoint
from sitl.vehicle import VehicleConfig


def fly(config: BallConfig, seconds: float, vehicle_pos=(0.0, 0.0, -3.0)):
    ball, sightings = Ball(config), []
    for k in range(round(seconds / Ball.STEP)):
        now = k * Ball.STEP
        ball.step(now, Ball.STEP, np.array(vehicle_pos))
        seen = ball.measurement(now + Ball.STEP)
        if seen is not None:
            sightings.append((now + Ball.STEP, *seen))
    return ball, sightings


def test_without_drag_the_flight_is_the_parabola_and_it_stops_on_the_ground():
    config = BallConfig(throws=1, first_throw=0.0, drag=0.0, noise=0.0)
    ball, _ = fly(config, 0.5)
    throw = ball.throws[0]
    launched = Ball(config)._launch(0.0)  # the same seed: the same throw
    t = 0.5  # released at the first step, and stepped from it on
    expected = launched.pos + launched.vel * t + 0.5 * np.array([0, 0, GRAVITY]) * t ** 2
    np.testing.assert_allclose(throw.pos, expected, atol=1e-9)
    ball, _ = fly(config, 5.0)
    assert not ball.throws[0].flying and ball.throws[0].pos[2] == 0.0


def test_drag_slows_a_fall_to_its_terminal_speed():
    config = BallConfig(throws=1, first_throw=0.0, speed=1e-9, speed_std=0, drag=0.12, noise=0.0,
                        launcher_ned=(0.0, 0.0, -500.0))
    ball, _ = fly(config, 8.0)
    assert np.linalg.norm(ball.throws[0].vel) == pytest.approx(math.sqrt(GRAVITY / 0.12), rel=1e-3)


def test_throws_are_seeded_timed_and_record_their_closest_approach():
    config = BallConfig(throws=2, first_throw=0.5, interval=3.0, seed=4)
    ball, sightings = fly(config, 6.0, vehicle_pos=(3.0, 0.0, -3.0))
    again, _ = fly(config, 6.0, vehicle_pos=(3.0, 0.0, -3.0))
    assert [t.start for t in ball.throws] == pytest.approx([0.5, 3.5], abs=2e-3)
    for a, b in zip(ball.throws, again.throws):
        np.testing.assert_array_equal(a.pos, b.pos)  # where each landed
    assert np.linalg.norm(ball.throws[0].pos - ball.throws[1].pos) > 0.1  # a random velocity each
    first = ball.throws[0]
    assert 0.5 < first.closest_time < 3.5 and first.closest_m < 3.0
    # The tracker: 200 Hz while a ball flies, a few mm of noise.
    times = np.array([s[0] for s in sightings if s[1] == 1])
    assert np.median(np.diff(times)) == pytest.approx(1 / 200, rel=0.01)
    assert {s[1] for s in sightings} == {1, 2}


def test_config_rejects_nonsense():
    for bad in ({"throws": -1}, {"interval": 0}, {"drag": -0.1}, {"launcher_ned": (0, 0, 1)},
                {"speed": math.nan}):
        with pytest.raises(ValueError):
            BallConfig(**bad)


def test_the_sitl_publishes_sightings_over_udp_as_documented():
    ports = loopback_ports()
    endpoint = VehicleEndpoint(VehicleConfig(**ports, ball=BallConfig(throws=1, first_throw=0.2)))
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_until_complete, args=(endpoint.run(),), daemon=True)
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ports['offboard_remote_port']}")
    thread.start()
    sightings = []
    try:
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and len(sightings) <= 200:
            msg = client.recv_match(type="DEBUG_VECT", blocking=True, timeout=0.5)
            if msg is not None and (seen := ball_of(msg)) is not None:
                sightings.append(seen)
    finally:
        loop.call_soon_threadsafe(endpoint.stop)
        thread.join(timeout=5)
        client.close()
    assert len(sightings) > 200 and {s.throw for s in sightings} == {1}
    truth = endpoint.vehicle.ball.throws[0]
    assert sightings[0].time >= 0.2 and np.linalg.norm(sightings[0].pos - (5.0, 0.0, -1.5)) < 0.1
    assert truth.closest_m < math.inf
