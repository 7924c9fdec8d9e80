"""Learning laps in fast time against the SITL vehicle (drag, motor lag, latency, noise, loss)."""

import dataclasses
import json
import subprocess
import sys

import numpy as np

from service.control.position import TrackingGains
from service.core import CoreConfig
from service.laps import (LapKind, LapRunner, LapSettings, LearningSetup, build_learner, repeatability,
                          repeatability_statistics)
from service.fasttime import fly
from sitl.vehicle import SimVehicle, VehicleConfig

REPRODUCIBLE = CoreConfig(plan_deadline=None)  #: the approach's plans without a wall-clock budget


def _run(setup, settings, seed=0):
    gains = TrackingGains()
    mission, ilc = build_learner(setup, gains, np.array([0.0, 0.0, 5.0]))
    runner = LapRunner(mission, ilc, settings, gains, REPRODUCIBLE)
    config = VehicleConfig(seed=seed, plant=dataclasses.replace(VehicleConfig().plant, seed=seed))
    vehicle = SimVehicle.hovering(config, (0.0, 0.0, -5.0))
    laps = settings.laps * (settings.settle_laps + settings.measure_laps) + settings.repeatability + 3
    fly(runner, vehicle, 15.0 + laps * mission.nominal_period / setup.speed,
        on_tick=lambda t, out: runner.done)
    return runner, mission, vehicle


def test_figure_eight_at_0_7_learns_to_the_repeatability_limit_without_drift():
    """Paper IV Sec. 4.3 with the default settings (order 10, full model, schedule (38))."""
    runner, mission, _ = _run(LearningSetup(), LapSettings(laps=10, repeatability=5))
    assert runner.aborted is None and runner.done
    learnt = [r.rms_m for r in runner.results if r.kind is LapKind.LEARNING]
    frozen = [r.rms_m for r in runner.results if r.kind is LapKind.FROZEN]
    assert len(learnt) == 10 and len(frozen) == 5
    assert learnt[0] > 1.0  # the first lap flies no correction: about 1.4 m RMS
    limit = repeatability(runner.results, mission.nominal_period)
    assert 0.003 < limit < 0.03
    assert np.mean(frozen) <= 1.5 * limit, (np.mean(frozen), limit)  # after 10 learning laps
    for i in range(4, 10):  # laps 5..10 against the best lap before each
        assert learnt[i] <= 1.3 * min(learnt[:i]), (i, learnt)


def test_measured_steps_learn_the_figure_eight_to_within_1_25x_of_the_limit_over_15_laps():
    """Issue 16: ``fly lap``'s default steps (Eq. (32) from the noise measured between the 2
    laps of each iteration), the limit over 15 frozen laps as the thesis took it, with its
    95 % interval."""
    runner, mission, _ = _run(LearningSetup(step="measured"), LapSettings(laps=10, repeatability=15))
    assert runner.aborted is None and runner.done
    frozen = [r.rms_m for r in runner.results if r.kind is LapKind.FROZEN]
    assert len(frozen) == 15
    limit = repeatability_statistics(runner.results, mission.nominal_period)
    assert limit.laps == 15 and 0.003 < limit.low < limit.mean < limit.high < 0.03
    assert np.mean(frozen) <= 1.25 * limit.mean, (np.mean(frozen), limit)


def test_a_lap_beyond_the_error_bound_stops_learning_and_hovers():
    runner, _, vehicle = _run(LearningSetup(mission="circle", order=3),
                              LapSettings(laps=3, max_rms=0.5))
    assert runner.aborted and "beyond the bounds" in runner.aborted
    assert len(runner.results) == 1 and runner.results[0].rms_m > 0.5
    fly(runner, vehicle, 4.0)  # the replanning core stops the vehicle and holds it
    assert runner.done and np.linalg.norm(vehicle.plant.state.vel) < 0.1


def test_at_order_10_eq_11_diverges_where_the_full_model_converges():
    """Paper IV Fig. 6 conditions (lambda 0.8): Eq. (11)'s phase error at high harmonics (past 90
    degrees, see test_learning) made the thesis' N = 10 run crash; the richer closed loop, the
    remedy Sec. 2.3 names, converges."""
    settings = LapSettings(laps=5, measure_laps=1)
    simple, _, _ = _run(LearningSetup(model="simple", speed=0.8), settings)
    full, _, _ = _run(LearningSetup(model="full", speed=0.8), settings)
    rms_simple = [r.rms_m for r in simple.results]
    rms_full = [r.rms_m for r in full.results]
    assert rms_simple[-1] > 3 * min(rms_simple), rms_simple  # learning makes it worse
    assert rms_full[-1] < 0.1 and rms_full[-1] < rms_full[1] < rms_full[0], rms_full


def test_fly_lap_cli_fast_time_json_and_resume(tmp_path):
    store = tmp_path / "learning.json"
    args = [sys.executable, "-m", "service.cli", "fly", "lap", "circle", "--laps", "3", "--order", "4",
            "--fast-time", "--json", "--store", str(store), "--measure-laps", "1"]
    first = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr[-2000:]
    summary = json.loads(first.stdout.strip().splitlines()[-1])
    rms = [lap["rms_m"] for lap in summary["laps"]]
    assert len(rms) == 3 and rms[2] < rms[1] < rms[0] and summary["laps"][0]["speed"] == 0.7
    second = subprocess.run(args[:-4] + ["--laps", "1", "--json", "--store", str(store), "--measure-laps", "1"],
                            capture_output=True, text=True, timeout=300)
    assert "resumed at speed 0.7, iteration 3" in second.stderr
    resumed = json.loads(second.stdout.strip().splitlines()[-1])["laps"][0]["rms_m"]
    assert resumed < 0.5 * rms[0]  # flies the saved correction, not zero
    store.write_text(store.read_text()[:-30])  # corrupt it
    third = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert third.returncode == 2 and "--fresh" in third.stderr


def test_updates_made_in_the_background_land_later_and_a_failed_one_learns_nothing(caplog):
    """The daemon runs each update off its loop's thread (10-22 ms when constrained): here each
    one is held for 50 ticks. Until it lands the laps fly the old correction; then learning goes
    on as before. An update that raises is logged and changes nothing."""
    from concurrent.futures import Future

    gains = TrackingGains()
    mission, ilc = build_learner(LearningSetup(mission="circle", order=3), gains, np.array([0.0, 0.0, 5.0]))
    held, flown_while_held = [], []

    def background(job):
        future = Future()
        held.append([job, future, 0, ilc.coefficients.copy()])
        return future

    runner = LapRunner(mission, ilc, LapSettings(laps=5, measure_laps=1), gains, REPRODUCIBLE, background=background)

    def tick(t, out):
        for entry in held:
            job, future, ticks, before = entry
            if future.done():
                continue
            entry[2] += 1
            flown_while_held.append(np.array_equal(ilc.coefficients, before))
            if entry[2] == 50:
                if len(held) == 3:
                    future.set_exception(RuntimeError("solver crashed"))
                else:
                    future.set_result(job())
        return runner.done

    config = VehicleConfig(seed=0, plant=dataclasses.replace(VehicleConfig().plant, seed=0))
    fly(runner, SimVehicle.hovering(config, (0.0, 0.0, -5.0)), 90.0, on_tick=tick)
    rms = [r.rms_m for r in runner.results]
    assert runner.aborted is None and len(rms) == 5 and len(held) == 5
    assert all(flown_while_held)  # the old correction until each update landed
    assert ilc.iteration == 4  # five updates, one failed
    assert "learning update failed" in caplog.text
    assert rms[-1] < 0.2 * rms[0] and rms[1] < rms[0]
