"""``skylap identify`` (issue 17) in fast time on each SITL airframe profile: the parameters it
finds against the profile's true ones, the flight with the settings it derives, and the margins."""

import dataclasses
import functools
import json
import math
import tomllib

import numpy as np
import pytest

from protocol.frames import ned_to_zup
from service.cli import main
from service.config import service_config
from service.control.setpoint import SetpointSettings
from service.core import CoreConfig, FlightCore
from service.fasttime import fly, fly_goto
from service.identify.excitation import ExcitationSettings, Excitation, fly_in_fast_time
from service.identify.fit import RateLoop, identify
from service.identify.margins import MIN_GAIN_MARGIN_DB, derive, margins, planned_rate_limit, shortest_horizon
from service.planning.decoupling import VehicleLimits
from sitl.airframes import PROFILES, true_parameters
from sitl.vehicle import SimVehicle, VehicleConfig

TARGET_NED = (3.0, 0.0, -6.0)
WELL_IDENTIFIED = ("delay", "natural_freq", "damping", "thrust_at_full", "motor_tau")
GAIN = SetpointSettings().gains[0]  #: the attitude loop's gain the default setpoints fly with
OMEGA_XY_MAX = 8.0  #: [rad/s] the planner's rate limit before the identification


def _vehicle_config(profile, seed, **plant):
    base = VehicleConfig(seed=seed, rate_noise=0.02,
                         plant=dataclasses.replace(VehicleConfig().plant, seed=seed, **plant))
    return PROFILES[profile].apply(base)


def _core_config(profile, derived=None, **settings):
    """The planner limits with the default margins for ``profile``; ``derived``'s tables on top."""
    a_min, a_max = PROFILES[profile].planner_thrust()
    limits = VehicleLimits(a_min=a_min, a_max=a_max, omega_xy_max=OMEGA_XY_MAX, omega_z_max=3.0)
    if derived is not None:
        tables = derived.tables()
        limits, settings = dataclasses.replace(limits, **tables["limits"]), {**tables["core"], **settings}
    return CoreConfig(limits=limits, plan_deadline=None, **settings)


@functools.lru_cache(maxsize=None)
def _identify(profile, seed, belief=None, gust_std=None):
    """The fast-time identification flight and its fit (deterministic for its arguments, so the
    tests that look at the same flight share it within a worker)."""
    plant = {} if gust_std is None else {"gust_std": gust_std}
    vc = _vehicle_config(profile, seed, **plant)
    flight = fly_in_fast_time(FlightCore(_core_config(profile)), SimVehicle.hovering(vc, (0, 0, -5)),
                              belief or vc.thrust_at_full)
    assert flight.aborted is None
    return vc, identify(flight.recording)


def _relative_errors(ident, vc, keys):
    true = true_parameters(vc)
    return {k: getattr(ident, k).value / true[k] - 1 for k in keys}


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("profile", list(PROFILES))
def test_identified_within_15_percent_and_the_derived_settings_arrive_and_hold(profile, seed):
    vc, ident = _identify(profile, seed)
    errors = _relative_errors(ident, vc, WELL_IDENTIFIED)
    assert max(abs(e) for e in errors.values()) < 0.15, errors
    settings = derive(ident, GAIN, OMEGA_XY_MAX)
    assert settings.margins.gain_db >= MIN_GAIN_MARGIN_DB
    core = FlightCore(_core_config(profile, settings))
    f = fly_goto(core, SimVehicle.hovering(vc, (0, 0, -5)), TARGET_NED, thrust_at_full=settings.thrust_at_full)
    assert f.rms_speed < 0.05 and f.rms_rates < 1.5 and f.max_error < 0.1, f
    assert f.arrival_ratio <= 1.25, f


def test_the_derived_horizon_is_no_faster_than_the_delay_allows_and_a_climb_holds():
    """The heavy airframe's margins hold at 80 ms, yet a 2 m climb with it wobbled at 5 rad/s and
    never arrived; the horizon keeps 45 deg of phase margin without the projection's help."""
    vc, ident = _identify("heavy", 0)
    settings = derive(ident, GAIN, OMEGA_XY_MAX)
    assert settings.horizon >= shortest_horizon(settings.latency, settings.rate_lag) > 0.08
    core = FlightCore(_core_config("heavy", settings))
    f = fly_goto(core, SimVehicle.hovering(vc, (0, 0, -5)), (0.0, 0.0, -7.0), thrust_at_full=settings.thrust_at_full)
    assert f.arrival_ratio <= 1.25 and f.rms_speed < 0.05 and f.rms_rates < 1.5, f


def test_on_heavy_the_planned_rates_follow_the_delay_and_the_hold_settles_from_the_arrival():
    """At 8 rad/s the plans' final braking outlasted the stop on heavy (D = 91 ms): over the 3 s
    after the arrival, 0.058 m/s RMS on this seed; planned at 0.4 rad / D, within 0.05."""
    vc, ident = _identify("heavy", 1)
    settings = derive(ident, GAIN, OMEGA_XY_MAX)
    assert settings.omega_xy_max == pytest.approx(planned_rate_limit(settings.latency, settings.rate_lag))
    assert settings.omega_xy_max < 5.0
    target = np.array([3.0, 0.0, -5.0])
    core = FlightCore(_core_config("heavy", settings))
    core.set_target(ned_to_zup(target))
    log = fly(core, SimVehicle.hovering(vc, (0, 0, -4)), 6.0, thrust_at_full=settings.thrust_at_full).arrays()
    error = np.linalg.norm(log["pos_ned"] - target, axis=1)
    speed = np.linalg.norm(log["vel_ned"], axis=1)
    arrived = log["t"][np.flatnonzero((error < 0.1) & (speed < 0.1))[0]]
    after = (log["t"] >= arrived) & (log["t"] < arrived + 3.0)
    assert np.sqrt(np.mean(speed[after] ** 2)) < 0.05 and error[after].max() < 0.1


