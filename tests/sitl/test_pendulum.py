"""The SITL's inverted pendulum (issue 14; Paper VI Sec. 2.2): its equations against an
independent Euler-Lagrange derivation and against Eq. (13) as printed, the base offset, the
placement, the fall-off and the tracker."""

import math

import numpy as np
import pytest

from protocol.frames import GRAVITY
from sitl.pendulum import FELL, RELEASED, Pendulum, PendulumConfig, acceleration
from sitl.vehicle import SimVehicle, VehicleConfig

L = 0.565


def lagrangian_acceleration(q, qd, base_accel, length, h=1e-4):
    """(r'', s'') from the Lagrangian (9) by finite differences alone: d/dt dL/dq' = dL/dq with
    the base moving at constant acceleration from rest at the origin (its velocity at t = 0 is 0),
    so  (d2L/dq'dq') q'' = dL/dq - (d2L/dq'dq) q' - d2L/dq'dt."""
    a = np.asarray(base_accel, dtype=float)

    def lagrangian(q, qd, t):
        zeta = math.sqrt(length**2 - q @ q)
        base_vel, base_pos = a * t, 0.5 * a * t * t
        mass_vel = base_vel + np.array([qd[0], qd[1], -(q @ qd) / zeta])
        return 0.5 * mass_vel @ mass_vel - GRAVITY * (base_pos[2] + zeta)

    def grad_qd(q, qd, t):
        return np.array([(lagrangian(q, qd + h * e, t) - lagrangian(q, qd - h * e, t)) / (2 * h) for e in np.eye(2)])

    def grad_q(q, qd, t):
        return np.array([(lagrangian(q + h * e, qd, t) - lagrangian(q - h * e, qd, t)) / (2 * h) for e in np.eye(2)])

    mass = np.array([(grad_qd(q, qd + h * e, 0.0) - grad_qd(q, qd - h * e, 0.0)) / (2 * h) for e in np.eye(2)]).T
    mixed = np.array([(grad_qd(q + h * e, qd, 0.0) - grad_qd(q - h * e, qd, 0.0)) / (2 * h) for e in np.eye(2)]).T
    timed = (grad_qd(q, qd, h) - grad_qd(q, qd, -h)) / (2 * h)
    return np.linalg.solve(mass, grad_q(q, qd, 0.0) - mixed @ qd - timed)


@pytest.mark.parametrize("seed", range(5))
def test_the_equations_are_the_euler_lagrange_equations_of_the_lagrangian(seed):
    """The 2x2 solution of Eqs. (10)-(14) against the Lagrangian (9) differentiated numerically,
    at random states up to 40 deg of tilt and random base accelerations (to 1e-5 m/s^2)."""
    rng = np.random.default_rng(seed)
    for _ in range(20):
        tilt, heading = math.radians(40) * rng.random(), 2 * math.pi * rng.random()
        q = L * math.sin(tilt) * np.array([math.cos(heading), math.sin(heading)])
        qd, accel = rng.normal(0, 1.0, 2), rng.normal(0, 5.0, 3)
        np.testing.assert_allclose(acceleration(q, qd, accel, L), lagrangian_acceleration(q, qd, accel, L),
                                   atol=1e-5)


