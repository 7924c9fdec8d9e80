"""Per-segment time scaling (issue 16): the warped reference's derivatives are the chain rule's,
the lap time is the warp's, retiming slows only where the command needs it, and in flight the
lap leaves the thrust cap at the cost of a longer lap."""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from protocol.frames import GRAVITY
from service.control.position import TrackingGains
from service.core import CoreConfig
from service.fasttime import fly
from service.laps import LapKind, LapRunner, LapSettings, LearningSetup, build_learner
from service.learning.constrained import ConstrainedLearning, InputLimits
from service.learning.timing import Retiming, Warp
from sitl.vehicle import SimVehicle, VehicleConfig


def figure_eight():
    return build_learner(LearningSetup(speed=0.9, order=5), TrackingGains(), np.array([0.0, 0.0, 5.0]))[0]


def slowed(period, depth=0.2, at=0.3):
    """A smooth warp: w dips by ``depth`` around ``at`` of the lap."""
    phase = np.linspace(0.0, period, 200, endpoint=False)
    return Warp(period, 1.0 - depth * np.exp(-0.5 * ((phase / period - at) / 0.06) ** 2))


def test_the_warped_reference_is_the_chain_rule_of_the_flown_phase():
    """phi' = lambda w(phi), integrated; the reference r(phi(t)) differentiated numerically in
    time matches Warp.reference's velocity, acceleration and jerk."""
    mission, speed = figure_eight(), 0.9
    warp = slowed(mission.nominal_period)
    flown = solve_ivp(lambda t, p: [speed * warp.at(p[0])[0]], (0.0, 1.5), [0.2], rtol=1e-11, atol=1e-12,
                      dense_output=True)
    t, h = np.linspace(0.1, 1.4, 9), 1e-3
    position = [mission.sample(flown.sol(t + k * h)[0])[0] for k in (-2, -1, 0, 1, 2)]
    velocity = (position[3] - position[1]) / (2 * h)
    acceleration = (position[3] - 2 * position[2] + position[1]) / h**2
    jerk = (position[4] - 2 * position[3] + 2 * position[1] - position[0]) / (2 * h**3)
    phase = flown.sol(t)[0]
    _, vel, acc, jrk = mission.sample(phase)
    v, a, j = warp.reference(phase, speed, vel, acc, jrk)
    np.testing.assert_allclose(v, velocity, atol=1e-5)
    np.testing.assert_allclose(a, acceleration, atol=1e-3)
    np.testing.assert_allclose(j, jerk, atol=0.05 + 2e-3 * np.abs(jerk).max())
    # and the lap takes what the warp says
    lap = solve_ivp(lambda p, t: [1.0 / (speed * warp.at(p)[0])], (0.0, mission.nominal_period), [0.0],
                    rtol=1e-10, atol=1e-12)
    assert warp.lap_time(speed) == pytest.approx(lap.y[0, -1], rel=1e-3)
    assert warp.lap_time(speed) > mission.nominal_period / speed


def test_uniform_warp_is_paper_ivs_time_scaling():
    mission, speed = figure_eight(), 0.9
    warp = Warp(mission.nominal_period)
    phase = np.linspace(0.0, mission.nominal_period, 50)
    _, vel, acc, jerk = mission.sample(phase)
    for got, want in zip(warp.reference(phase, speed, vel, acc, jerk), (vel * speed, acc * speed**2, jerk * speed**3)):
        np.testing.assert_allclose(got, want, atol=1e-12)
    assert warp.lap_time(speed) == pytest.approx(mission.nominal_period / speed)


def test_retiming_slows_only_where_the_command_is_beyond_the_limit():
    period, cap = 3.285, 18.5
    phase = np.linspace(0.0, period, 200, endpoint=False)
    acceleration = np.zeros((200, 3))
    acceleration[:, 0] = 8.0
    over = np.abs(phase / period - 0.5) < 0.05
    acceleration[over, 0] = 17.0  # |a + g| = 19.6 there
    settings = Retiming(step=0.05, spread=0.05)
    warp = Warp(period).retimed(acceleration, cap, settings)
    s = warp.w**2  # the acceleration scales as w^2
    thrust = np.linalg.norm(s[:, None] * acceleration + [0.0, 0.0, GRAVITY], axis=1)
    assert thrust[over].max() <= cap + 1e-9  # the points beyond the limit are brought to it
    assert warp.w.min() >= 1.0 - settings.step - 1e-12  # by at most one step per update
    far = np.abs(phase / period - 0.5) > 0.05 + 2 * settings.spread
    np.testing.assert_array_equal(warp.w[far], 1.0)  # and nowhere else
    assert np.all(warp.w <= 1.0)
    # repeated against a limit no point meets, it stops at the floor
    for _ in range(40):
        warp = warp.retimed(acceleration, 10.0, settings)
    assert warp.w.min() == pytest.approx(settings.floor)
    with pytest.raises(ValueError, match="hover"):
        warp.retimed(acceleration, 9.0, settings)


