"""The ball tracker (issue 13): an EKF on position, velocity and drag, fed with the SITL ball's
noisy 200 Hz sightings, against the ball's true flight."""

import math

import numpy as np
import pytest

from service.tracking import BallTracker
from sitl.ball import Ball, BallConfig


def tracked(seed: int, seconds: float, drag: float = 0.12):
    """A throw tracked for ``seconds`` after its release, up to a sighting: (tracker, ball)."""
    ball, tracker = Ball(BallConfig(throws=1, first_throw=0.0, drag=drag, seed=seed)), BallTracker()
    k = 0
    while True:
        now = k * Ball.STEP
        ball.step(now, Ball.STEP, np.zeros(3))
        seen = ball.measurement(now + Ball.STEP)
        if seen is not None:
            tracker.update(now + Ball.STEP, *seen)
            if now + Ball.STEP >= seconds - 1e-9:
                return tracker, ball
        k += 1


@pytest.mark.parametrize("seed", range(5))
def test_the_estimate_converges_and_predicts_the_flight(seed):
    tracker, ball = tracked(seed, 0.4)
    est, truth = tracker.estimate(), ball.throws[0]
    assert np.linalg.norm(est.pos - truth.pos) < 0.005
    assert np.linalg.norm(est.vel - truth.vel) < 0.08
    # The prediction 0.5 s ahead against the true flight, from here on.
    times, points = est.predict(0.5)
    for _ in range(500):
        ball.step(0.0, Ball.STEP, np.zeros(3))
    assert times[-1] == pytest.approx(est.time + 0.5, abs=0.006)
    assert np.linalg.norm(points[-1] - ball.throws[0].pos) < 0.05


def test_drag_is_learnt_from_the_flight():
    """0.12 1/m (a table-tennis ball) from a prior of 0.1 +- 0.1, over 1 s of flight."""
    errors = [tracked(seed, 1.0)[0].estimate().drag - 0.12 for seed in range(4)]
    assert max(abs(e) for e in errors) < 0.03, errors
    no_drag = tracked(0, 1.0, drag=0.0)[0].estimate().drag
    assert no_drag < 0.03


def test_bad_sightings_are_rejected_and_a_new_throw_restarts_the_filter():
    tracker, ball = tracked(0, 0.3)
    before = tracker.estimate()
    t = before.time
    assert not tracker.update(t + 0.005, 1, np.array([math.nan, 0, 0]))
    assert not tracker.update(t + 0.005, 1, before.pos + [1.0, 0, 0])  # 1 m off: outside the gate
    assert not tracker.update(t - 0.1, 1, before.pos)  # out of order
    assert tracker.rejected == 3 and tracker.estimate().time == t
    assert tracker.update(t + 0.005, 2, np.array([5.0, 0.0, -1.5]))  # throw 2
    restarted = tracker.estimate()
    assert restarted.sightings == 1 and np.allclose(restarted.vel, 0) and tracker.throw == 2
