"""The simulated autopilot's commander and hold controller, on the simulation clock."""

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from protocol.autopilots import ARDUPILOT, PX4
from sitl.commander import Behaviour, Commander, Event
from sitl.vehicle import SimVehicle, VehicleConfig

CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
HERE = np.array([3.0, 1.0, -5.0])
OFFBOARD, LAND = PX4.custom_mode("OFFBOARD"), PX4.custom_mode("LAND")


def streamed(commander: Commander, start: float, seconds: float, hz: float = 50.0) -> float:
    t = start
    for _ in range(int(seconds * hz)):
        t += 1.0 / hz
        commander.setpoint_received(t)
    return t


def test_offboard_needs_more_than_a_second_of_setpoints_at_over_2_hz():
    c = Commander()
    assert c.set_mode(CUSTOM, OFFBOARD, 0.0, HERE) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    t = streamed(c, 0.0, 0.9)
    assert c.set_mode(CUSTOM, OFFBOARD, t, HERE) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    t = streamed(c, t, 0.3)
    assert c.set_mode(CUSTOM, OFFBOARD, t, HERE) == mavlink.MAV_RESULT_ACCEPTED
    slow = Commander()
    t = streamed(slow, 0.0, 3.0, hz=1.5)  # gaps of 0.67 s break the stream
    assert slow.set_mode(CUSTOM, OFFBOARD, t, HERE) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED


def test_setpoint_loss_falls_back_to_hold_where_it_is():
    c = Commander(offboard_loss_timeout=1.0)
    t = streamed(c, 0.0, 1.5)
    c.set_mode(CUSTOM, OFFBOARD, t, HERE)
    assert c.update(t + 0.99, HERE, landed=False) is None and c.offboard
    assert c.update(t + 1.01, HERE, landed=False) is Event.OFFBOARD_LOST
    assert c.mode == "HOLD" and c.behaviour is Behaviour.HOLD
    np.testing.assert_array_equal(c.hold_position, HERE)


def test_land_descends_where_it_is_entered_not_where_it_was_armed():
    """Issue 15: LAND from OFFBOARD flew back towards the arming point first."""
    c = Commander()
    c.arm(True, 0, np.zeros(3), landed=True)
    assert c.set_mode(CUSTOM, LAND, 10.0, HERE) == mavlink.MAV_RESULT_ACCEPTED
    np.testing.assert_array_equal(c.hold_position, HERE)


def test_landing_disarms_a_second_after_touchdown_and_flight_disarm_needs_force():
    c = Commander()
    c.arm(True, 0, HERE, landed=True)
    assert c.arm(False, 0, HERE, landed=False) == mavlink.MAV_RESULT_DENIED
    c.set_mode(CUSTOM, LAND, 0.0, HERE)
    assert c.update(0.5, HERE, landed=True) is None
    assert c.update(1.0, HERE, landed=True) is None
    assert c.update(1.6, HERE, landed=True) is Event.LANDED_DISARMED and not c.armed
    c.arm(True, 0, HERE, landed=False)
    assert c.arm(False, 21196, HERE, landed=False) == mavlink.MAV_RESULT_ACCEPTED


def test_land_mode_flies_the_vehicle_down_in_place():
    vehicle = SimVehicle.hovering(VehicleConfig(), pos_ned=(3.0, 1.0, -2.0))
    vehicle.commander.set_mode(CUSTOM, LAND, 0.0, vehicle.plant.state.pos)
    for _ in range(6000):  # 6 s: 2 m at 0.7 m/s, then 1 s on the ground
        vehicle.step(0.001)
    state = vehicle.plant.state
    assert state.landed and not vehicle.armed
    assert np.linalg.norm(state.pos[:2] - [3.0, 1.0]) < 0.15