@pytest.mark.parametrize("seed", [0, 1])
def test_the_drag_intervals_cover_the_truth_where_the_split_is_uncertain(seed):
    """On micro the split between linear and quadratic drag is poorly determined: on seed 1 the
    linear drag is 9.4 % off, and the plain least-squares intervals (independent residuals)
    claimed ±4.8 % (and ±1.9 % on a body drag 3.1 % off); the cluster-robust ones are 25-35 %
    wide and cover the truth."""
    vc, ident = _identify("micro", seed)
    true = true_parameters(vc)
    for key in ("rotor_drag", "body_drag", "delay", "motor_tau"):
        found = getattr(ident, key)
        assert abs(found.value - true[key]) <= found.ci95, (key, found, true[key])


def test_drag_is_found_in_still_air():
    """With gusts the linear drag is off by up to about 30 % (the gusts are unmeasured wind);
    in still air the model is right to within 15 %."""
    for profile in ("default", "micro"):
        vc, ident = _identify(profile, 0, gust_std=0.0)
        errors = _relative_errors(ident, vc, ("rotor_drag", "body_drag"))
        assert max(abs(e) for e in errors.values()) < 0.15, (profile, errors)


def test_a_wrong_thrust_at_full_is_measured_not_echoed():
    vc, ident = _identify("micro", 0, belief=1.1 * PROFILES["micro"].airframe.a_max)
    assert ident.thrust_at_full.value == pytest.approx(vc.thrust_at_full, rel=0.02)


def test_the_experiments_stay_in_the_box_and_end_where_they_started():
    vc = _vehicle_config("default", 0)
    vehicle = SimVehicle.hovering(vc, (0, 0, -5))
    settings = ExcitationSettings(rounds=2, box=2.5)
    flight = fly_in_fast_time(FlightCore(_core_config("default")), vehicle, vc.thrust_at_full, settings)
    positions = flight.recording.samples[:, 1:4]
    assert np.linalg.norm(positions - positions[0], axis=1).max() < settings.box + 0.5
    assert [p for _, p in flight.recording.phases].count("tilt and coast") == 2
    assert flight.done and flight.aborted is None


def test_an_excitation_beyond_twice_the_box_commands_the_failsafe():
    vc = _vehicle_config("default", 0)
    flight = fly_in_fast_time(FlightCore(_core_config("default")), SimVehicle.hovering(vc, (0, 0, -5)),
                              vc.thrust_at_full, ExcitationSettings(rounds=1, box=0.1))
    assert "beyond twice" in flight.aborted


def test_margins_of_a_perfect_model_and_of_the_default_law_on_every_profile():
    # The vehicle is the modelled delay exactly: L = 1 / (h s), 90 deg of phase margin, no
    # -180 deg crossing, and |1 + L| >= 1.
    perfect = RateLoop(delay=0.075, natural_freq=1e6, damping=1.0)
    m = margins(perfect, 0.075, 0.0, 0.08)
    assert m.gain_db == math.inf and m.phase_deg == pytest.approx(90, abs=1) and m.modulus == pytest.approx(1, abs=0.01)
    # Issue 17: the default configuration keeps at least 6 dB on every SITL profile, with the
    # default attitude setpoints and with rate setpoints.
    cfg = CoreConfig()
    for profile in PROFILES:
        true = true_parameters(_vehicle_config(profile, 0))
        loop = RateLoop(true["delay"], true["natural_freq"], true["damping"])
        for gain in (GAIN, 0.0):
            assert margins(loop, cfg.latency, cfg.rate_lag, cfg.horizon, gain).gain_db >= 6.0, (profile, gain)


def test_cli_writes_a_configuration_the_service_loads(tmp_path, capsys):
    """With the thrust_at_full ``skylap sitl --airframe heavy`` prints, and a base configuration
    whose tables the output keeps."""
    base, out = tmp_path / "base.toml", tmp_path / "identified.toml"
    base.write_text(f"[service]\nthrust_at_full = {PROFILES['heavy'].airframe.a_max:.2f}\nrate_hz = 80\n"
                    "[limits]\na_max = 22.0\n")
    assert main(["identify", "--fast-time", "--airframe", "heavy", "--rounds", "2", "--config", str(base),
                 "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["identified"]["delay"]["value"] == pytest.approx(0.05, rel=0.15)
    config = service_config(str(out), {})
    assert config.thrust_at_full == pytest.approx(PROFILES["heavy"].airframe.a_max, rel=0.05)
    assert config.core.rate_lag == pytest.approx(0.04, rel=0.15)
    assert tomllib.loads(out.read_text())["core"]["latency"] == config.core.latency
    assert config.rate_hz == 80 and config.core.limits.a_max == 22.0


def test_cli_rejects_a_bad_airframe_and_an_unwritable_output(tmp_path, capsys):
    assert main(["identify", "--fast-time", "--airframe", "huge"]) == 2
    assert "--airframe" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit:  # argparse's own error, before anything flies
        main(["identify", "--fast-time", "--out", str(tmp_path / "no" / "x.toml")])
    assert exit.value.code == 2 and "--out" in capsys.readouterr().err


def test_no_body_rates_stops_the_flight_with_a_clear_reason():
    from service.core import Estimate

    excitation = Excitation(FlightCore(_core_config("default")), 20.0)
    out = excitation.step(Estimate(0.0, np.array([0.0, 0.0, 5.0]), np.zeros(3), np.eye(3)), 0.0)
    assert excitation.done and "no body rates" in excitation.aborted
    assert out.mode.value != "track"  # the core holds; no experiment is flown
