"""Balancing the pendulum (issue 14; Paper VI Secs. 3-5, Paper V): the linearisations against
numerical Jacobians of the nonlinear model (built on the SITL's equations, independently of
Eqs. (41)-(45)) and the digest's coefficients, the LQR, the command mapping, the observer, the
runner in fast time and the circle's learning."""

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from protocol.frames import GRAVITY, ned_to_zup
from service.control.pendulum import (DMU, DNU, DP, DQ, DU, DV, DW, DYAW, MU, NU, P, Q, STATES, THRUST, U, V, W,
                                      YAW, Design, Nominal, Observer, ObserverNoise, Weights, attitude, augmented, body_rates,
                                      closed_loop, design, lateral_axis, linearisation)
from service.core import CoreConfig, FlightCore
from service.learning.circle import CircleLearning, CircleLearningSettings
from service.pendulum import Phase, PendulumRunner, PendulumSettings, fly_fast_time
from sitl.pendulum import PendulumConfig, acceleration
from sitl.plant import PlantConfig
from sitl.vehicle import SimVehicle, VehicleConfig

SPIN = np.array([[0.0, -1.0], [1.0, 0.0]])
SPIN3 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


def thrust_direction(mu, nu):
    return np.array([math.sin(mu) * math.cos(nu), -math.sin(nu), math.cos(mu) * math.cos(nu)])


def nonlinear(x, v, nominal: Nominal):
    """x' in C at t = 0 (the system is time-invariant there), from the inertial equations: the
    vehicle's Eq. (5), the base d up the thrust axis, the SITL's pendulum (sitl.pendulum), and
    the rotating frame's kinematics r = Rot(Omega t) p. mu'' and nu'' are taken as zero, as the
    linearisation neglects them."""
    O, d, h = nominal.rate, nominal.base_offset, 1e-5
    a, dmu, dnu = v[THRUST], v[DMU], v[DNU]
    n = thrust_direction(x[MU], x[NU])
    ahead, behind = thrust_direction(x[MU] + h * dmu, x[NU] + h * dnu), thrust_direction(x[MU] - h * dmu, x[NU] - h * dnu)
    n_dot, n_ddot = (ahead - behind) / (2 * h), (ahead - 2 * n + behind) / h**2
    inertial = a * n - np.array([0.0, 0.0, GRAVITY])
    u, du = x[U:W + 1], x[DU:DW + 1]
    rotating = inertial.copy()
    rotating[:2] += -2 * O * SPIN @ du[:2] + O**2 * u[:2]
    base = inertial + d * (n_ddot + 2 * O * SPIN3 @ n_dot + O**2 * SPIN3 @ SPIN3 @ n)
    p = x[P:Q + 1] - d * n[:2]  # from the base
    dp = x[DP:DQ + 1] - d * n_dot[:2]
    ddr = acceleration(p, dp + O * SPIN @ p, base, nominal.length)
    dx = np.zeros(STATES)
    dx[U:W + 1], dx[DU:DW + 1] = du, rotating
    dx[YAW], dx[MU], dx[NU] = v[DYAW], dmu, dnu
    dx[P:Q + 1], dx[DP:DQ + 1] = x[DP:DQ + 1], ddr - 2 * O * SPIN @ dp + O**2 * p + d * n_ddot[:2]
    return dx


@pytest.mark.parametrize("radius", [0.0, 0.1, 0.3, 0.5])
@pytest.mark.parametrize("offset", [0.0, 0.05])
def test_the_linearisation_is_the_nonlinear_models_jacobian(radius, offset):
    """The equilibrium is one (x' = 0 to 1e-12), and A, B match central differences to 1e-6."""
    nominal = Nominal(0.565, radius, base_offset=offset)
    x0, v0 = nominal.state(), nominal.inputs()
    assert np.abs(nonlinear(x0, v0, nominal)).max() < 1e-9
    A, B = linearisation(nominal)
    h = 1e-5
    A_num = np.array([(nonlinear(x0 + h * e, v0, nominal) - nonlinear(x0 - h * e, v0, nominal)) / (2 * h)
                      for e in np.eye(STATES)]).T
    B_num = np.array([(nonlinear(x0, v0 + h * e, nominal) - nonlinear(x0, v0 - h * e, nominal)) / (2 * h)
                      for e in np.eye(4)]).T
    np.testing.assert_allclose(A, A_num, atol=1e-6)
    np.testing.assert_allclose(B, B_num, atol=1e-6)


