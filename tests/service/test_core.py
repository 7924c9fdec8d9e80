"""FlightCore in fast time against the SITL vehicle (its latency, lags, drag, wind, noise, loss)."""

import dataclasses

import numpy as np
import pytest

from protocol.frames import ned_to_zup
from service.control.position import heading_of
from service.control.guard import GuardSettings
from service.core import CoreConfig, CoreMode, Estimate, FailsafeReason, FlightCore, Geofence, GeofenceError
from service.planning.decoupling import VehicleLimits
from service.planning.generator import Generator
from service.fasttime import fly, fly_goto
from sitl.ratecontrol import AIRMODE_DISABLED
from sitl.vehicle import SimVehicle, VehicleConfig

TARGET_NED = np.array([10.0, 0.0, -8.0])  # 10 m north, 3 m up from the hover at 5 m


def _vehicle(seed, **plant):
    cfg = VehicleConfig(seed=seed, plant=dataclasses.replace(VehicleConfig().plant, seed=seed, **plant))
    return SimVehicle.hovering(cfg, (0.0, 0.0, -5.0))


def _goto(seed, rate_hz=100.0, config=None, duration=8.0):
    """The default law in fast time, its planning budget in evaluations only (the default 1 ms
    wall-clock deadline cut some ticks' searches on a loaded machine: 1.26x the first plan in a
    loaded CI run, 1.16x quiet and with this budget)."""
    core = FlightCore(config or CoreConfig(plan_deadline=None))
    core.set_target(ned_to_zup(TARGET_NED))
    first = []
    log = fly(core, _vehicle(seed), duration, rate_hz,
              on_tick=lambda t, out: first.append(out.plan) if out.plan is not None and not first else None)
    a = log.arrays()
    err = np.linalg.norm(a["pos_ned"] - TARGET_NED, axis=1)
    speed = np.linalg.norm(a["vel_ned"], axis=1)
    arrived = np.flatnonzero((err < 0.1) & (speed < 0.1))
    return first[0], a, err, speed, (a["t"][arrived[0]] if arrived.size else np.inf)


@pytest.mark.parametrize("seed,rate_hz", [(0, 100.0), (1, 100.0), (2, 50.0)])
def test_goto_from_hover_arrives_fast_and_holds_without_a_limit_cycle(seed, rate_hz):
    plan, a, err, speed, arrival = _goto(seed, rate_hz)
    assert arrival <= 1.25 * plan.duration, (arrival, plan.duration)
    hold = a["t"] >= arrival + 0.5
    assert a["t"][-1] - arrival - 0.5 >= 5.0
    assert err[hold].max() < 0.1 and speed[hold].max() < 0.1  # stays arrived
    assert np.sqrt(np.mean(speed[hold] ** 2)) < 0.05
    assert np.sqrt(np.mean(np.sum(a["rates"][hold] ** 2, axis=1))) < 1.5
    assert set(a["mode"][hold]) == {"terminal"}


def test_the_plain_replanning_law_never_settles():
    """The issue's observation, reproduced: the plan's inputs at t = 0+ (no projection, no
    look-ahead, no terminal controller) never settle under this SITL's latency and lags. (The
    limit-cycle guard, which now sees this cycle too, is off: this is the law alone.)"""
    naive = CoreConfig(plan_deadline=None, latency=0.0, rate_lag=0.0, thrust_lag=0.0, horizon=0.01,
                       capture_radius=1e-9, capture_speed=1e-9, guard=GuardSettings(rates_rms=1e9))
    _, a, err, speed, arrival = _goto(0, config=naive, duration=6.0)
    late = a["t"] > 3.0
    assert arrival == np.inf and speed[late].max() > 0.5
    assert np.sqrt(np.mean(np.sum(a["rates"][late] ** 2, axis=1))) > 2.0


def test_waypoints_switch_within_radius_and_the_last_is_reached():
    core = FlightCore(CoreConfig(plan_deadline=None))
    waypoints = [ned_to_zup(np.array(w, float)) for w in ((6, 0, -5), (6, 6, -5))]
    core.set_mission(waypoints, switch_radius=1.0)
    switched = []
    log = fly(core, _vehicle(3), 7.0,
              on_tick=lambda t, out: switched.append(t) if core.waypoints_left == 0 and not switched else None)
    a = log.arrays()
    first = np.array([6.0, 0.0, -5.0])
    k = np.searchsorted(a["t"], switched[0])
    assert np.linalg.norm(a["pos_ned"][k] - first) < 1.0 + 0.15  # switched near the first (one tick)
    assert np.linalg.norm(a["pos_ned"][:k] - first, axis=1).min() > 0.5  # without stopping there
    assert np.linalg.norm(a["pos_ned"][-1] - np.array([6.0, 6.0, -5.0])) < 0.1


