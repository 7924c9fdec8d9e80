"""SimVehicle.advance: the fast-time harness's stretches of plant-only steps, integrated in one
compiled call, end where step() would do more, and are the same to the bit as stepping."""

import dataclasses

import numpy as np
import pytest

from sitl.ball import BallConfig
from sitl.vehicle import SimVehicle, VehicleConfig


def fingerprint(vehicle: SimVehicle) -> tuple:
    s, est = vehicle.plant.state, vehicle.estimate()
    return (np.concatenate([s.pos, s.vel, s.quat, s.rates, s.rotor_thrust, [s.time, s.landed],
                            est.pos, est.vel, est.quat]).tobytes(),
            vehicle.commander.mode, vehicle.commander.armed, sorted(vehicle.stats.items()),
            vehicle.reports, [t for t, *_ in vehicle.due_sightings()])


def flight(config: VehicleConfig, chunk: int, stepwise: bool, disarm: bool = False, attitude: bool = False) -> tuple:
    """Setpoints every 10 ms for 0.4 s, rates or attitudes (the autopilot's attitude loop then
    runs in the stretch), then none: PX4's offboard loss fires 1 s later, inside a stretch; then
    HOLD, which is never one."""
    vehicle = SimVehicle.hovering(config)
    vehicle.commander.armed = not disarm
    rng = np.random.default_rng(5)
    for _ in range(40):
        tilt = np.array([1.0, *rng.uniform(-0.1, 0.1, 3)])
        vehicle.accept_setpoint(rng.uniform(-0.5, 0.5, 3), rng.uniform(0.4, 0.6), tilt if attitude else None)
        for _ in range(10 // chunk):
            if stepwise:
                for _ in range(chunk):
                    vehicle.step(vehicle.plant.config.dt)
            else:
                vehicle.advance(chunk)
    if stepwise:
        for _ in range(2500):
            vehicle.step(vehicle.plant.config.dt)
    else:
        vehicle.advance(2500)
    return fingerprint(vehicle)


@pytest.mark.parametrize("chunk", [1, 5, 10])
@pytest.mark.parametrize("disarm, attitude", [(False, False), (False, True), (True, False)])
def test_advance_is_stepping_to_the_bit(chunk, disarm, attitude):
    config = VehicleConfig(seed=3)
    stepped = flight(config, chunk, stepwise=True, disarm=disarm, attitude=attitude)
    assert stepped[1] == "HOLD" or disarm  # the loss happened
    assert flight(config, chunk, stepwise=False, disarm=disarm, attitude=attitude) == stepped


def test_a_throw_released_inside_a_stretch_is_flown_as_stepping_flies_it():
    """The release is one of the events a stretch stops at: a throw at 0.2075 s, between two setpoint arrivals."""
    config = VehicleConfig(seed=4, ball=dataclasses.replace(BallConfig(), throws=1, first_throw=0.2075))
    stepped = flight(config, 10, stepwise=True)
    assert stepped[5], "the ball was seen"
    assert flight(config, 10, stepwise=False) == stepped
