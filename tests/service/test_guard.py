"""The limit-cycle guard (issue 17): on an airframe the law's lags were not set for, the hold's
limit cycle is softened away within seconds; on the default airframe the guard never acts. And
the default law holds on the micro airframe without it."""

import dataclasses
import math

import numpy as np
import pytest

from protocol.frames import ned_to_zup
from service.control.guard import GuardSettings, LimitCycleGuard, Verdict
from service.core import CoreConfig, FlightCore
from service.fasttime import fly
from service.planning.decoupling import VehicleLimits
from sitl.airframes import PROFILES
from sitl.vehicle import SimVehicle, VehicleConfig

TARGET_NED = np.array([3.0, 0.0, -6.0])


def _oscillating(guard, start, seconds, distance=0.1, amplitude=5.0, cycle_speed=0.2, drift=0.0):
    """5 Hz rates of ``amplitude`` with a velocity of ``cycle_speed`` back and forth plus a steady
    ``drift`` [m/s] (an arrival's)."""
    verdicts = []
    for k in range(int(seconds * 100)):
        t = start + k * 0.01
        phase = math.sin(2 * math.pi * 5 * t)
        velocity = np.array([drift + cycle_speed * math.cos(2 * math.pi * 5 * t), 0.0, 0.0])
        verdicts.append(guard.update(t, distance, velocity, np.array([amplitude * phase, 0, 0])))
    return [v for v in verdicts if v is not None]


def test_the_guard_softens_then_gives_up_and_ignores_what_is_far_calm_or_arriving():
    def guard():
        return LimitCycleGuard(GuardSettings(), horizon=0.08)

    assert _oscillating(guard(), 0.0, 3.0, distance=2.0) == []  # far from the target: manoeuvring
    assert _oscillating(guard(), 0.0, 3.0, drift=0.3) == []  # busy rates, going one way: arriving
    assert _oscillating(guard(), 0.0, 3.0, amplitude=0.5) == []  # near, calm: a good hold
    cycling = guard()
    verdicts = _oscillating(cycling, 6.0, 4.0)
    assert verdicts[:3] == [Verdict.SOFTENED] * 3 and cycling.horizon == pytest.approx(0.24)
    assert set(verdicts[3:]) == {Verdict.GAVE_UP}


def test_a_fast_cycle_is_caught_too():
    """The heavy profile's cycle over UDP ran at 0.58 m/s RMS; the guard that took speeds above
    0.6 m/s for an arrival never saw it."""
    guard = LimitCycleGuard(GuardSettings(), horizon=0.08)
    assert _oscillating(guard, 0.0, 1.5, cycle_speed=1.2)[:1] == [Verdict.SOFTENED]


def _fly(profile_name, seed=0, duration=10.0, **core_settings):
    profile = PROFILES[profile_name]
    config = profile.apply(VehicleConfig(seed=seed, plant=dataclasses.replace(VehicleConfig().plant, seed=seed)))
    a_min, a_max = profile.planner_thrust()
    limits = VehicleLimits(a_min=a_min, a_max=a_max, omega_xy_max=8.0, omega_z_max=3.0)
    # The default law, limits with the usual margins; planning budgeted in evaluations only, so the
    # flight does not depend on how busy the machine is (see test_core: reproducible for a seed).
    core = FlightCore(CoreConfig(limits=limits, plan_deadline=None, **core_settings))
    core.set_target(ned_to_zup(TARGET_NED))
    softened: list[float] = []

    def watch(t, out):
        if not softened or core.guard.horizon != softened[-1][1]:
            softened.append((t, core.guard.horizon))

    log = fly(core, SimVehicle.hovering(config, (0.0, 0.0, -5.0)), duration, on_tick=watch).arrays()
    return core, log, softened[1:]


def _hold(log, seconds=2.0):
    """RMS speed, max error and RMS commanded rates over the last ``seconds``."""
    late = log["t"] > log["t"][-1] - seconds
    speed = np.linalg.norm(log["vel_ned"][late], axis=1)
    error = np.linalg.norm(log["pos_ned"][late] - TARGET_NED, axis=1)
    rates = np.linalg.norm(log["rates"][late], axis=1)
    return np.sqrt(np.mean(speed ** 2)), error.max(), np.sqrt(np.mean(rates ** 2))


# The lags of the sum recipe (rate loop + motors, 20 + 72 ms): without the guard this vehicle
# circles the target at about 0.2 m/s RMS with 5.5 rad/s RMS rates for as long as it flies.
MISTUNED = {"rate_lag": 0.077, "thrust_lag": 0.077}


def test_on_the_micro_airframe_a_mistuned_laws_limit_cycle_is_softened_and_the_flight_ends_at_rest():
    core, log, softened = _fly("micro", **MISTUNED)
    assert softened, "the guard never acted"
    assert softened[-1][0] - softened[0][0] <= 3.0, softened  # no cycle survives 3 s of softening
    rms_speed, max_error, _ = _hold(log)
    assert rms_speed < 0.05 and max_error < 0.1
    assert "failsafe" not in set(log["mode"])


def test_the_default_law_holds_on_the_micro_airframe_without_the_guard():
    """The attitude setpoint is built on the attitude projected to its arrival. Built on the one
    a rate lag later (the plan's start) it over-turned by about K_p * rate_lag (1.3x here), and
    this vehicle circled at 0.25 m/s RMS and 5.3 rad/s RMS rates."""
    core, log, _ = _fly("micro", guard=GuardSettings(rates_rms=1e9))
    rms_speed, max_error, rms_rates = _hold(log)
    assert rms_speed < 0.05 and max_error < 0.1 and rms_rates < 1.5, (rms_speed, max_error, rms_rates)


def test_on_the_default_airframe_the_guard_never_acts():
    core, _, softened = _fly("default")
    assert softened == [] and core.guard.horizon == CoreConfig().horizon
