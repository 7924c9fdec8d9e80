"""Attitude setpoints (issue 18): the same command as rates while fresh, an attitude when held."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from protocol.frames import flu_to_frd, ned_to_zup, quat_to_rot, rot_ned_to_zup, rot_to_quat
from service.control.setpoint import SetpointKind, SetpointSettings, attitude_setpoint
from service.core import CoreConfig, FlightCore
from service.fasttime import fly
from sitl.ratecontrol import attitude_loop
from sitl.vehicle import SimVehicle, VehicleConfig

GAINS = np.array([6.5, 6.5, 2.8])


@pytest.mark.parametrize("rates_flu", [(0.3, -0.2, 0.1), (2.0, 0.0, 0.0), (0.0, -3.0, 1.0)])
def test_the_autopilots_attitude_loop_turns_the_attitude_setpoint_back_into_the_rates(rates_flu):
    yaw, roll = 0.7, 0.3
    R_ned = quat_to_rot([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]) @ quat_to_rot(
        [math.cos(roll / 2), math.sin(roll / 2), 0, 0])
    R_zup = rot_ned_to_zup(R_ned)
    q_sp = attitude_setpoint(R_zup, np.array(rates_flu), GAINS)
    rates_frd = attitude_loop(rot_to_quat(R_ned), q_sp, GAINS)
    np.testing.assert_allclose(rates_frd, flu_to_frd(rates_flu), atol=1e-9)


def _tilt(vehicle) -> float:
    return math.degrees(math.acos(np.clip(quat_to_rot(vehicle.plant.state.quat)[2, 2], -1, 1)))


def _stall(kind: SetpointKind, at: float, stall: float) -> tuple[float, float]:
    """Fly towards 10 m north, then stop ticking ``at`` seconds in for ``stall`` seconds while the
    vehicle flies the last setpoint: its tilt [deg] then and its worst tilt during the stall."""
    cfg = VehicleConfig(offboard_loss_timeout=10.0)  # keep OFFBOARD: measure the held setpoint only
    vehicle = SimVehicle.hovering(cfg, (0.0, 0.0, -5.0))
    core = FlightCore(CoreConfig(plan_deadline=None))  # no wall clock: the same flight on a busy machine
    core.set_target(ned_to_zup([10.0, 0.0, -5.0]))
    fly(core, vehicle, at, setpoint=SetpointSettings(kind))
    start, worst = _tilt(vehicle), 0.0
    for _ in range(int(stall / vehicle.plant.config.dt)):
        vehicle.step(vehicle.plant.config.dt)
        worst = max(worst, _tilt(vehicle))
    return start, worst


@pytest.mark.parametrize("stall", [0.5, 2.0])
def test_a_held_attitude_setpoint_holds_an_attitude_where_held_rates_roll_the_vehicle(stall):
    """The issue's SIGSTOP attack in fast time, at five moments of a 10 m move. Held rates turn
    the vehicle past 120 degrees; a held attitude setpoint is at most max rate / attitude gain
    (8 / 6.5 rad: 71 degrees) beyond the attitude it was flying, and never past 90 degrees."""
    moments = (0.1, 0.5, 1.1, 1.5, 2.1)  # turning into the move, accelerating, reversing, braking
    rates = [_stall(SetpointKind.RATES, at, stall) for at in moments]
    attitude = [_stall(SetpointKind.ATTITUDE, at, stall) for at in moments]
    assert max(worst for _, worst in rates) > 120.0, rates
    bound = math.degrees(FlightCore().config.limits.omega_xy_max / GAINS[0])
    assert all(worst - start <= bound and worst < 90.0 for start, worst in attitude), attitude


def test_bad_attitude_gains_are_named():
    with pytest.raises(ValueError, match="attitude gains"):
        SetpointSettings(gains=(6.5, 0.0, 2.8))
    with pytest.raises(ValueError, match="attitude_gains"):
        VehicleConfig(attitude_gains=(6.5, math.nan, 2.8))


def test_the_vehicle_flies_an_attitude_setpoint_like_px4_and_rejects_a_bad_one():
    vehicle = SimVehicle.hovering(VehicleConfig(packet_loss=0.0), (0.0, 0.0, -5.0))
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    roll10 = [math.cos(math.radians(5)), math.sin(math.radians(5)), 0, 0]
    good = mav.set_attitude_target_encode(0, 1, 1, 7, roll10, 0, 0, 0, 0.5)
    bad = mav.set_attitude_target_encode(0, 1, 1, 7, [0.5, 0, 0, 0], 0, 0, 0, 0.5)
    vehicle.handle(bad)
    assert vehicle.stats["setpoint_out_of_range"] == 1
    for _ in range(1000):  # 1 s at the attitude
        vehicle.handle(good)
        vehicle.step(0.001)
    R = quat_to_rot(vehicle.plant.state.quat)
    assert math.degrees(math.atan2(R[2, 1], R[2, 2])) == pytest.approx(10.0, abs=0.5)
