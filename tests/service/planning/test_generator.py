"""The 3-D generator: Paper II Sec. 8.1 numbers, jerk-bound modes, frame yaw, anytime, properties."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from service.planning.decoupling import (CAPPED_ALLOCATIONS, JERK_CEILING, DecouplingParams, InitialStateError,
                                         VehicleLimits, alpha_z_floor, jerk_allocations, jerk_limit, split_jerks,
                                         steady_bounds, vertical_jerk)
from service.planning.generator import (Generator, InitialState, PlannerSettings, _allocation_arrays, _candidates,
                                        _durations, _durations_keeping_z, _least_peak, _lower_bound, plan_batch)
from service.planning.inputs import verify

REST = InitialState(np.zeros(3))
# Targets in the z-up world (north-west-up): 8 m north + 8 m up; 10 m along the north-east
# diagonal (east is -y); 10 m north.
MANEUVERS = {"8N8U": (8.0, 0.0, 8.0), "10NE": (10 / math.sqrt(2), -10 / math.sqrt(2), 0.0),
             "10N": (10.0, 0.0, 0.0)}


def plan(target, **kw):
    return Generator(VehicleLimits(), PlannerSettings(**kw)).plan(REST, np.array(target))


@pytest.mark.parametrize("name, expected", [("8N8U", 2.78), ("10NE", 2.01), ("10N", 2.25)])
def test_reproduces_paper_ii_section_8_1(name, expected):
    # Thesis settings: a_max 20, a_min 1, omega 10 rad/s, a0 = g, eps 1e-3, zdd_min grid 0.25.
    # The thesis quotes 2 decimals; 2 % covers that rounding and the grid/bisection tolerance.
    p = plan(MANEUVERS[name], jerk_bound="paper", frame_yaw=0.0)
    assert p.duration == pytest.approx(expected, rel=0.02)
    assert verify(p).feasible


@pytest.mark.parametrize("name", MANEUVERS)
def test_each_jerk_mode_is_faster_than_the_one_before_and_still_feasible(name):
    durations = []
    for mode in ("paper", "tight", "verified"):
        p = plan(MANEUVERS[name], jerk_bound=mode, frame_yaw=0.0)
        verdict = verify(p)
        assert verdict.feasible, verdict.reasons
        durations.append(p.duration)
    assert durations[0] > durations[1] > durations[2]


def test_auto_frame_yaw_makes_north_as_fast_as_the_diagonal():
    diagonal = plan(MANEUVERS["10NE"], jerk_bound="paper", frame_yaw=0.0).duration
    north_axis = plan(MANEUVERS["10N"], jerk_bound="paper", frame_yaw=0.0).duration
    north_auto = plan(MANEUVERS["10N"], jerk_bound="paper")
    assert north_axis > diagonal * 1.05
    assert north_auto.duration == pytest.approx(diagonal, rel=1e-6)
    assert verify(north_auto).feasible
    end, _, _, _ = north_auto.sample([north_auto.duration])
    assert np.allclose(end[0], MANEUVERS["10N"], atol=1e-9)


def test_five_across_five_up_is_planned_in_the_faster_diagonal_frame():
    p = plan((5.0, 0.0, 5.0), jerk_bound="split")
    diagonal = plan((5.0, 0.0, 5.0), jerk_bound="split", frame_yaw=-math.pi / 4)
    unrotated = plan((5.0, 0.0, 5.0), jerk_bound="split", frame_yaw=0.0)
    assert p.duration == diagonal.duration < unrotated.duration / 1.04


def test_every_direction_is_as_fast_as_the_best_one():
    durations = []
    for heading in np.linspace(0, 2 * math.pi, 13):
        target = 6.0 * np.array([math.cos(heading), math.sin(heading), 0.0])
        durations.append(plan(target).duration)
    assert max(durations) == pytest.approx(min(durations), rel=1e-6)


def test_anytime_returns_a_feasible_plan_even_with_no_time():
    gen = Generator(VehicleLimits(), PlannerSettings())
    rushed = gen.plan(REST, np.array(MANEUVERS["8N8U"]), deadline_s=0.0)
    full = gen.plan(REST, np.array(MANEUVERS["8N8U"]))
    assert verify(rushed).feasible
    assert full.duration <= rushed.duration


@pytest.mark.parametrize("mode, states", [("tight", 20), ("split", 20), ("capped", 20), ("verified", 4)])
def test_a_deadline_that_never_comes_finds_the_plan_of_no_deadline(mode, states):
    """With a deadline the compiled search returns after each optimised candidate (``verified``'s
    after each bisection step) for the clock to be read, and resumes where it stopped: the same
    candidates, in the same order, to the bit."""
    gen = Generator(VehicleLimits(), PlannerSettings(jerk_bound=mode))
    rng = np.random.default_rng(7)
    for _ in range(states):
        state = InitialState(rng.uniform(-8, 8, 3), rng.uniform(-3, 3, 3), np.array([*rng.uniform(-2, 2, 2), 0.0]))
        for budget in (None, 40):
            free = gen.plan(state, np.zeros(3), max_evaluations=budget)
            timed = gen.plan(state, np.zeros(3), deadline_s=60.0, max_evaluations=budget)
            assert timed.evaluations == free.evaluations
            np.testing.assert_array_equal(timed.durations, free.durations)
            np.testing.assert_array_equal(timed.jerk_bounds, free.jerk_bounds)


def test_optimisation_beats_fixed_parameters():
    fixed = plan(MANEUVERS["8N8U"], optimize="none")
    alpha = plan(MANEUVERS["8N8U"], optimize="alpha")
    full = plan(MANEUVERS["8N8U"], optimize="full")
    assert full.duration <= alpha.duration <= fixed.duration
    assert full.duration < fixed.duration


def test_when_the_vertical_axis_alone_sets_the_duration_the_horizontal_plans_are_the_gentlest():
    """A climb braking at 2.66 m/s, 1 m below its target, millimetres off horizontally (the heavy
    airframe's planner limits): every alpha_z above some value gives the same t_f. The first one
    the bisections tried left x and y bang-bang plans of 0.2 s with bounds of 0.73 and 1.26 m/s^2,
    whose tilts at the braking's low thrust made the vehicle overshoot; the search keeps the one
    with the slowest horizontal plans, at the same t_f and no extra evaluation."""
    generator = Generator(VehicleLimits(a_min=1.6, a_max=22.08, omega_xy_max=8.0, omega_z_max=3.0))
    state = InitialState(np.array([0.004, -0.005, -1.01]), np.array([0.015, -0.015, 2.66]),
                         np.array([-0.294, 0.111, -0.46]))
    plan = generator.plan(state, np.zeros(3), deadline_s=None, max_evaluations=None)
    tx, ty, tz = plan.durations.sum(axis=1)
    assert tz == pytest.approx(0.758, abs=0.002) and plan.evaluations == 21
    steady = plan.bounds[:2, 4]
    assert max(steady) < 0.5 and min(tx, ty) > 0.25, (steady, tx, ty)
    assert verify(plan).feasible


def test_violated_initial_attitude_is_recovered_by_lowering_zdd_min():
    # z'' = -6 is below the default fixed zdd_min (a_min - g) / 2 = -4.4: condition (35) fails.
    state = InitialState(np.zeros(3), np.zeros(3), np.array([3.0, 0.0, -6.0]))
    p = Generator(VehicleLimits(), PlannerSettings(optimize="none")).plan(state, np.array([2.0, 0, 0]))
    assert p.params.zdd_min <= -6.0
    assert verify(p).feasible


@pytest.mark.parametrize("acc, message", [
    ((0.0, 0.0, 15.0), "outside \\[a_min"),
    ((9.0, 0.0, -9.5), "below a_min - g"),
    ((17.95, 0.0, -8.54), "no vertical thrust margin"),
])
def test_unreachable_initial_state_is_a_clear_error(acc, message):
    with pytest.raises(InitialStateError, match=message):
        Generator().plan(InitialState(np.zeros(3), np.zeros(3), np.array(acc)), np.ones(3))


def test_bad_target_is_an_error():
    with pytest.raises(ValueError, match="target"):
        Generator().plan(REST, np.array([np.nan, 0, 0]))


@st.composite
def initial_states(draw):
    limits = VehicleLimits()
    pos = np.array([draw(st.floats(-10, 10)) for _ in range(3)])
    vel = np.array([draw(st.floats(-6, 6)) for _ in range(3)])
    thrust = draw(st.floats(limits.a_min + 0.5, limits.a_max))
    # tilt up to the zdd_min limit: vertical thrust component >= a_min.
    max_tilt = math.acos(min(1.0, limits.a_min / thrust))
    tilt = draw(st.floats(0, max_tilt * 0.999))
    heading = draw(st.floats(-math.pi, math.pi))
    f = thrust * np.array([math.sin(tilt) * math.cos(heading), math.sin(tilt) * math.sin(heading),
                           math.cos(tilt)])
    return InitialState(pos, vel, f - np.array([0, 0, limits.g]))


def has_vertical_margin(state, limits=VehicleLimits()):
    """False for the documented limitation: descending thrust (z'' < 0) with a horizontal
    acceleration above sqrt(a_max^2 - g^2), where the vertical bound cannot start at >= 0."""
    horizontal = math.hypot(state.acc[0], state.acc[1])
    return state.acc[2] >= 0 or horizontal**2 + limits.g**2 <= limits.a_max**2


@settings(max_examples=60, deadline=None)
@given(state=initial_states(), mode=st.sampled_from(["tight", "split", "capped", "peak"]))
def test_a_first_plan_is_as_fast_as_the_search_in_each_candidate_frame_alone(state, mode):
    """Without a warm start every candidate frame is searched, not only the one the first pass
    finds fastest: 5 m across 5 m up is 2.018 s in the unrotated frame the first pass picks, and
    1.931 s in the diagonal one."""
    assume(has_vertical_margin(state))
    target = np.array([3.0, -2.0, 1.0])
    gen = Generator(VehicleLimits(), PlannerSettings(jerk_bound=mode))
    p = gen.plan(state, target)
    for yaw in gen._candidate_yaws(state, target):
        alone = Generator(VehicleLimits(), PlannerSettings(jerk_bound=mode, frame_yaw=yaw)).plan(state, target)
        assert p.duration <= alone.duration * (1 + 1e-12)
    assert verify(p).feasible


@settings(max_examples=150, deadline=None)
@given(state=initial_states(), mode=st.sampled_from(["tight", "split", "capped", "peak"]),
       best_scale=st.sampled_from([0.6, 0.9, 1.0, 1.5]))
def test_a_candidate_skipped_by_monotone_jerk_is_one_its_own_bound_prunes(state, mode, best_scale):
    """The candidates' lower bounds skip the solves of a point whose vertical (or horizontal)
    jerk is no larger than one that already pruned on that axis. Every point skipped so must
    have a bound of its own that prunes it, and every other bound is the one computed alone."""
    assume(has_vertical_margin(state))
    gen = Generator(VehicleLimits(), PlannerSettings(jerk_bound=mode))
    lim = gen.limits
    rel, vel, acc = gen._frame_problem(state, np.zeros(3), 0.0)
    grid = gen._zdd_min_grid(float(acc[2]))
    best = gen._evaluate((rel, vel, acc), DecouplingParams(0.7, 0.5, float(grid[-1])),
                         np.full(3, gen._base_jerk(float(grid[-1])))) * best_scale
    assume(math.isfinite(best))
    zs, jerks, _, bounds, raises, _ = _candidates(lim.a_max, lim.g, lim.omega_xy_max, lim.thrust_rate_max, grid,
                                                 gen._base_jerk(grid), *_allocation_arrays(gen.settings.jerk_bound),
                                                 mode == "peak", rel, vel, acc, best, 1.0)
    horizontal0 = math.hypot(acc[0], acc[1])
    expected = [(z, k > 0 and mode == "peak", a) for z in grid.tolist()
                for k, a in enumerate(jerk_allocations(lim, z, mode)) if horizontal0 <= a.horizontal_cap]
    assert len(expected) == len(bounds)
    for (z, split, allocation), zdd_min, jerk, bound, raised in zip(expected, zs, jerks, bounds, raises):
        assert (z, *allocation.jerks, split) == (zdd_min, *jerk, raised)
        largest = allocation.jerks.copy()  # a split allocation's at the least horizontal peak
        if split:
            least = [_least_peak(rel[i], vel[i], lim.a_max, best) for i in (0, 1)]
            peak = max(math.sqrt(acc[0] * acc[0] + acc[1] * acc[1]), math.sqrt(least[0] ** 2 + least[1] ** 2))
            largest[2] = max(largest[2], vertical_jerk(lim.g, lim.omega_xy_max, lim.thrust_rate_max, z, largest[0],
                                                       peak))
        alone, _ = _lower_bound(lim.a_max, lim.g, z, rel, vel, acc, largest, allocation.horizontal_cap, best)
        assert (alone >= best) if math.isinf(bound) else (bound == alone)


def test_the_least_peak_is_the_double_integrators():
    """Rest to rest over d in T needs 4 d / T^2; from the target at speed v, (1 + sqrt(2)) v / A."""
    assert _least_peak(1.0, 0.0, 20.0, 1.0) == pytest.approx(4.0, rel=1e-9)
    assert _least_peak(0.0, 1.0, 20.0, (1 + math.sqrt(2)) / 2) == pytest.approx(2.0, rel=1e-9)
    assert _least_peak(0.0, 0.0, 20.0, 0.1) == 0.0 and _least_peak(5.0, 0.0, 20.0, 0.01) == pytest.approx(20.0)


@settings(max_examples=200, deadline=None)
@given(state=initial_states(), mode=st.sampled_from(["tight", "split", "peak"]))
def test_every_horizontal_axis_peaks_at_least_at_its_least_peak(state, mode):
    """What ``peak``'s lower bounds rest on: an axis plan that ends within T peaks at no less
    than the double integrator needs to end within T. A plan shorter than a microsecond, or
    whose peak is below a micrometre per second squared, ends at rest only to the solver's
    tolerance and may fall short of it; pruning on it would cost optimality there, never
    feasibility."""
    assume(has_vertical_margin(state))
    p = Generator(VehicleLimits(), PlannerSettings(jerk_bound=mode)).plan(state, np.zeros(3))
    for i in (0, 1):
        if p.durations[i].sum() < 1e-6:
            continue
        acc = p.initial[i, 2] + np.concatenate([[0.0], np.cumsum(p.piece_jerks[i] * p.durations[i])])
        least = _least_peak(p.initial[i, 0], p.initial[i, 1], 20.0, p.durations[i].sum() * (1 + 1e-9))
        assert max(np.abs(acc).max(), 1e-6) >= least * (1 - 1e-9)


@settings(max_examples=100, deadline=None)
@given(ax0=st.floats(8.0, 13.0), az0=st.floats(2.0, 5.0), below=st.floats(2.0, 8.0), alpha_z=st.floats(0.05, 0.3),
       alphas_x=st.lists(st.floats(0.01, 0.99), min_size=2, max_size=8))
def test_the_alpha_search_solves_the_vertical_axis_again_exactly_when_its_bounds_move(ax0, az0, below, alpha_z,
                                                                                     alphas_x):
    """Within alpha_x's bisection the vertical axis keeps its duration unless alpha_x moves its
    bounds, which it does through the initial ramp: here a strong initial horizontal acceleration
    ramps down with the vertical one, above its steady bound, as the vertical axis climbs on it.
    The kept duration is the one solving it again gives, to the bit."""
    lim = VehicleLimits()
    rel, vel, acc = np.array([0.0, 0.0, -below]), np.zeros(3), np.array([ax0, 0.0, az0])
    zdd_min = lim.zdd_min_range[0] / 2
    for split, jerks in ((False, np.full(3, jerk_limit(lim, zdd_min, "tight"))),
                         (True, np.array([*[split_jerks(lim.g, lim.omega_xy_max, lim.thrust_rate_max, zdd_min, 0.5,
                                                        math.inf, False)[0]] * 2,
                                          split_jerks(lim.g, lim.omega_xy_max, lim.thrust_rate_max, zdd_min, 0.5,
                                                      math.inf, False)[1]]))):
        arrays = [np.empty((3, 6)), np.empty((3, 7)), np.empty((3, 7)), np.empty(3)]
        kept, used, z_key = [np.empty((3, 6)), np.empty((3, 7)), np.empty((3, 7)), np.empty(3)], np.empty(3), \
            np.full(7, np.nan)
        for alpha_x in alphas_x:
            code = _durations_keeping_z(lim.a_max, lim.g, lim.omega_xy_max, lim.thrust_rate_max, alpha_x, alpha_z,
                                        zdd_min, rel, vel, acc, jerks, split, *kept, used, z_key)
            assert _durations(lim.a_max, lim.g, alpha_x, alpha_z, zdd_min, rel, vel, acc, used, *arrays) == code
            if code == 0:
                for built, kept_array in zip(arrays, kept):
                    np.testing.assert_array_equal(kept_array, built)


@settings(max_examples=400, deadline=None)
@given(state=initial_states(), mode=st.sampled_from(["tight", "paper", "split", "capped", "peak"]),
       optimize=st.sampled_from(["full", "alpha", "none"]))
def test_every_plan_from_random_states_is_feasible_and_ends_at_rest(state, mode, optimize):
    assume(has_vertical_margin(state))
    p = Generator(VehicleLimits(), PlannerSettings(jerk_bound=mode, optimize=optimize)).plan(
        state, np.zeros(3))
    verdict = verify(p)
    assert verdict.feasible, verdict.reasons
    assert verdict.end_position_error < 1e-6


@settings(max_examples=150, deadline=None)
@given(state=initial_states(), before=initial_states(),
       mode=st.sampled_from(["tight", "split", "capped", "peak", "verified"]), budget=st.sampled_from([1, 60, None]))
def test_a_warm_start_from_another_state_keeps_only_jerks_proven_whatever_the_state(state, before, mode, budget):
    """The warm start's parameters start the search; its jerks too where every allocation of the
    mode is proven from zdd_min alone (``split``'s and ``peak``'s, uncapped; a ``peak``
    allocation's vertical jerk from the uncapped split proof, then raised to this plan's own
    horizontal peak), and ``capped``'s from the equal bound, since a cap's proof needs the initial
    horizontal acceleration within it; ``verified``'s where the verifier proves them again (the
    next test). With one evaluation the plan is that first one. Every plan passes the verifier."""
    assume(has_vertical_margin(state) and has_vertical_margin(before))
    gen = Generator(VehicleLimits(), PlannerSettings(jerk_bound=mode))
    warm = gen.plan(before, np.array([3.0, -2.0, 1.0]))
    assume(warm.params.zdd_min <= state.acc[2])
    p = gen.plan(state, np.zeros(3), warm_start=warm, max_evaluations=budget)
    verdict = verify(p)
    assert verdict.feasible, verdict.reasons
    if budget == 1 and mode != "verified":
        lim, zdd_min = gen.limits, warm.params.zdd_min
        kept = warm.jerk_bounds.copy() if mode != "capped" else np.full(3, gen._base_jerk(zdd_min))
        assert p.params == warm.params and p.vertical_raised == (mode == "peak" and warm.vertical_raised)
        if p.vertical_raised:
            uncapped = vertical_jerk(lim.g, lim.omega_xy_max, lim.thrust_rate_max, zdd_min, kept[0], math.inf)
            assert p.jerk_bounds[2] >= uncapped
            kept[2] = p.jerk_bounds[2]
        np.testing.assert_array_equal(p.jerk_bounds, kept)


def test_a_verified_warm_start_keeps_its_raised_jerks_where_the_verifier_proves_them_again():
    """``verified`` carries its refinement from tick to tick: 0.1 s along its plan of 5 m across
    5 m up (horizontal jerks raised to 37 m/s^3, 3.5x the equal bound), the first plan of the
    replan is the rest of the same plan, with its jerks. From a hover, to 1 m across 1 m up, the
    verifier refuses those jerks, and the replan starts from the equal bound."""
    gen = Generator(VehicleLimits(), PlannerSettings(jerk_bound="verified"))
    target = np.array([5.0, 0.0, 5.0])
    warm = gen.plan(InitialState(np.zeros(3)), target)
    equal = np.full(3, gen._base_jerk(warm.params.zdd_min))
    assert warm.jerk_bounds[0] > 3 * equal[0]
    pos, vel, acc, _ = (x[0] for x in warm.sample(0.1))
    along = InitialState(pos, vel, acc)
    assert gen._verified_warm_start(along, target, warm) is not None
    p = gen.plan(along, target, warm_start=warm, max_evaluations=1)
    np.testing.assert_array_equal(p.jerk_bounds, warm.jerk_bounds)
    assert p.params == warm.params and p.duration == pytest.approx(warm.duration - 0.1, abs=1e-9)
    assert verify(p).feasible
    hover, elsewhere = InitialState(np.zeros(3)), np.array([1.0, 0.0, 1.0])
    assert gen._verified_warm_start(hover, elsewhere, warm) is None
    p = gen.plan(hover, elsewhere, warm_start=warm, max_evaluations=1)
    np.testing.assert_array_equal(p.jerk_bounds, equal)
    assert verify(p).feasible


@settings(max_examples=100, deadline=None)
@given(state=initial_states())
def test_the_speed_bound_is_the_norm_of_the_per_axis_peaks_of_a_dense_sampling(state):
    assume(has_vertical_margin(state))
    p = Generator(VehicleLimits(), PlannerSettings()).plan(state, np.zeros(3))
    t = np.linspace(0.0, p.duration, 20001)
    _, vel, _, _ = p.sample(t)
    assert np.linalg.norm(vel, axis=1).max() <= p.speed_bound + 1e-9
    # the planning frame's axes: rotate the world velocity back by the frame yaw
    c, s = math.cos(p.frame_yaw), math.sin(p.frame_yaw)
    axes = np.column_stack([c * vel[:, 0] + s * vel[:, 1], -s * vel[:, 0] + c * vel[:, 1], vel[:, 2]])
    sampled = np.sqrt(np.sum(np.abs(axes).max(axis=0) ** 2))
    assert p.speed_bound == pytest.approx(sampled, rel=1e-4, abs=1e-6)


def test_batch_matches_single_plans():
    rng = np.random.default_rng(5)
    gen = Generator(VehicleLimits(), PlannerSettings(optimize="none", frame_yaw=0.0))
    pos, vel = rng.uniform(-5, 5, (50, 3)), rng.uniform(-2, 2, (50, 3))
    acc = np.zeros((50, 3))
    target = np.array([1.0, 2.0, 3.0])
    batch = plan_batch(gen, pos, vel, acc, target)
    for i in range(0, 50, 7):
        single = gen.plan(InitialState(pos[i], vel[i], acc[i]), target)
        assert batch.durations[i] == pytest.approx(single.duration, rel=1e-12)
    optimized = plan_batch(gen, pos, vel, acc, target, optimize_alpha=True)
    assert np.all(optimized.durations <= batch.durations * (1 + 1e-12))


@settings(max_examples=500, deadline=None)
@given(allocation=st.sampled_from(CAPPED_ALLOCATIONS), joint=st.booleans(), zdd_min=st.floats(-8.8, -0.01),
       rate_max=st.sampled_from([math.inf, 300.0, 60.0]), heading=st.floats(0, 2 * math.pi),
       reach=st.floats(0, 1), lift=st.floats(0, 10), signs=st.tuples(*[st.sampled_from([-1.0, 1.0])] * 3))
def test_the_split_jerk_bound_keeps_the_body_and_thrust_rates_within_their_limits(
        allocation, joint, zdd_min, rate_max, heading, reach, lift, signs):
    """decoupling's proof, summed or joint: with ||f_h|| within the allocation's cap (or anything,
    uncapped) and f_z >= zdd_min + g, |j_x|, |j_y| <= J_h and |j_z| <= J_z keep ||f x j|| / ||f||^2 <= omega
    and ||j|| within the thrust rate; at the jerk box's corners, where the convex rate is largest,
    and at the least vertical thrust with the horizontal one a vertical jerk turns most."""
    limits = VehicleLimits(thrust_rate_max=rate_max)
    beta, cap = allocation
    J_h, J_z = split_jerks(limits.g, limits.omega_xy_max, rate_max, zdd_min, beta, cap, joint)
    floor = zdd_min + limits.g
    j = np.array([signs[0] * J_h, signs[1] * J_h, signs[2] * J_z])
    for s, f_z in ((reach * min(cap, 25.0), floor + lift), (min(cap, floor), floor)):
        f = np.array([s * math.cos(heading), s * math.sin(heading), f_z])
        assert np.linalg.norm(np.cross(f, j)) / (f @ f) <= limits.omega_xy_max * (1 + 1e-12)
    assert np.linalg.norm(j) <= rate_max * (1 + 1e-12)


@settings(max_examples=500, deadline=None)
@given(share=st.floats(0.0, 1.0), zdd_min=st.floats(-8.8, -0.01), rate_max=st.sampled_from([math.inf, 300.0, 60.0]),
       peak=st.floats(0.0, 30.0), heading=st.floats(0, 2 * math.pi), reach=st.floats(0, 1), lift=st.floats(0, 10),
       signs=st.tuples(*[st.sampled_from([-1.0, 1.0])] * 3))
def test_the_vertical_jerk_of_the_plans_own_cap_keeps_the_rates_within_their_limits(
        share, zdd_min, rate_max, peak, heading, reach, lift, signs):
    """decoupling's "plan's own cap": with ||f_h|| within the horizontal peak, f_z >= zdd_min + g
    and |j_x|, |j_y| within any horizontal jerk the split proof allows, the raised vertical jerk
    keeps ||f x j|| / ||f||^2 <= omega and ||j|| within the thrust rate. The rate is convex in
    j, so the jerk box's corners are the worst; so are the least vertical thrust and, within the
    peak, the horizontal thrust that a vertical jerk turns most."""
    limits = VehicleLimits(thrust_rate_max=rate_max)
    floor = zdd_min + limits.g
    J_h = min((1 - share) * floor * limits.omega_xy_max / math.sqrt(2), rate_max / math.sqrt(2))
    J_z = vertical_jerk(limits.g, limits.omega_xy_max, rate_max, zdd_min, J_h, peak)
    j = np.array([signs[0] * J_h, signs[1] * J_h, signs[2] * J_z])
    for s, f_z in ((reach * peak, floor + lift), (min(peak, floor), floor)):
        f = np.array([s * math.cos(heading), s * math.sin(heading), f_z])
        assert np.linalg.norm(np.cross(f, j)) / (f @ f) <= limits.omega_xy_max * (1 + 1e-12)
    assert np.linalg.norm(j) <= rate_max * (1 + 1e-12)


def test_with_no_horizontal_thrust_the_vertical_jerk_is_the_motors_alone():
    """decoupling's "plan's own cap" at a peak of zero: the vertical jerk turns nothing, so the
    thrust rate bounds it, or JERK_CEILING where that is unbounded; as the peak grows from zero
    the jerk falls from there, continuously."""
    g, omega, zdd_min, J_h = 9.81, 10.0, -5.0, 20.0
    assert vertical_jerk(g, omega, math.inf, zdd_min, J_h, 0.0) == JERK_CEILING
    assert vertical_jerk(g, omega, 300.0, zdd_min, J_h, 0.0) == pytest.approx(math.sqrt(300.0 ** 2 - 2 * J_h ** 2))
    peaks = (5e-324, 1e-12, 1e-6, 1e-4, 1e-3, 0.05, 1.0)
    jerks = [vertical_jerk(g, omega, math.inf, zdd_min, J_h, p) for p in peaks]
    assert jerks[:3] == [JERK_CEILING] * 3 and jerks == sorted(jerks, reverse=True) and jerks[-1] < 200.0
    floor = zdd_min + g  # near zero the split bound's (omega - sqrt(2) J_h / F) / c(H), or a little more
    split = (omega - math.sqrt(2) * J_h / floor) * (1e-6 + floor ** 2) / 1e-3
    assert split <= vertical_jerk(g, omega, math.inf, zdd_min, J_h, 1e-3) <= split * (1 + 1e-6)


@pytest.mark.parametrize("lean", [0.0, 0.2, 0.5, 1.5])
def test_peak_frees_the_vertical_jerk_of_a_climb_from_any_near_hover(lean):
    """Issue 11: a climb from a hover, whose horizontal plans stay at zero, gets under ``peak``
    a vertical jerk that turns nothing, so only the ceiling bounds it (2 m up from rest: 0.920 s,
    ``capped``'s smallest cap 0.959 s, ``split`` 1.161 s),
    and where the initial horizontal acceleration is beyond a cap of ``capped``, the vertical jerk
    follows it instead of falling to the next cap's (2 m up leaning at 0.2, 0.5, 1.5 m/s^2:
    1.002, 1.046, 1.139 s, against ``capped``'s 1.019, 1.089, 1.192 s)."""
    start = InitialState(np.zeros(3), acc=np.array([lean, 0.0, 0.0]))
    durations = {}
    for mode in ("peak", "split", "capped"):
        p = Generator(VehicleLimits(), PlannerSettings(jerk_bound=mode)).plan(start, np.array([0, 0, 2.0]))
        verdict = verify(p)
        assert verdict.feasible, verdict.reasons
        assert p.vertical_raised == (mode == "peak")
        durations[mode] = p.duration
    assert durations["peak"] <= durations["capped"] * (1 + 1e-3)
    if lean == 0.0:
        assert durations["peak"] < 0.85 * durations["split"]
    else:
        assert durations["peak"] < 0.985 * durations["capped"]


@pytest.mark.parametrize("cap", [0.05, 0.3, 1.0, 5.0])
def test_from_the_alpha_z_floor_up_the_horizontal_bounds_are_within_the_cap(cap):
    limits = VehicleLimits()
    floor = alpha_z_floor(limits.a_max, limits.g, cap)
    for alpha_z in np.linspace(floor, 1.0, 7)[:-1]:
        for alpha_x in (0.01, 0.5, 0.99):
            x_max, y_max, _ = steady_bounds(limits.a_max, limits.g, alpha_x, alpha_z)
            assert math.hypot(x_max, y_max) <= cap * (1 + 1e-9)


def hover_states():
    """Near-hover starts whose horizontal acceleration is within the capped allocations' caps."""
    return st.builds(lambda pos, vel, acc: InitialState(np.array(pos), np.array(vel), np.array(acc)),
                     st.tuples(*[st.floats(-10, 10)] * 3), st.tuples(*[st.floats(-1, 1)] * 3),
                     st.tuples(st.floats(-0.04, 0.04), st.floats(-0.04, 0.04), st.floats(-1, 1)))


@settings(max_examples=300, deadline=None)
@given(state=hover_states(), rate_max=st.sampled_from([math.inf, 300.0, 60.0]),
       mode=st.sampled_from(["capped", "peak"]))
def test_split_plans_from_near_hover_are_feasible_with_their_thrust_rate(state, rate_max, mode):
    """Where every cap is open to the search, and the plan's own cap small (issue 11): the
    verifier passes each plan, the thrust rate included."""
    limits = VehicleLimits(thrust_rate_max=rate_max)
    p = Generator(limits, PlannerSettings(jerk_bound=mode)).plan(state, np.zeros(3))
    verdict = verify(p)
    assert verdict.feasible, verdict.reasons
    assert verdict.max_thrust_rate <= rate_max * (1 + 1e-9)


def test_the_verifier_refuses_a_plan_whose_thrust_changes_faster_than_the_motors():
    fast = plan((0.0, 0.0, 2.0), jerk_bound="capped")
    assert verify(fast).max_thrust_rate > 200.0
    slow_motors = VehicleLimits(thrust_rate_max=200.0)
    verdict = verify(replace(fast, limits=slow_motors))
    assert not verdict.feasible and any("thrust rate" in r for r in verdict.reasons)
    within = Generator(slow_motors, PlannerSettings(jerk_bound="capped")).plan(REST, np.array([0.0, 0.0, 2.0]))
    assert verify(within).feasible and within.duration > fast.duration


@pytest.mark.parametrize("mode, vertical_gain", [("split", 0.9), ("capped", 0.75), ("peak", 0.75)])
@pytest.mark.parametrize("target", [(0.0, 0.0, 2.0), (0.0, 0.0, -5.0), (5.0, 0.0, 5.0), (10.0, 0.0, 0.0)])
def test_the_split_jerk_bounds_are_never_slower_than_tight_and_still_feasible(target, mode, vertical_gain):
    """Issue 11: on vertical moves the split bounds free the thrust's magnitude (2 m up: 1.39 s
    tight, 1.16 s split, 0.96 s capped and peak, against a minimum of 0.92 s); the verifier,
    which knows nothing of how the plan was made, passes them."""
    tight = plan(target, jerk_bound="tight")
    split = plan(target, jerk_bound=mode)
    verdict = verify(split)
    assert verdict.feasible, verdict.reasons
    assert split.duration <= tight.duration * (1 + 1e-9)
    if target[0] == 0.0:
        assert split.duration < vertical_gain * tight.duration


@pytest.mark.parametrize("target", [(3.0, 0.0, 5.0), (5.0, 0.0, -2.0), (0.0, 0.0, 2.0), (2.0, 0.0, 0.0)])
def test_verified_is_never_slower_than_capped_and_passes_the_verifier(target):
    """Issue 11: ``verified`` raises the proven allocations at every zdd_min while the verifier
    passes (3 m across 5 m up: 2.019 s tight, 1.862 capped, 1.823 peak, 1.726 verified)."""
    capped = plan(target, jerk_bound="capped")
    verified = plan(target, jerk_bound="verified")
    assert verify(verified).feasible
    assert verified.duration <= capped.duration * (1 + 1e-12)
    if target[0] and target[2]:  # a diagonal: where the proofs leave the most to the verifier
        assert verified.duration < 0.95 * capped.duration


@settings(max_examples=40, deadline=None)
@given(state=initial_states(), optimize=st.sampled_from(["full", "alpha", "none"]))
def test_verified_plans_from_random_states_pass_the_verifier(state, optimize):
    assume(has_vertical_margin(state))
    p = Generator(VehicleLimits(), PlannerSettings(jerk_bound="verified", optimize=optimize)).plan(
        state, np.zeros(3), max_evaluations=3000)
    verdict = verify(p)
    assert verdict.feasible, verdict.reasons
    assert verdict.end_position_error < 1e-6
