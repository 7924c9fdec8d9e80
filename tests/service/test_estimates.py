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
    a.update(MAV.local_position_ned_encode(0, 2, 1, -3, 0, 0, 0), 1.1)  # ignored
    np.testing.assert_allclose(a.estimate().pos, ned_to_zup([1, 0, -2]))
    a.update(MAV.local_position_ned_encode(0, 2, 1, -3, 0, 0, 0), 1.6)  # ODOMETRY stopped
    np.testing.assert_allclose(a.estimate().pos, ned_to_zup([2, 1, -3]))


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
    rejection = a.update(message, 0.6)
    assert rejection.category == "estimates_rejected_nonfinite" and word in rejection.reason
    np.testing.assert_allclose(a.estimate().pos, ned_to_zup([1, 2, -3]))


def test_a_spoofed_estimate_off_the_truth_is_rejected_and_the_truth_flown_on():
    """Issue 18: ODOMETRY 3 m off the truth, interleaved with the true stream of a vehicle at
    8 m/s, is rejected every time; the true one passes the gate."""
    a = EstimateAssembler()
    rejected = 0
    for k in range(100):
        t = 0.01 * k
        truth = (8.0 * t, 0.0, -5.0)
        assert a.update(odometry(truth, vel_body=(8.0, 0, 0)), t) is None
        if k % 2:
            rejection = a.update(odometry((truth[0] + 3.0, 0.0, -5.0), vel_body=(8.0, 0, 0)), t + 0.005)
            assert rejection.category == "estimates_rejected_jump" and "position jumped" in rejection.reason
            rejected += 1
        np.testing.assert_allclose(a.estimate().pos, ned_to_zup(truth))
    assert rejected == 50


@pytest.mark.parametrize("message,word", [
    (odometry((0, 0, -5), vel_body=(15.0, 0, 0)), "velocity jumped"),
    (odometry((0, 0, -5), q=(0, 1, 0, 0)), "attitude turned"),  # upside down in 20 ms
    (MAV.attitude_quaternion_encode(0, 0, 1, 0, 0, 0, 0, 0), "attitude turned"),
])
def test_physically_impossible_changes_are_rejected(message, word):
    a = EstimateAssembler()
    a.update(MAV.local_position_ned_encode(0, 0, 0, -5, 0, 0, 0), 0.6)
    a.update(MAV.attitude_quaternion_encode(0, 1, 0, 0, 0, 0, 0, 0), 0.6)
    rejection = a.update(message, 0.62)
    assert rejection is not None and word in rejection.reason, rejection


def test_after_a_true_jump_the_gate_reopens_once_nothing_passed_it_for_a_while():
    a = EstimateAssembler()
    a.update(odometry((0, 0, -5)), 0.0)
    assert a.update(odometry((0, 50, -5)), 0.02) is not None  # an estimator reset, 50 m east
    assert a.update(odometry((0, 50, -5)), 0.99) is not None
    assert a.update(odometry((0, 50, -5)), 1.01) is None  # nothing accepted for 1 s
    np.testing.assert_allclose(a.estimate().pos, ned_to_zup([0, 50, -5]))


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


def test_the_daemons_loop_waits_with_sub_millisecond_timeouts(monkeypatch):
    """asyncio's default selector (epoll) rounds every timeout up to a whole millisecond; the
    loop the daemon and the SITL run on hands select(2) the timeout itself."""
    import asyncio
    import selectors

    from service import loop

    timeouts = []
    select = selectors.SelectSelector.select

    def recording(self, timeout=None):
        timeouts.append(timeout)
        return select(self, timeout)

    monkeypatch.setattr(selectors.SelectSelector, "select", recording)
    loop.run(asyncio.sleep(0.0004))
    assert any(t is not None and 0 < t < 0.0004 for t in timeouts), timeouts
