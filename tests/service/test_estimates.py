"""Estimate assembly from MAVLink messages, and the bounded bookkeeping around it."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from protocol.frames import ned_to_zup
from service.counters import Counters
from service.estimates import EstimateAssembler
from service.loop import LoopStats, Ring

MAV = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
NAN21 = [math.nan] * 21


def odometry(pos, q=(1, 0, 0, 0), vel_body=(0, 0, 0)):
    return MAV.odometry_encode(0, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, *pos, list(q),
                               *vel_body, 0, 0, 0, NAN21, NAN21, 0, 0, 100)


def test_position_and_attitude_messages_make_one_estimate_stamped_by_the_older():
    a = EstimateAssembler()
    assert a.update(MAV.local_position_ned_encode(0, 1, 2, -3, 0.5, 0, 0), 10.0) is None
    assert a.estimate() is None  # no attitude yet
    a.update(MAV.attitude_quaternion_encode(0, 1, 0, 0, 0, 0, 0, 0), 10.02)
    est = a.estimate()
    assert est.time == 10.0
    np.testing.assert_allclose(est.pos, ned_to_zup([1, 2, -3]))
    np.testing.assert_allclose(est.vel, ned_to_zup([0.5, 0, 0]))


def test_odometry_is_preferred_while_it_streams():
    a = EstimateAssembler()
    a.update(odometry((1, 0, -2)), 1.0)
    a.update(MAV.local_position_ned_encode(0, 9, 9, -9, 0, 0, 0), 1.1)  # ignored
    np.testing.assert_allclose(a.estimate().pos, ned_to_zup([1, 0, -2]))
    a.update(MAV.local_position_ned_encode(0, 9, 9, -9, 0, 0, 0), 1.6)  # ODOMETRY stopped
    np.testing.assert_allclose(a.estimate().pos, ned_to_zup([9, 9, -9]))


def test_odometry_body_velocity_is_rotated_into_ned():
    a = EstimateAssembler()
    yaw90 = (math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4))  # nose east
    a.update(odometry((0, 0, -1), yaw90, vel_body=(2.0, 0, 0)), 0.0)
    np.testing.assert_allclose(a.estimate().vel, ned_to_zup([0, 2.0, 0]), atol=1e-6)


@pytest.mark.parametrize("message,word", [
    (odometry((math.nan, 0, 0)), "position"),
    (odometry((0, 0, 0), q=(0, 0, 0, 0)), "position"),  # the body velocity cannot be rotated
    (MAV.attitude_quaternion_encode(0, 0, 0, 0, 0, 0, 0, 0), "degenerate attitude"),
])
def test_bad_estimates_are_rejected_and_the_good_one_kept(message, word):
    a = EstimateAssembler()
    a.update(odometry((1, 2, -3)), 0.0)
    reason = a.update(message, 0.6)
    assert word in reason
    np.testing.assert_allclose(a.estimate().pos, ned_to_zup([1, 2, -3]))


def test_counters_are_per_category():
    counters = Counters()
    for k in range(1000):
        counters.count("other_addresses", f"datagram from port {k}")
    assert counters == {"other_addresses": 1000}


def test_loop_statistics_keep_a_fixed_window():
    stats = LoopStats(100.0, capacity=500)
    for k in range(10_000):
        stats.computes.append(0.001 if k < 9_500 else 0.002)
    assert len(stats.computes.values()) == 500
    assert stats.summary()["compute_p50_ms"] == pytest.approx(2.0)  # only the last 500
    ring = Ring(3)
    for v in (1.0, 2.0, 3.0, 4.0):
        ring.append(v)
    assert sorted(ring.values()) == [2.0, 3.0, 4.0]