def test_heading_is_held_at_the_commanded_value():
    core = FlightCore(CoreConfig(plan_deadline=None))
    core.set_target(ned_to_zup(np.array([3.0, 0.0, -5.0])), heading=np.radians(60))
    vehicle = _vehicle(4)
    fly(core, vehicle, 4.0)
    from protocol.frames import quat_to_rot, rot_ned_to_zup
    assert heading_of(rot_ned_to_zup(quat_to_rot(vehicle.plant.state.quat))) == pytest.approx(
        np.radians(60), abs=0.02)


def _estimate(t=0.0, pos=(0, 0, 5), vel=(0, 0, 0)):
    return Estimate(t, np.array(pos, float), np.array(vel, float), np.eye(3))


@pytest.mark.parametrize("estimate,reason", [
    (None, "no estimate"),
    (_estimate(pos=(np.nan, 0, 5)), "non-finite"),
    (_estimate(t=-1.0), "stale"),
])
def test_bad_estimates_command_level_hover(estimate, reason):
    core = FlightCore()
    core.set_target(np.array([1.0, 0.0, 5.0]))
    core.step(_estimate(t=-0.01, pos=(0.0, 0.0, 5.0)), -0.01)  # a good attitude seen before
    out = core.step(estimate, 0.0)
    assert out.mode == CoreMode.FAILSAFE and reason in str(out.failsafe)
    assert out.command.thrust == pytest.approx(core.config.limits.g)
    np.testing.assert_allclose(out.command.rates, 0.0, atol=1e-12)  # level already: no rotation


def test_failsafe_levels_a_tilted_vehicle():
    core = FlightCore()
    core.set_target(np.array([1.0, 0.0, 5.0]))
    c, s = np.cos(0.3), np.sin(0.3)
    tilted = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # pitched about body y
    core.step(Estimate(0.0, np.zeros(3), np.zeros(3), tilted), 0.0)
    out = core.step(None, 0.01)
    assert out.command.rates[1] < 0 and abs(out.command.rates[0]) < 1e-9  # turns back toward level


def test_a_plan_failing_verification_is_not_flown():
    core = FlightCore()
    core.generator = Generator(VehicleLimits(a_max=40.0, omega_xy_max=30.0))  # beyond the core's limits
    core.set_target(np.array([10.0, 0.0, 5.0]))
    out = core.step(_estimate(), 0.0)
    assert out.mode == CoreMode.FAILSAFE and out.failsafe.reason == FailsafeReason.UNVERIFIED


def test_geofence_rejects_targets_outside_and_keeps_the_old_one():
    core = FlightCore(geofence=Geofence(np.array([-5.0, -5.0, 0.0]), np.array([5.0, 5.0, 10.0])))
    core.set_target(np.array([1.0, 1.0, 2.0]))
    with pytest.raises(GeofenceError, match="outside the geofence"):
        core.set_mission([np.array([2.0, 0.0, 2.0]), np.array([6.0, 0.0, 2.0])])
    np.testing.assert_allclose(core.target, [1.0, 1.0, 2.0])


@pytest.mark.parametrize("bad", [dict(latency=-0.01), dict(horizon=0.0), dict(stale_after=float("nan")),
                                 dict(max_speed=0.0)])
def test_bad_config_is_rejected(bad):
    with pytest.raises(ValueError):
        CoreConfig(**bad)


def _peak_speed_and_arrival(target_ned, max_speed, duration=25.0):
    core = FlightCore(CoreConfig(max_speed=max_speed, plan_deadline=None))
    core.set_target(ned_to_zup(target_ned))
    a = fly(core, _vehicle(0), duration).arrays()
    err = np.linalg.norm(a["pos_ned"] - np.asarray(target_ned), axis=1)
    speed = np.linalg.norm(a["vel_ned"], axis=1)
    return speed.max(), bool(np.any((err < 0.1) & (speed < 0.1)))


