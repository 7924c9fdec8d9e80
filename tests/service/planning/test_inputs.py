"""Inputs along a plan (Paper II Sec. 7) and the rigorous verifier."""

import math

import numpy as np
import pytest

from service.planning.decoupling import DecouplingParams, VehicleLimits
from service.planning.generator import Generator, InitialState, PlannerSettings
from service.planning.inputs import plan_inputs, verify

G = 9.81


def moving_plan():
    state = InitialState(np.array([-3.0, 2.0, 1.0]), np.array([2.0, -1.0, 0.5]),
                         np.array([1.5, 0.5, -1.0]))
    return Generator(VehicleLimits(), PlannerSettings()).plan(state, np.array([4.0, -2.0, 3.0]))


def test_thrust_and_attitude_follow_the_trajectory():
    p = moving_plan()
    t = np.linspace(0, p.duration, 200)
    _, _, acc, _ = p.sample(t)
    inputs = plan_inputs(p, t)
    f = acc + np.array([0, 0, G])
    assert np.allclose(inputs.thrust, np.linalg.norm(f, axis=1))  # Eq. (9)
    body_z = inputs.attitude[:, :, 2]
    assert np.allclose(body_z, f / np.linalg.norm(f, axis=1)[:, None], atol=2e-3)  # Eq. (11)
    assert np.allclose(inputs.rates[:, 2], 0.0, atol=1e-12)


def integrate_attitude(R, rates, dt):
    """R' = R [w]x (Paper II, Eq. (7)) with the given body rates, second order per step."""
    for w in rates[:-1]:
        W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        R = R @ (np.eye(3) + W * dt + W @ W * dt**2 / 2)
    return R


def test_integrated_rates_reproduce_the_attitude():
    # Integrating the returned body rates must carry the body z axis along f_bar.
    p = moving_plan()
    dt = 1e-3
    inputs = plan_inputs(p, np.arange(0, p.duration, dt))
    R = integrate_attitude(inputs.attitude[0], inputs.rates, dt)
    assert np.allclose(R[:, 2], inputs.attitude[-1][:, 2], atol=1e-2)


def test_heading_hold_rates_reproduce_the_held_attitude():
    # With a held heading wz is nonzero; integrating all three rates must give the whole
    # attitude, body x axis included, and the heading of every attitude is the held one.
    p = moving_plan()
    dt = 1e-3
    inputs = plan_inputs(p, np.arange(0, p.duration, dt), heading=0.7)
    assert np.abs(inputs.rates[:, 2]).max() > 0.05
    R = integrate_attitude(inputs.attitude[0], inputs.rates, dt)
    assert np.allclose(R, inputs.attitude[-1], atol=1e-2)
    y_b = inputs.attitude[:, :, 1]
    assert np.allclose(y_b @ np.array([math.cos(0.7), math.sin(0.7), 0]), 0, atol=1e-12)


@pytest.mark.parametrize("mode, target", [("paper", (8.0, 0.0, 8.0)), ("tight", (8.0, 0.0, 8.0)),
                                          ("verified", (8.0, 0.0, 8.0)), ("capped", (0.0, 0.0, 2.0))])
def test_verifier_bounds_the_densely_sampled_rates(mode, target):
    p = Generator(VehicleLimits(), PlannerSettings(jerk_bound=mode)).plan(
        InitialState(np.zeros(3)), np.array(target))
    verdict = verify(p)
    t = np.linspace(0, p.duration, 20001)
    inputs = plan_inputs(p, t)
    sampled_rate = np.linalg.norm(inputs.rates[:, :2], axis=1).max()
    assert sampled_rate <= verdict.max_body_rate * (1 + 1e-6)
    assert sampled_rate >= verdict.max_body_rate * 0.99  # the bound is exact, not loose
    assert inputs.thrust.max() <= verdict.thrust_max + 1e-9
    assert inputs.thrust.min() >= verdict.thrust_min - 1e-9
    sampled_thrust_rate = np.abs(np.diff(inputs.thrust) / np.diff(t)).max()
    assert sampled_thrust_rate <= verdict.max_thrust_rate * (1 + 1e-6)
    assert sampled_thrust_rate >= verdict.max_thrust_rate * 0.99


def test_verifier_rejects_an_infeasible_plan():
    gen = Generator(VehicleLimits(), PlannerSettings())
    params = DecouplingParams(0.7, 0.5, -4.0)
    ok = gen.plan_fixed(InitialState(np.zeros(3)), np.array([8.0, 0, 8.0]), params)
    too_hard = gen.plan_fixed(InitialState(np.zeros(3)), np.array([8.0, 0, 8.0]), params,
                              jerk_scale=6.0)
    assert verify(ok).feasible
    verdict = verify(too_hard)
    assert not verdict.feasible
    assert any("body rate" in r for r in verdict.reasons)