def test_the_circle_reproduces_the_digests_reference_coefficients():
    """L 0.565, R 0.1, p0 -R/2 (the digest's symbolic linearisation, and Paper VI Sec. 6.3)."""
    nominal = Nominal(0.565, 0.1)
    assert nominal.rate == pytest.approx(4.1751, abs=1e-4)
    assert nominal.period == pytest.approx(1.5049, abs=1e-4)
    assert nominal.mu0 == pytest.approx(-0.17585, abs=1e-5)
    assert nominal.thrust0 == pytest.approx(9.9637, abs=1e-4)
    A, B = linearisation(nominal)
    expected = {(DP, P): 34.7259, (DP, DQ): 8.28475, (DP, MU): -9.88683, (DQ, Q): 34.8624, (DQ, DP): -8.35014,
                (DQ, NU): 9.96366}
    for index, value in expected.items():
        assert A[index] == pytest.approx(value, rel=1e-5), index
    assert B[DP, THRUST] == pytest.approx(0.0867889, rel=1e-5)
    wide = Nominal(0.565, 0.5)  # Paper VI's largest circle
    assert wide.rate == pytest.approx(4.4001, abs=1e-4)  # the digest's figures, to their last digit
    assert math.degrees(wide.mu0) == pytest.approx(-44.6, abs=0.05)
    assert wide.thrust0 == pytest.approx(13.78, abs=0.005)
    assert Nominal(0.59, 0.3).rate == pytest.approx(4.146, abs=1e-3)  # Paper V's pendulum


def test_standstill_decouples_into_eqs_34_to_40():
    """At R = 0 the 13 states split into two lateral axes (Eqs. (34)-(39)), the vertical (40)
    and the yaw; with the base offset the tilt's coefficient becomes -g (1 + d/L)."""
    A, B = linearisation(Nominal(0.565))
    A5, B5 = lateral_axis(0.565)
    x_axis = [U, DU, MU, P, DP]
    np.testing.assert_allclose(A[np.ix_(x_axis, x_axis)], A5)
    np.testing.assert_allclose(B[x_axis, DMU], B5[:, 0])
    y_axis = [V, DV, NU, Q, DQ]  # the mirror image: y'' = -g nu, q'' = g/L q + g nu
    np.testing.assert_allclose(A[np.ix_(y_axis, y_axis)], A5 * np.array([1, 1, -1, 1, 1])[None, :])
    assert A[DW].sum() == 0 and B[DW, THRUST] == 1.0  # Eq. (40)
    others = np.ones((STATES, STATES), bool)
    for block in (x_axis, y_axis, [W, DW]):
        others[np.ix_(block, block)] = False
    assert not A[others].any()
    A_offset, _ = linearisation(Nominal(0.565, base_offset=0.05))
    assert A_offset[DP, MU] == pytest.approx(-GRAVITY * (1 + 0.05 / 0.565))


def test_the_lqr_stabilises_every_linearisation_and_is_the_decoupled_design_at_standstill():
    for radius in (0.0, 0.1, 0.3, 0.5):
        for integral in (True, False):
            nominal = Nominal(0.565, radius, base_offset=0.05)
            A, _ = closed_loop(nominal, design(nominal, integral=integral))
            if not integral:
                A = A[:STATES, :STATES]
            assert np.linalg.eigvals(A).real.max() < -0.05, (radius, integral)
    # Sec. 5's standstill design: one 5-state axis with its integral, position and input weights only
    w = Weights()
    K = design(Nominal(0.565), w)
    A5, B5 = lateral_axis(0.565)
    A6 = np.zeros((6, 6))
    A6[:5, :5], A6[5, 0] = A5, 1.0
    B6 = np.vstack([B5, [[0.0]]])
    Q6 = np.diag([w.horizontal, 0, 0, 0, 0, w.integral * w.horizontal])
    X = scipy.linalg.solve_continuous_are(A6, B6, Q6, np.array([[w.tilt_rate]]))
    K6 = (B6.T @ X / w.tilt_rate)[0]
    np.testing.assert_allclose(K[DMU, [U, DU, MU, P, DP, STATES]], K6, rtol=1e-6, atol=1e-9)
    assert np.abs(K[DMU, [V, DV, NU, Q, DQ, W, DW]]).max() < 1e-9  # decoupled


