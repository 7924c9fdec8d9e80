"""Interception (thesis Paper III): the 1-D maneuver against an independent discretised LP, the
reachable set, and the 3-D plans against the rigorous verifier."""

import math
import os
import sys

import numpy as np
import pytest

from service.planning.axis import AccelBound
from service.planning.decoupling import VehicleLimits
from service.planning.inputs import verify
from service.planning.intercept import (Case, InterceptionError, SpaceLimits, intercept_axis,
                                        plan_interception, reachable_interval)

sys.path.insert(0, os.path.dirname(__file__))
from intercept_lp import reachable_lp, shortest_rest_lp  # noqa: E402

LOWER, UPPER, JERK = -6.0, 8.0, 40.0


def _case(rng):
    """A random 1-D problem: state, jerk and constant bounds, a time and a point in reach."""
    p0, v0 = rng.uniform(-2, 2), rng.uniform(-3, 3)
    a0 = rng.uniform(0.8 * LOWER, 0.8 * UPPER)
    t_hat = rng.uniform(0.2, 1.5)
    lo, hi = reachable_interval(p0, v0, a0, JERK, AccelBound.constant(LOWER), AccelBound.constant(UPPER), t_hat)
    q_hat = rng.uniform(lo, hi)
    return p0, v0, a0, t_hat, q_hat


def test_the_reachable_interval_is_exact_against_the_lp():
    """The LP's interval lies inside the exact one (it can only do worse) and close to it:
    within 2e-4 relative at 400 steps, within 1e-6 at 1,600 (bench/intercept.py: 30 cases)."""
    rng = np.random.default_rng(1)
    for _ in range(15):
        p0, v0, a0, t_hat, _ = _case(rng)
        lo, hi = reachable_interval(p0, v0, a0, JERK, AccelBound.constant(LOWER), AccelBound.constant(UPPER), t_hat)
        lp_lo, lp_hi = reachable_lp(p0, v0, a0, JERK, LOWER, UPPER, t_hat)
        span = hi - lo
        assert lo - 1e-9 * span <= lp_lo and lp_hi <= hi + 1e-9 * span, (lo, hi, lp_lo, lp_hi)
        assert lp_lo - lo <= 2e-4 * span and hi - lp_hi <= 2e-4 * span, (lo, hi, lp_lo, lp_hi)
    for _ in range(1):  # issue 13: within 1e-6 relative, which takes 1,600 steps (30 cases in the bench)
        p0, v0, a0, t_hat, _ = _case(rng)
        lo, hi = reachable_interval(p0, v0, a0, JERK, AccelBound.constant(LOWER), AccelBound.constant(UPPER), t_hat)
        lp_lo, lp_hi = reachable_lp(p0, v0, a0, JERK, LOWER, UPPER, t_hat, n=1600)
        assert max(lp_lo - lo, hi - lp_hi) <= 1e-6 * (hi - lo), (lo, hi, lp_lo, lp_hi)


def test_no_lp_interception_rests_sooner():
    """12 random cases (3,000 in bench/intercept.py): the LP (piecewise-constant jerk, 240 steps)
    finds no jerk that passes q̂ at t̂ and rests more than 1 % sooner than the interception, and
    does no more than 3 % worse (so the check has teeth)."""
    rng = np.random.default_rng(2)
    checked = 0
    while checked < 12:
        p0, v0, a0, t_hat, q_hat = _case(rng)
        found = intercept_axis(p0, v0, a0, JERK, AccelBound.constant(LOWER), AccelBound.constant(UPPER), t_hat, q_hat)
        assert found.case is not Case.UNREACHABLE
        if found.case is Case.WAIT:
            continue
        lp = shortest_rest_lp(p0, v0, a0, JERK, LOWER, UPPER, t_hat, q_hat, 3 * found.time_to_rest)
        assert lp >= 0.99 * found.time_to_rest, (p0, v0, a0, t_hat, q_hat, found.time_to_rest, lp)
        assert lp <= 1.03 * found.time_to_rest, (p0, v0, a0, t_hat, q_hat, found.time_to_rest, lp)
        checked += 1


LIMITS = VehicleLimits()
HOVER = (np.zeros(3), np.zeros(3), np.zeros(3))


@pytest.mark.parametrize("q_hat, t_hat", [((3.0, 0.0, 1.0), 1.0), ((0.5, -0.5, 0.2), 0.4), ((-2.0, 4.0, -1.0), 1.5),
                                          ((3.0, 0.0, 1.0), 3.0)])
