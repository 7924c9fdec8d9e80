"""The 1-D time-optimal solver against independent methods: ruckig (constant bounds) and a
discretised LP (ramping bounds of Paper II Eqs. (36)-(39))."""

import numpy as np
import pytest
import ruckig
from hypothesis import given, settings, strategies as st
from scipy.optimize import linprog

from service.planning.axis import AccelBound, AxisBatch, AxisProblem, solve, solve_batch


def ruckig_duration(q: AxisProblem) -> float:
    inp, traj, otg = ruckig.InputParameter(1), ruckig.Trajectory(1), ruckig.Ruckig(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [q.p0], [q.v0], [q.a0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [0.0], [0.0], [0.0]
    inp.max_velocity = [1e9]
    inp.max_acceleration, inp.min_acceleration = [q.upper.steady], [q.lower.steady]
    inp.max_jerk = [q.jerk]
    assert otg.calculate(inp, traj) == ruckig.Result.Working
    return traj.duration


def test_matches_ruckig_on_thousands_of_random_cases():
    rng = np.random.default_rng(7)
    problems = []
    for _ in range(3000):
        hi, lo = rng.uniform(0.5, 15), -rng.uniform(0.5, 15)
        problems.append(AxisProblem(rng.uniform(-10, 10), rng.uniform(-6, 6), rng.uniform(lo, hi),
                                    rng.uniform(2, 60), AccelBound.constant(lo), AccelBound.constant(hi)))
    batch = AxisBatch.of(problems)
    sol = solve_batch(batch)
    for i, q in enumerate(problems):
        expected = ruckig_duration(q)
        # ruckig's own precision is about 1e-8 relative; ours is exact to ~1e-13.
        assert sol.tf[i] == pytest.approx(expected, rel=1e-8, abs=1e-9), q
        p, v, a, _ = sol.profile(batch, i).sample([sol.tf[i]])
        assert abs(p[0]) < 1e-9 and abs(v[0]) < 1e-10 and abs(a[0]) < 1e-10


def lp_feasible(q: AxisProblem, horizon: float, n: int = 160) -> bool:
    """Is there a piecewise-constant-jerk motion on n equal steps reaching rest at 0 by ``horizon``?"""
    dt = horizon / n
    # State after k steps is affine in the jerks u_0..u_{k-1}.
    A_p, A_v, A_a = np.zeros((n + 1, n)), np.zeros((n + 1, n)), np.zeros((n + 1, n))
    c_p, c_v, c_a = np.zeros(n + 1), np.zeros(n + 1), np.zeros(n + 1)
    c_p[0], c_v[0], c_a[0] = q.p0, q.v0, q.a0
    for k in range(n):
        e = np.zeros(n)
        e[k] = 1.0
        A_p[k + 1] = A_p[k] + A_v[k] * dt + A_a[k] * dt**2 / 2 + e * dt**3 / 6
        A_v[k + 1] = A_v[k] + A_a[k] * dt + e * dt**2 / 2
        A_a[k + 1] = A_a[k] + e * dt
        c_p[k + 1] = c_p[k] + c_v[k] * dt + c_a[k] * dt**2 / 2
        c_v[k + 1] = c_v[k] + c_a[k] * dt
        c_a[k + 1] = c_a[k]
    t = np.arange(1, n + 1) * dt
    hi, lo = q.upper.at(t), q.lower.at(t)
    A_ub = np.vstack([A_a[1:], -A_a[1:]])
    b_ub = np.concatenate([hi - c_a[1:], c_a[1:] - lo]) + 1e-9
    A_eq = np.vstack([A_p[n], A_v[n], A_a[n]])
    b_eq = -np.array([c_p[n], c_v[n], c_a[n]])
    res = linprog(np.zeros(n), A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq,
                  bounds=[(-q.jerk, q.jerk)] * n, method="highs")
    return res.status == 0


def random_ramp_problem(rng) -> AxisProblem:
    """A symmetric axis whose bound ramps up (initial |a| below steady) or down (above it)."""
    jerk = rng.uniform(5, 40)
    a0 = rng.uniform(-12, 12)
    steady = rng.uniform(1, 10)
    if abs(a0) > steady:
        ramp = (abs(a0) - steady) / jerk * rng.uniform(1.0, 2.0)  # falls no faster than J
    else:
        ramp = rng.uniform(0.05, 0.6)
    start = abs(a0)
    return AxisProblem(rng.uniform(-6, 6), rng.uniform(-4, 4), a0, jerk,
                       AccelBound(-start, -steady, ramp), AccelBound(start, steady, ramp))


def test_ramping_bounds_are_time_optimal_against_an_lp():
    rng = np.random.default_rng(3)
    for _ in range(60):
        q = random_ramp_problem(rng)
        prof = solve(q)
        t = np.linspace(0, prof.tf, 400)
        _, _, a, j = prof.sample(t)
        assert np.all(a <= q.upper.at(t) + 1e-9) and np.all(a >= q.lower.at(t) - 1e-9)
        assert np.all(np.abs(j) <= q.jerk * (1 + 1e-12))
        # Nothing faster exists (the LP is a relaxation only in the grid) and the LP agrees the
        # duration is achievable with a little slack for its fixed grid.
        assert not lp_feasible(q, prof.tf * 0.99), q
        assert lp_feasible(q, prof.tf * 1.03), q


def test_structure_of_a_five_section_profile():
    q = AxisProblem(-10.0, 0.0, 0.0, 10.0, AccelBound.constant(-3.0), AccelBound.constant(4.0))
    prof = solve(q)
    t1, t2, t3, t4, tf = prof.section_times
    assert prof.sign == 1
    assert t1 == pytest.approx(0.4) and t3 - t2 == pytest.approx(0.7) and tf - t4 == pytest.approx(0.3)
    assert 0 < t1 < t2 < t3 < t4 < tf
    assert len(prof.switch_times()) == 4


@settings(max_examples=300, deadline=None)
@given(p0=st.floats(-10, 10), v0=st.floats(-6, 6), frac=st.floats(-1, 1), jerk=st.floats(2, 60),
       hi=st.floats(0.5, 15), lo=st.floats(0.5, 15), grow=st.floats(1.0, 3.0))
def test_duration_is_monotone_in_the_acceleration_bound(p0, v0, frac, jerk, hi, lo, grow):
    a0 = frac * (hi if frac > 0 else lo)
    small = solve(AxisProblem(p0, v0, a0, jerk, AccelBound.constant(-lo), AccelBound.constant(hi)))
    large = solve(AxisProblem(p0, v0, a0, jerk, AccelBound.constant(-lo * grow),
                              AccelBound.constant(hi * grow)))
    # To the solver's precision: the switch time is a root found to 1e-14 m of final position,
    # which for a motion of millimetres leaves the duration uncertain by about 1e-12 s
    # (hypothesis found 1.4e-12 s between two identical profiles: p0 0, v0 2.5 mm/s, jerk 2).
    assert large.tf <= small.tf * (1 + 1e-12) + 1e-10


@pytest.mark.parametrize("kwargs, message", [
    (dict(jerk=0.0), "jerk bound must be > 0"),
    (dict(p0=float("nan")), "p0 must be finite"),
    (dict(a0=5.0), "outside the initial bounds"),
    (dict(upper=AccelBound.constant(-1.0)), "lower < 0 < upper"),
])
def test_bad_input_names_the_problem(kwargs, message):
    base = dict(p0=1.0, v0=0.0, a0=0.0, jerk=10.0, lower=AccelBound.constant(-2.0),
                upper=AccelBound.constant(2.0))
    base.update(kwargs)
    with pytest.raises(ValueError, match=message):
        solve(AxisProblem(**base))