def test_eq_13_as_printed_holds_for_the_solution():
    """Paper VI Eq. (13) (r'' in terms of s'', among others) holds for the 2x2 system's solution:
    the two are the same equation."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        r, s = rng.uniform(-0.2, 0.2, 2)
        rd, sd = rng.normal(0, 0.5, 2)
        xdd, ydd, zdd = rng.normal(0, 3.0, 3)
        rdd, sdd = acceleration(np.array([r, s]), np.array([rd, sd]), np.array([xdd, ydd, zdd]), L)
        zeta = math.sqrt(L * L - r * r - s * s)
        gz = GRAVITY + zdd
        printed = (-r**4 * xdd - (L**2 - s**2) ** 2 * xdd - 2 * r**2 * (s * rd * sd + (-L**2 + s**2) * xdd)
                   + r**3 * (sd**2 + s * sdd - zeta * gz)
                   + r * (-L**2 * s * sdd + s**3 * sdd + s**2 * (rd**2 - zeta * gz)
                          + L**2 * (-rd**2 - sd**2 + zeta * gz))) / ((L**2 - s**2) * zeta**2)
        assert rdd == pytest.approx(printed, abs=1e-9)


def test_at_standstill_it_is_eq_34():
    """Small offsets on a hovering base: r'' = g/L r - (base acceleration), Eq. (34)."""
    r = 1e-4
    np.testing.assert_allclose(acceleration(np.array([r, 0.0]), np.zeros(2), np.array([0.3, 0.0, 0.0]), L),
                               [GRAVITY / L * r - 0.3, 0.0], rtol=1e-4)


def test_the_base_above_the_centre_of_mass_moves_with_the_rotation():
    """omega x d: rolling at 2 rad/s about north with the base 5 cm up moves it east at 0.1 m/s
    (FRD: up is -z, so x cross -z = +y, east)."""
    pendulum = Pendulum(PendulumConfig(present=True, base_offset=0.05))
    np.testing.assert_allclose(pendulum.base_velocity(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.array([2.0, 0.0, 0.0])),
                               [0.0, 0.1, 0.0], atol=1e-12)


def hovering_with_pendulum(**pendulum):
    config = VehicleConfig(seed=3, pendulum=PendulumConfig(present=True, seed=3, **pendulum))
    return SimVehicle.hovering(config, pos_ned=(0.0, 0.0, -3.0))


def test_an_unbalanced_pendulum_falls_off_and_is_reported_and_no_longer_seen():
    """Released 2 cm off upright on a vehicle that only hovers, it falls off (tilt beyond 50 deg)
    within a second and a half; the SITL reports the release and the fall (STATUSTEXT), the
    tracker stops; the vehicle carries on hovering."""
    vehicle = hovering_with_pendulum(place_at=0.2, hold_for=0.3, placement_std=0.02)
    sightings = []
    for _ in range(2500):
        vehicle.step(0.001)
        sightings += vehicle.due_pendulum()
    released = [RELEASED.match(text) for text in vehicle.reports if RELEASED.match(text)]
    fell = [FELL.match(text) for text in vehicle.reports if FELL.match(text)]
    assert len(released) == 1 and float(released[0].group(1)) == pytest.approx(0.5, abs=0.003)
    assert len(fell) == 1 and float(fell[0].group(2)) >= 50.0
    assert 0.5 < float(fell[0].group(1)) < 2.0
    assert vehicle.pendulum.fallen
    last_seen = sightings[-1][0]
    assert last_seen <= float(fell[0].group(1)) + 1e-9
    assert abs(vehicle.plant.state.pos[2] + 3.0) < 0.2  # the vehicle flies on


def test_the_tracker_sees_the_pendulum_at_200_hz_with_its_noise_and_the_estimates_latency():
    vehicle = hovering_with_pendulum(place_at=0.0, hold_for=10.0, noise=0.002)
    sightings = []
    for _ in range(2000):
        vehicle.step(0.001)
        sightings += [(vehicle.sim_time, *s) for s in vehicle.due_pendulum()]
    received, taken, offsets = zip(*sightings)
    assert len(sightings) == pytest.approx(400, abs=5)
    np.testing.assert_allclose(np.array(received) - np.array(taken), vehicle.config.estimate_latency, atol=1.1e-3)
    offsets = np.array(offsets)
    held = vehicle.pendulum.offset  # in the hand: still
    np.testing.assert_allclose(offsets[:, :2].mean(axis=0), held, atol=5e-4)
    assert offsets[:, 0].std() == pytest.approx(0.002, rel=0.2)
    assert np.linalg.norm(offsets.mean(axis=0)) == pytest.approx(L, abs=1e-3)  # centre of mass above the base


def test_no_pendulum_is_placed_before_the_vehicle_flies():
    config = VehicleConfig(pendulum=PendulumConfig(present=True, place_at=0.1))
    vehicle = SimVehicle(config)  # on the ground, disarmed
    for _ in range(500):
        vehicle.step(0.001)
    assert not vehicle.pendulum.placed and vehicle.due_pendulum() == []


@pytest.mark.parametrize("bad", [{"length": 0.0}, {"fall_angle_deg": 95.0}, {"noise": -1.0},
                                 {"rate_hz": float("nan")}])
def test_bad_pendulum_settings_are_clear_errors(bad):
    with pytest.raises(ValueError):
        PendulumConfig(**bad)