def test_3d_plans_pass_the_point_at_the_time_and_the_verifier(q_hat, t_hat):
    found = plan_interception(LIMITS, *HOVER, np.array(q_hat), t_hat)
    assert verify(found.plan).feasible
    assert found.intercept_error < 1e-3  # issue 13: within 1 mm, noise-free
    # An axis that passes q̂ is still moving at t̂; when every axis waits, the plan ends by t̂.
    if Case.PASS in found.cases:
        assert found.time_to_rest >= t_hat
    else:
        assert found.time_to_rest <= t_hat
    if t_hat == 3.0:  # far enough in the future: fly to rest at q̂ and wait there
        assert set(found.cases) == {Case.WAIT}
    assert 0 <= found.c_x <= 1 and LIMITS.g / LIMITS.a_max <= found.c_z <= 1  # Paper III Sec. 5.3


def test_an_unreachable_point_says_how_far_beyond_it_is():
    with pytest.raises(InterceptionError, match=r"unreachable at t̂ = 0.500 s: \d+\.\d+ m beyond the reachable set along x"):
        plan_interception(LIMITS, *HOVER, np.array([30.0, 0.0, 0.0]), 0.5)


@pytest.mark.parametrize("q_hat, t_hat, word", [((1.0, 0.0, 0.0), -0.1, "future"), ((1.0, 0.0, 0.0), math.nan, "future"),
                                                ((math.nan, 0.0, 0.0), 1.0, "q_hat"),
                                                ((9.0, 0.0, 0.0), 2.0, "outside the space limits")])
def test_bad_requests_are_clear_errors(q_hat, t_hat, word):
    space = SpaceLimits(np.array([-5.0, -5.0, -5.0]), np.array([5.0, 5.0, 5.0]))
    with pytest.raises(InterceptionError, match=word):
        plan_interception(LIMITS, *HOVER, np.array(q_hat), t_hat, space)


def test_the_space_limits_hold_over_the_whole_maneuver():
    """Passing 3 m north at 0.9 s overshoots to 3.38 m while braking (Sec. 5.2: the extremes
    are checked): a wall at 3.4 m is kept, one at 3.3 m makes the request a clear error."""
    q = np.array([3.0, 0.0, 0.0])
    free = plan_interception(LIMITS, *HOVER, q, 0.9)
    t = np.linspace(0.0, free.time_to_rest, 2000)
    assert free.plan.sample(t)[0][:, 0].max() > 3.3

    def wall(north):
        return SpaceLimits(np.array([-10.0, -10.0, -10.0]), np.array([north, 10.0, 10.0]))

    kept = plan_interception(LIMITS, *HOVER, q, 0.9, wall(3.4))
    t = np.linspace(0.0, kept.time_to_rest, 2000)
    assert kept.plan.sample(t)[0][:, 0].max() <= 3.4 and kept.intercept_error < 1e-3
    with pytest.raises(InterceptionError, match="leaves the space limits"):
        plan_interception(LIMITS, *HOVER, q, 0.9, wall(3.3))


def test_every_point_in_reach_is_intercepted():
    """2,000 random 1-D cases, the point anywhere in the exact reachable interval: never refused.
    (31 of 20,000 were, before the scan bracketed from where the to-rest profiles become valid.)"""
    rng = np.random.default_rng(5)
    for _ in range(2000):
        p0, v0, a0, t_hat, q_hat = _case(rng)
        found = intercept_axis(p0, v0, a0, JERK, AccelBound.constant(LOWER), AccelBound.constant(UPPER), t_hat, q_hat)
        assert found.case is not Case.UNREACHABLE, (p0, v0, a0, t_hat, q_hat)
        if found.case is Case.PASS:
            assert found.time_to_rest >= t_hat


def test_a_free_decoupling_frame_rests_sooner_when_moving():
    """Issue 13: the frame yaw free, as the generator's. Moving at 3.8 m/s across the way to q̂,
    the frame along the way rests 6 % sooner than the world's; both pass the verifier. (From
    hover it never helped in 150 random cases; moving, in 31 of 105, by 0.1-9.8 %.)"""
    from service.planning.intercept import InterceptSettings

    q, vel = np.array([-1.48, -2.14, -0.84]), np.array([2.65, -2.64, 0.51])
    start = (np.zeros(3), vel, np.zeros(3))
    world = plan_interception(LIMITS, *start, q, 2.35, settings=InterceptSettings(frame_yaw=0.0))
    free = plan_interception(LIMITS, *start, q, 2.35)
    assert free.time_to_rest < 0.95 * world.time_to_rest, (free.time_to_rest, world.time_to_rest)
    assert free.plan.frame_yaw != 0.0 and verify(free.plan).feasible and free.intercept_error < 1e-3
