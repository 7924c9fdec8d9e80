"""SITL physics: hover, free fall, rate step response, terminal velocity, ground contact."""

import numpy as np
import pytest

from protocol.frames import GRAVITY
from sitl.plant import Plant, PlantConfig, PlantState

CALM = dict(wind=(0.0, 0.0, 0.0), gust_std=0.0)


def airborne(**kw) -> Plant:
    return Plant.hovering(PlantConfig(**{**CALM, **kw}), pos=(0.0, 0.0, -50.0))


def test_hover_thrust_balances_gravity():
    plant = airborne()
    plant.step(3.0, np.zeros(3), GRAVITY)
    assert np.linalg.norm(plant.state.vel) < 1e-6
    assert plant.specific_force() == pytest.approx(GRAVITY, rel=1e-6)


def test_free_fall_with_zero_thrust():
    plant = airborne(rotor_drag=0.0, body_drag=0.0)
    plant.state.rotor_thrust[:] = 0.0
    plant.step(1.0, np.zeros(3), 0.0, motors_on=False)
    assert plant.state.vel[2] == pytest.approx(GRAVITY * 1.0, rel=1e-3)
    assert plant.state.pos[2] == pytest.approx(-50 + GRAVITY / 2, abs=0.02)


@pytest.mark.parametrize("tau", [0.02, 0.03])
def test_rate_step_response_matches_the_time_constant(tau):
    plant = airborne(rate_tau=tau, motor_tau=0.0)
    dt = 0.001
    times, rates = [], []
    for k in range(200):
        plant.step(dt, np.array([1.0, 0.0, 0.0]), GRAVITY)
        times.append((k + 1) * dt)
        rates.append(plant.state.rates[0])
    t63 = times[int(np.argmax(np.array(rates) >= 1 - np.exp(-1)))]
    assert t63 == pytest.approx(tau, rel=0.1)


def test_motor_lag_slows_the_thrust_response():
    plant = airborne(motor_tau=0.025)
    plant.step(0.5, np.zeros(3), GRAVITY)
    plant.step(0.025, np.zeros(3), 15.0)
    rise = (plant.specific_force() - GRAVITY) / (15.0 - GRAVITY)
    assert rise == pytest.approx(1 - np.exp(-1), abs=0.05)


def test_body_drag_gives_the_analytic_terminal_velocity():
    # Level free fall: rotor drag acts orthogonal to the rotor axis only, so body drag alone
    # balances weight: m g = c_b v^2.
    plant = airborne(rotor_drag=0.0, body_drag=0.01)
    plant.state.pos[2] = -1e4
    plant.step(20.0, np.zeros(3), 0.0, motors_on=False)
    m = plant.config.airframe.mass
    assert plant.state.vel[2] == pytest.approx(np.sqrt(m * GRAVITY / 0.01), rel=1e-3)


def test_rotor_drag_gives_the_analytic_horizontal_decay():
    plant = airborne(body_drag=0.0, rotor_drag=0.3)
    plant.state.vel = np.array([2.0, 0.0, 0.0])
    plant.step(1.0, np.zeros(3), GRAVITY)
    assert plant.state.vel[0] == pytest.approx(2.0 * np.exp(-0.3), rel=1e-3)


def test_ground_contact_and_landed_state():
    plant = Plant(PlantConfig(**CALM), PlantState(pos=np.array([0.0, 0.0, -1.0]), landed=False))
    plant.step(2.0, np.zeros(3), 0.0, motors_on=False)
    assert plant.state.pos[2] == 0.0 and plant.state.landed
    plant.step(1.0, np.zeros(3), 1.2 * GRAVITY)
    assert plant.state.pos[2] < -0.05 and not plant.state.landed


def test_wind_pushes_a_hovering_vehicle_and_is_deterministic():
    a = Plant(PlantConfig(seed=4), PlantState(pos=np.array([0.0, 0.0, -5.0]), landed=False))
    b = Plant(PlantConfig(seed=4), PlantState(pos=np.array([0.0, 0.0, -5.0]), landed=False))
    for plant in (a, b):
        plant.step(2.0, np.zeros(3), GRAVITY)
    assert a.state.pos[0] > 0.1
    assert np.array_equal(a.state.pos, b.state.pos)