@pytest.mark.parametrize("target_ned", [(90.0, 0.0, -5.0), (60.0, 60.0, -45.0), (0.0, 0.0, -45.0)])
def test_the_speed_limit_bounds_long_moves_which_still_arrive(target_ned):
    """Issue 18: a far target was flown at 24.8 m/s. With max_speed 8 m/s the speed stays below it
    (the look-ahead point is conservative: about 6 m/s in cruise) and the target is reached."""
    peak, arrived = _peak_speed_and_arrival(target_ned, 8.0)
    assert peak <= 8.0 and arrived, (peak, arrived)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_climb_brakes_as_planned_with_px4s_default_mixer(seed):
    """4 m up arrives within 1.1x its first plan with PX4's default MC_AIRMODE 0. With a mixer
    which raises the thrust at low thrust to keep the roll and pitch torques (airmode 2, the
    SITL's default until 2026-12-25), the braking slipped on one seed of these three (0.93,
    1.21, 0.94x)."""
    f = fly_goto(FlightCore(CoreConfig(plan_deadline=None)), _vehicle(seed, airmode=AIRMODE_DISABLED),
                 (0.0, 0.0, -9.0), duration=5.0, hold=1.0)
    assert f.arrival_ratio <= 1.1, f


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_beside_px4s_default_mixer_the_daemons_verified_flies_the_goto_and_the_climb_sooner_than_split(seed):
    """What ``[planner] jerk_bound = "auto"`` flies beside MC_AIRMODE 0 (``verified``), against
    ``split``: the goto within 1.25x its first plan as the default law, holding as still, and
    both moves sooner (4 m up 1.56-1.66 s against 1.66-1.73 s; against its shorter first plan,
    1.10-1.11x)."""
    from service.daemon import ServiceConfig

    auto = dataclasses.replace(ServiceConfig(jerk_bound_auto=True).core_beside(AIRMODE_DISABLED), plan_deadline=None)
    assert auto.planner.jerk_bound.value == "verified"
    flown = {}
    for name, config in (("auto", auto), ("split", CoreConfig(plan_deadline=None))):
        goto = fly_goto(FlightCore(config), _vehicle(seed, airmode=AIRMODE_DISABLED), TARGET_NED, hold=3.0)
        assert goto.arrival <= 1.25 * goto.first_plan, (name, goto)
        assert goto.max_error < 0.1 and goto.rms_speed < 0.02, (name, goto)
        climb = fly_goto(FlightCore(config), _vehicle(seed, airmode=AIRMODE_DISABLED), (0.0, 0.0, -9.0),
                         duration=5.0, hold=1.0)
        flown[name] = (goto.arrival, climb.arrival)
    assert flown["auto"][0] < flown["split"][0] and flown["auto"][1] < flown["split"][1], flown


def test_a_move_the_speed_limit_does_not_bind_is_planned_to_the_target_itself():
    """10 m north and 3 m up peaks at 9 m/s. The look-ahead point, shared by direction, would
    have cut the vertical part at 2.3 m, and the first plan would not have been the move's."""
    firsts = {}
    for max_speed in (15.0, 5.0):
        core = FlightCore(CoreConfig(max_speed=max_speed, plan_deadline=None))
        core.set_target(np.array([10.0, 0.0, 8.0]))
        out = core.step(Estimate(0.0, np.array([0.0, 0.0, 5.0]), np.zeros(3), np.eye(3)), 0.0)
        firsts[max_speed] = out.plan
    np.testing.assert_array_equal(firsts[15.0].target, [10.0, 0.0, 8.0])
    assert firsts[15.0].speed_bound <= 15.0
    assert np.linalg.norm(firsts[5.0].target - [0.0, 0.0, 5.0]) < 8.0  # the look-ahead point


def test_without_the_speed_limit_a_far_target_is_flown_fast():
    peak, _ = _peak_speed_and_arrival((90.0, 0.0, -5.0), None, duration=8.0)
    assert peak > 20.0


def test_fast_time_is_reproducible_with_a_budget_in_evaluations_only():
    """Issue 17: the 1 ms wall-clock deadline made the same seed fly different plans. With the
    budget in plan evaluations alone, two flights of one seed are identical to the bit."""
    config = CoreConfig(plan_deadline=None)
    runs = []
    for _ in range(2):
        core = FlightCore(config)
        core.set_target(ned_to_zup(TARGET_NED))
        runs.append(fly(core, _vehicle(1), 3.0).arrays())
    for key in ("pos_ned", "rates", "thrust"):
        assert np.array_equal(runs[0][key], runs[1][key]), key