def test_body_rates_turn_the_thrust_axis_as_the_inputs_ask():
    """The commanded FLU rates against the attitude of attitude(yaw, mu, nu, Omega t)
    differentiated numerically, on the R 0.3 circle; the yaw rate is the input (the yaw is free)."""
    nominal = Nominal(0.565, 0.3)
    O = nominal.rate
    for t in (0.0, 0.3, 0.7):
        for rates in ((0.0, 0.0, 0.0), (0.5, 0.0, 0.0), (0.0, 0.5, 0.0), (0.2, -0.3, 0.4)):
            dmu, dnu, dyaw = rates

            def R_at(s):
                return attitude(0.2 + dyaw * s, nominal.mu0 + dmu * s, 0.1 + dnu * s, O * s)

            R, h = R_at(t), 1e-6
            R_dot = (R_at(t + h) - R_at(t - h)) / (2 * h)
            n_dot = R_dot[:, 2]
            w = body_rates(np.array([nominal.thrust0, dmu, dnu, dyaw]), R, O * t, O)
            np.testing.assert_allclose(R @ np.cross(w, [0.0, 0.0, 1.0]), n_dot, atol=1e-7)
            assert w[2] == dyaw


def test_the_observer_predicts_the_state_when_the_command_acts():
    """On the discretised linearisation with exact measurements and a 5-tick delay, the
    latency-compensated estimate is the true state 5 ticks later (to 1e-6)."""
    dt, delay = 0.01, 5
    d = Design.of(Nominal(0.565, 0.3, base_offset=0.05), dt)
    observer = Observer(d, dt, delay)
    rng = np.random.default_rng(1)
    x = rng.normal(0, 0.01, STATES)
    observer.reset(x)
    history, states = [np.zeros(4)] * delay, [x]
    for k in range(60):
        measured = states[-1]
        observer.update(measured[[U, V, W, DU, DV, DW, YAW, MU, NU]], measured[[P, Q]])
        if k > 30:  # converged: the prediction is the state after the inputs in flight
            future = measured
            for v in history[-delay:]:
                future = d.Ad @ future + d.Bd @ v
            np.testing.assert_allclose(observer.predicted(), future, atol=1e-6)
        sent = rng.normal(0, 0.1, 4)
        acting = history[-delay]
        history.append(sent)
        observer.advance(sent)
        states.append(d.Ad @ states[-1] + d.Bd @ acting)


def test_bad_circles_are_clear_errors():
    with pytest.raises(ValueError, match="longer than half the radius"):
        Nominal(0.5, 1.2)
    with pytest.raises(ValueError, match="lean"):
        Nominal(0.565, 0.3, lean=-0.4)
    with pytest.raises(ValueError):
        PendulumSettings(radius=-0.1)
    with pytest.raises(ValueError):
        CircleLearningSettings(gamma=1.5)
    with pytest.raises(ValueError):
        ObserverNoise(pendulum=0.0)


# -- flights in fast time -------------------------------------------------------------------------


def flight(radius=0.0, seed=0, plant=None, **settings):
    config = VehicleConfig(seed=seed, pendulum=PendulumConfig(present=True, seed=seed),
                           plant=plant or PlantConfig())
    vehicle = SimVehicle.hovering(config, pos_ned=(0.0, 0.0, -3.0))
    core = FlightCore(replace(CoreConfig(), plan_deadline=None))
    core.set_target(ned_to_zup((0.0, 0.0, -3.0)))
    return vehicle, PendulumRunner(core, PendulumSettings(radius=radius, **settings))


def test_it_balances_at_standstill_with_every_sitl_effect_and_no_steady_offset():
    """Engaged within a second of the placement (the pendulum still for 0.5 s), balanced for the
    rest, the pendulum within 3 deg, and the vehicle's mean offset under 1 cm (the integral
    states; the thesis had 5 cm without them) on the true state."""
    vehicle, runner = flight(seed=4)
    result = fly_fast_time(runner, vehicle, 14.0)
    assert 1.5 <= result["engaged_at_s"] <= 2.0
    assert not result["fell"] and not result["fell_off"], result
    truth = result["truth"]
    assert truth["pendulum_max_deg"] < 3.0 and truth["error_mean_norm_m"] < 0.01, truth
    assert truth["error_rms_m"] < 0.06, truth