def test_unknown_messages_cost_one_counter_not_one_per_kind():
    """Issue 18: 200,000 frames of distinct unknown ids grew a dict of counters by 23 MB."""
    vehicle = SimVehicle()
    mav = mavlink.MAVLink(None, srcSystem=9, srcComponent=1)
    for k in range(50):
        vehicle.handle(mav.named_value_int_encode(k, f"v{k}".encode(), k))
        vehicle.handle(mav.statustext_encode(6, f"message {k}".encode()))
    assert vehicle.stats == {"ignored_messages": 100}


def test_ardupilot_guided_nogps_needs_no_stream_and_levels_in_place_when_setpoints_stop():
    """ArduPilot Copter: GUIDED_NOGPS is entered at any time; GUID_TIMEOUT without setpoints
    levels the vehicle at zero climb rate, still in the mode, until setpoints return."""
    c = Commander(offboard_loss_timeout=3.0, autopilot="ardupilot")
    assert c.mode == "STABILIZE" and c.behaviour is Behaviour.LEVEL
    assert c.set_mode(CUSTOM, ARDUPILOT.custom_mode("GUIDED_NOGPS"), 0.0, HERE) == mavlink.MAV_RESULT_ACCEPTED
    assert c.offboard and c.update(2.9, HERE, landed=False) is None  # counted from entering
    t = streamed(c, 2.9, 1.0)
    assert c.update(t + 2.9, HERE, landed=False) is None and c.behaviour is Behaviour.SETPOINTS
    assert c.update(t + 3.1, HERE, landed=False) is Event.OFFBOARD_LOST
    assert c.mode == "GUIDED_NOGPS" and c.behaviour is Behaviour.LEVEL
    assert c.update(t + 4.0, HERE, landed=False) is None  # one event per loss
    c.setpoint_received(t + 5.0)
    assert c.behaviour is Behaviour.SETPOINTS
    assert c.set_mode(CUSTOM, ARDUPILOT.custom_mode("LOITER"), t + 6, HERE) == mavlink.MAV_RESULT_ACCEPTED
    assert c.behaviour is Behaviour.HOLD
    assert c.set_mode(CUSTOM, 6, t + 7, HERE) == mavlink.MAV_RESULT_UNSUPPORTED  # RTL: not simulated


def test_ardupilot_lands_in_place_and_stays_in_land_once_disarmed():
    c = Commander(autopilot="ardupilot")
    c.arm(True, 0, np.zeros(3), landed=True)
    assert c.set_mode(CUSTOM, ARDUPILOT.custom_mode("LAND"), 0.0, HERE) == mavlink.MAV_RESULT_ACCEPTED
    np.testing.assert_array_equal(c.hold_position, HERE)
    c.update(0.5, HERE, landed=True)
    assert c.update(1.6, HERE, landed=True) is Event.LANDED_DISARMED
    assert not c.armed and c.mode == "LAND"


def test_ardupilot_without_guid_options_bit_3_flies_the_thrust_as_a_climb_rate():
    """GUID_OPTIONS 0 (ArduPilot's default): thrust 0.5 holds height, 1.0 climbs at 2.5 m/s,
    whatever thrust_at_full; with bit 3 the same 0.5 is a thrust (10 m/s^2 of 20: a slow climb)."""
    def climb(options: int, thrust: float) -> float:
        vehicle = SimVehicle.hovering(VehicleConfig(autopilot="ardupilot", guid_options=options, packet_loss=0.0),
                                      pos_ned=(0.0, 0.0, -10.0))
        for k in range(3000):
            if k % 10 == 0:
                vehicle.accept_setpoint(np.zeros(3), thrust)
            vehicle.step(0.001)
        return -vehicle.plant.state.vel[2]
    assert abs(climb(0, 0.5)) < 0.05
    assert climb(0, 1.0) == pytest.approx(2.5, abs=0.1)
    assert climb(0, 0.0) == pytest.approx(-1.5, abs=0.1)
    assert climb(8, 0.5) == pytest.approx(3.0 * (0.5 * 20.0 - 9.81), rel=0.25)  # 0.19 m/s^2 for 3 s
