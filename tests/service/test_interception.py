"""The interception mission in fast time (issue 13): thrown balls met mid-flight by the SITL
vehicle, the interception replanned every tick from the tracker's latest prediction."""

import math
from dataclasses import replace

import numpy as np
import pytest

from protocol.frames import ned_to_zup
from service.core import Estimate, FlightCore
from service.daemon import ServiceConfig
from service.fasttime import fly
from service.interception import AT_ONCE, InterceptRunner, Phase, fly_throws
from sitl.ball import BallConfig
from sitl.vehicle import SimVehicle, VehicleConfig

START = (0.0, 0.0, -3.0)


def throws(count: int, seed: int, **ball):
    vehicle = SimVehicle.hovering(VehicleConfig(seed=seed, ball=BallConfig(throws=count, seed=seed, **ball)),
                                  pos_ned=START)
    config = ServiceConfig()
    runners = []

    def runner():
        core = FlightCore(replace(config.core, plan_deadline=None), config.geofence())
        core.set_target(ned_to_zup(START))
        runners.append(InterceptRunner(core, AT_ONCE))
        return runners[-1]
    return fly_throws(runner, vehicle, count), runners, vehicle


def test_feasible_throws_are_met_within_5_cm_as_the_prediction_moves():
    results, runners, vehicle = throws(3, seed=3)
    feasible = [r for r in results if r["feasible"]]
    assert len(feasible) >= 2, results
    hits = [r for r in feasible if r["miss_m"] < 0.05]
    assert len(hits) >= len(feasible) - 1, [r["miss_m"] for r in feasible]
    assert max(r["q_hat_shift_m"] for r in feasible) > 0.05  # the prediction moved, and was met
    # Then at rest, inside the geofence.
    assert np.linalg.norm(vehicle.plant.state.vel) < 0.2 and -vehicle.plant.state.pos[2] > 0.3


def test_fast_time_throws_are_reproducible_for_a_seed():
    """Without the wall clock (the choice at once, the core's budget in evaluations only), the
    same seed flies the same throw bit for bit."""
    first, second = throws(1, seed=5)[0], throws(1, seed=5)[0]
    assert first[0]["feasible"]
    for key in ("miss_m", "t_hat_after_release_s", "q_hat_shift_m", "closest_m", "feasible_candidates"):
        assert first[0][key] == second[0][key], key


def test_a_ball_out_of_reach_is_never_chased():
    """Thrown away from the vehicle: no feasible interception, and the vehicle holds."""
    results, runners, vehicle = throws(1, seed=0, azimuth_deg=0.0, azimuth_std_deg=0.0)
    assert results[0]["feasible"] is False and runners[0].phase is Phase.INFEASIBLE
    assert results[0]["feasible_candidates"] == 0 < results[0]["candidates"]
    assert np.linalg.norm(vehicle.plant.state.pos - START) < 0.1
    assert math.isnan(results[0]["miss_m"])


def test_a_ball_below_the_floor_is_no_candidate_and_nothing_breaks():
    config = ServiceConfig()
    core = FlightCore(config.core, config.geofence())
    core.set_target(ned_to_zup(START))
    runner = InterceptRunner(core)
    vehicle = SimVehicle.hovering(VehicleConfig(), pos_ned=START)
    for k in range(40):  # rolling on the ground 0.2 m below the prediction's floor
        runner.sighting(k * 0.005, k * 0.005, 1, np.array([2.0 - 0.01 * k, 0.0, -0.2]))
    est = vehicle.estimate()
    out = runner.step(Estimate.from_ned(0.2, est.pos, est.vel, est.quat, est.rates), 0.2)
    assert runner.phase is Phase.WAITING and np.all(np.isfinite(out.command.rates))


def test_the_choice_of_t_hat_is_the_same_spread_over_ticks_as_at_once():
    """:class:`CandidateSearch` with no budget tries one candidate per call; with all the time
    it needs, every one in one call: the same feasible times, the same t̂."""
    from service.planning.generator import InitialState
    from service.interception import CandidateSearch, InterceptMissionSettings
    from service.planning.decoupling import VehicleLimits

    times = np.linspace(0.0, 1.4, 141)  # a ball falling past 1 m north of the hover, z-up
    points = np.column_stack([4.0 - 3.0 * times, 0.3 * times, 1.5 + 7.0 * times - 4.9 * times ** 2])
    state = InitialState(np.array([0.0, 0.0, 3.0]), np.zeros(3), np.zeros(3))
    settings = InterceptMissionSettings()

    def search():
        return CandidateSearch(VehicleLimits(), None, settings, state, 0.02, times, points)

    at_once, one_by_one = search(), search()
    at_once.advance(math.inf)
    calls = 0
    while not one_by_one.done:
        one_by_one.advance(0.0)
        calls += 1
    assert at_once.done and calls == len(one_by_one.times) > 20
    assert at_once.feasible_times == one_by_one.feasible_times and 3 <= len(at_once.feasible_times) < calls
    assert at_once.choice().t_hat == one_by_one.choice().t_hat == pytest.approx(np.mean(at_once.feasible_times))
    chosen = at_once.choice()
    assert chosen.interception.t_hat == pytest.approx(chosen.t_hat - 0.02, abs=settings.candidate_step)


def test_the_ticks_carry_the_candidates_the_chosen_and_each_replan():
    """What the daemon publishes on zenoh ``plan``: in the tick t̂ is chosen, every feasible
    candidate and the chosen one; after it, each tick's replan, the plan it flies."""
    vehicle = SimVehicle.hovering(VehicleConfig(seed=3, ball=BallConfig(throws=1, seed=3)), pos_ned=START)
    config = ServiceConfig()
    core = FlightCore(config.core, config.geofence())
    core.set_target(ned_to_zup(START))
    runner = InterceptRunner(core)
    outs = []
    fly(runner, vehicle, vehicle.config.ball.first_throw + 2.0, on_tick=lambda t, out: outs.append(out) and False,
        on_sighting=runner.sighting)
    weighed = [out.interceptions for out in outs if out.interceptions and out.interceptions[0][0] != "replan"]
    assert len(weighed) == 1  # and in that tick the first replan flown
    roles = [role for role, _ in weighed[0]]
    assert roles == ["candidate"] * runner.record.feasible_candidates + ["chosen", "replan"]
    assert runner.record.choice_ticks >= 1 and weighed[0][-2][1] is runner.record.chosen
    replans = [out for out in outs if out.interceptions and out.interceptions[-1][0] == "replan"]
    assert len(replans) == len(runner.record.replans) > 10
    assert all(out.plan is out.interceptions[-1][1].plan for out in replans)


def test_the_plot_shows_a_throw(tmp_path):
    from service.plots import plot_interception

    results, runners, _ = throws(1, seed=3)
    record = runners[0].record
    assert record.feasible and record.replans and len(record.flown_ned) > 50 and len(record.ball_ned) > 100
    path = tmp_path / "throw.png"
    plot_interception(record, str(path), "throw 1")
    assert path.stat().st_size > 20_000