def test_it_spirals_out_and_balances_on_the_circle():
    vehicle, runner = flight(radius=0.3, seed=2)
    result = fly_fast_time(runner, vehicle, 14.0)
    assert runner.phase is Phase.CIRCLING and not result["fell_off"], result
    assert result["circling_at_s"] == pytest.approx(result["engaged_at_s"] + 2.0, abs=0.011)
    truth = result["truth"]
    assert truth["pendulum_max_deg"] < 6.0 and truth["error_max_m"] < 0.3, truth


def test_when_the_pendulum_falls_the_vehicle_holds_where_it_is():
    """Knocked 40 deg over mid-balance, the pendulum falls off; the runner sees it tilt past 45
    deg or vanish, hands the vehicle to the core, which holds it near where it was."""
    vehicle, runner = flight()
    fly_fast_time(runner, vehicle, 4.0)
    assert runner.phase is Phase.BALANCING
    vehicle.pendulum.offset = 0.565 * math.sin(math.radians(40)) * np.array([1.0, 0.0])
    result = fly_fast_time(runner, vehicle, 4.0)
    assert vehicle.pendulum.fallen and runner.phase is Phase.FALLEN and result["fell"]
    assert result["fell_why"]
    assert np.linalg.norm(vehicle.plant.state.pos - np.array([0.0, 0.0, -3.0])) < 0.5


def test_hostile_sightings_are_ignored_and_counted():
    _, runner = flight()
    for bad in ([np.nan, 0.0, -0.5], [0.0, 0.0, -5.0], [0.1, 0.2]):
        runner.pendulum(1.0, 1.0, np.array(bad))
    assert runner.rejected_sightings == 3 and runner._sighting is None
    runner.pendulum(1.0, 1.0, np.array([0.0, 0.0, -0.565]))
    assert runner._sighting is not None


def test_circle_learning_is_the_right_inverse_case_and_learns_the_repeatable_error():
    """J_k (3 outputs, 4 inputs) has full row rank, so J J+ = I and Eq. (28) applies; flown
    without gusts (the error then mostly repeatable), three updates shrink the first harmonic of
    the error at least 3x."""
    vehicle, runner = flight(radius=0.3, seed=1, plant=PlantConfig(gust_std=0.0))
    learning = CircleLearning(runner.designs[-1], CircleLearningSettings(measure_laps=1, wait_laps=1, iterations=3))
    G = learning.ilc.model.response(learning.design.nominal.rate)
    np.testing.assert_allclose(G @ np.linalg.pinv(G), np.eye(3), atol=1e-9)
    runner.learning = learning
    saved = []
    learning.on_iteration = saved.append
    fly_fast_time(runner, vehicle, 1.6 + 2.0 + 3.0 + (1 + 4 * 2) * 1.481 + 0.5)
    assert [i.number for i in learning.iterations] == [0, 1, 2, 3] and len(saved) == 4
    first, last = learning.iterations[0], learning.iterations[-1]
    assert math.hypot(last.cos_norm_m, last.sin_norm_m) < math.hypot(first.cos_norm_m, first.sin_norm_m) / 3


def test_learnt_circles_save_and_refuse_what_does_not_fit():
    learning = CircleLearning(Design.of(Nominal(0.565, 0.3), 0.01))
    learning.ilc.coefficients[1] = [0.1, 0.2j, 0.0, 0.0]
    again = CircleLearning(Design.of(Nominal(0.565, 0.3), 0.01))
    again.restore(learning.state())
    np.testing.assert_array_equal(again.ilc.coefficients, learning.ilc.coefficients)
    with pytest.raises(ValueError):
        again.restore({"ilc": learning.state()["ilc"]})  # no iterations
    other = CircleLearning(Design.of(Nominal(0.565, 0.3), 0.01), CircleLearningSettings(order=2))
    with pytest.raises(ValueError):
        other.restore(learning.state())
    assert augmented(*linearisation(Nominal(0.565)))[0].shape == (STATES + 3, STATES + 3)
