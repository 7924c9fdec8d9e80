"""The constrained learning update (issue 16): without active bounds it is Eq. (19)'s step;
with them, the predicted lap keeps its thrust and tilt rate within the limits where the
unconstrained step would not."""

import numpy as np
import pytest

from service.control.position import TrackingGains
from service.laps import LearningSetup, build_learner
from service.learning.constrained import ConstrainedLearning, InputLimits, inputs_along
from service.learning.fourier import analyse


def figure_eight(speed):
    mission, ilc = build_learner(LearningSetup(speed=speed, order=5, step="constant:0.6"), TrackingGains(),
                                 np.array([0.0, 0.0, 5.0]))
    grid = np.linspace(0.0, mission.nominal_period, 200, endpoint=False)
    _, vel, acc, jerk = mission.sample(grid)
    return mission, ilc, grid, (vel * speed, acc * speed**2, jerk * speed**3)


def lap_error(grid, period, amplitude):
    """A lap's error: a lag of the figure-eight's shape, as the tracking loop leaves it."""
    w = 2 * np.pi / period
    return amplitude * np.stack([np.cos(w * grid + 0.4), np.sin(2 * w * grid + 0.3), 0.1 * np.cos(w * grid)], axis=1)


@pytest.mark.parametrize("command", [None, TrackingGains()], ids=["path", "command"])
def test_with_loose_limits_it_is_the_unconstrained_step(command):
    mission, ilc, grid, reference = figure_eight(0.7)
    Y = analyse(grid, lap_error(grid, mission.nominal_period, 0.3), ilc.period, ilc.order)
    learner = ConstrainedLearning(InputLimits(0.0, 1000.0, 1000.0))
    dU = learner.update(ilc, Y, reference, grid, command)
    expected = np.array([-ilc.step_size() * np.linalg.pinv(ilc.model.response(ilc.omega(k))) @ Y[k]
                         for k in range(ilc.order + 1)])
    expected[0] = expected[0].real
    np.testing.assert_allclose(dU, expected, atol=1e-6)
    assert learner.steps[-1].active == 0


def test_with_the_airframes_limits_the_predicted_lap_stays_within_them():
    """At lambda 1.05 a lap that cuts the figure-eight's corners by 15 % flies within the thrust
    cap; undoing all of it at once would ask for more (the reference needs 19.5 m/s^2). The
    constrained step keeps the predicted peak at the cap less the margin, and still reduces the
    error."""
    mission, ilc, grid, reference = figure_eight(1.05)
    gains = TrackingGains()
    positions = mission.sample(grid)[0]
    error = -0.15 * (positions - positions.mean(axis=0))
    Y = analyse(grid, error, ilc.period, ilc.order)
    limits = InputLimits(gains.thrust_min, gains.thrust_max, gains.rate_max, margin=0.05, drag=0.3)
    ilc.step = type(ilc.step)("constant", 1.0)
    learner = ConstrainedLearning(limits)
    dU = learner.update(ilc, Y, reference, grid)
    step = learner.steps[-1]
    vel, acc, jerk = reference
    flown, _ = inputs_along(0.85 * (acc + 0.3 * vel), 0.85 * (jerk + 0.3 * acc))  # the corner-cutting lap's
    cap = limits.thrust_max * (1 - limits.margin)
    assert flown.max() < cap < step.unconstrained_thrust_max - 0.3
    # the bound holds along the lap's thrust direction; the magnitude exceeds it by the square of
    # the change across it: a few hundredths here
    assert step.thrust_max <= cap + 0.1
    assert step.active > 0 and "solved" in step.status
    G = [ilc.model.response(ilc.omega(k)) for k in range(ilc.order + 1)]
    before = sum(np.linalg.norm(Y[k]) ** 2 for k in range(ilc.order + 1))
    after = sum(np.linalg.norm(Y[k] + G[k] @ dU[k]) ** 2 for k in range(ilc.order + 1))
    assert after < 0.9 * before


def test_bad_limits_are_clear_errors():
    with pytest.raises(ValueError):
        InputLimits(5.0, 2.0, 10.0)
    with pytest.raises(ValueError):
        InputLimits(0.0, 20.0, 10.0, margin=0.7)