def test_bad_retiming_settings_and_retiming_without_the_constrained_update_are_errors():
    with pytest.raises(ValueError):
        Retiming(floor=0.0)
    with pytest.raises(ValueError):
        Retiming(spread=0.7)
    mission, ilc = build_learner(LearningSetup(), TrackingGains(), np.zeros(3))
    with pytest.raises(ValueError, match="constrained"):
        LapRunner(mission, ilc, retiming=Retiming())


def test_in_flight_the_retimed_lap_leaves_the_thrust_cap():
    """The figure-eight at lambda 0.95 from zero, constrained, in fast time: its first laps sit at
    the thrust cap over 5 % of the time; retimed, the last laps are under the cap 99 % of the
    time, the error is still learnt down, and the lap is longer than T / lambda."""
    gains = TrackingGains()
    mission, ilc = build_learner(LearningSetup(speed=0.95, order=5), gains, np.array([0.0, 0.0, 5.0]))
    limits = InputLimits(gains.thrust_min, gains.thrust_max, gains.rate_max)
    runner = LapRunner(mission, ilc, LapSettings(laps=12, measure_laps=1), gains, CoreConfig(plan_deadline=None),
                       constrained=ConstrainedLearning(limits), retiming=Retiming())
    config = VehicleConfig(seed=1, plant=dataclasses.replace(VehicleConfig().plant, seed=1))
    fly(runner, SimVehicle.hovering(config, (0.0, 0.0, -5.0)), 120.0, on_tick=lambda t, o: runner.done)
    laps = [r for r in runner.results if r.kind is LapKind.LEARNING]
    assert runner.aborted is None and len(laps) == 12
    assert max(r.thrust_saturated for r in laps[1:4]) > 0.05
    assert all(r.thrust_saturated < 0.01 for r in laps[-3:])
    assert max(r.rms_m for r in laps[-3:]) < 0.05 * laps[0].rms_m
    assert laps[-1].lap_time_s > 1.03 * mission.nominal_period / 0.95
    assert runner.warp.lap_time(0.95) == pytest.approx(laps[-1].lap_time_s, abs=0.02)


def test_a_retimed_learner_saves_its_warp_apart_and_refuses_a_corrupt_one(tmp_path):
    from service.laps import learning_key, resume, save
    from service.learning.store import CorruptStoreError, LearningStore

    gains, store = TrackingGains(), LearningStore(str(tmp_path / "l.json"))
    setup = LearningSetup(speed=0.9, order=5, retimed=True)
    mission, ilc = build_learner(setup, gains, np.zeros(3))
    ilc.coefficients[1, 0] = 0.1 + 0.2j
    save(store, setup, ilc, slowed(mission.nominal_period))
    assert learning_key(setup) != learning_key(dataclasses.replace(setup, retimed=False))
    limits = InputLimits(gains.thrust_min, gains.thrust_max, gains.rate_max)
    _, fresh = build_learner(setup, gains, np.zeros(3))
    runner = LapRunner(mission, fresh, constrained=ConstrainedLearning(limits), retiming=Retiming())
    assert "resumed at speed 0.9" in resume(store, setup, fresh, runner)
    np.testing.assert_array_equal(runner.warp.w, slowed(mission.nominal_period).w)
    assert fresh.coefficients[1, 0] == 0.1 + 0.2j
    entry = store.get(learning_key(setup))
    entry["speeds"]["0.9000"]["warp"] = [1.0, -3.0] * 100
    store.put(learning_key(setup), entry)
    with pytest.raises(CorruptStoreError, match="does not fit"):
        resume(store, setup, fresh, runner)
