"""Planner speed on this machine: medians and p99 over random initial states (Paper II Sec. 8.2).

    python bench/plan_speed.py [--n 2000] [--json]

Targets (issue "Foundation"): minimal 3-D plan < 50 us, full optimisation < 5 ms. The thesis
reports 24.6 us for the minimal plan in compiled code on a 2011 laptop. Issue 13: the
interception plan must fit a 100 Hz tick (10 ms), both from scratch (random points from hover,
as in ``bench/intercept.py``) and as the mission replans it every tick (warm started from the last
tick's, the state 10 ms along the last plan, t̂ 10 ms nearer, q̂ moved by a few mm). Issue 9 asks for ratios
against ruckig's Python calls in the same run: one 1-D solve <= 3x ruckig's 1-DoF call, a
minimal 3-D plan <= 5x its 3-DoF call (ruckig plans a different problem, to a target state with
symmetric box limits; it is the well-kept reference for what one Python call can cost).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from service.core import CoreConfig  # noqa: E402
from service.planning.axis import AccelBound, AxisProblem, solve  # noqa: E402
from service.planning.decoupling import DecouplingParams, JerkBound, VehicleLimits  # noqa: E402
from service.planning.generator import (Generator, InitialState, PlannerSettings, plan_batch,  # noqa: E402
                                        warm_up)
from service.planning.intercept import InterceptionError, plan_interception  # noqa: E402


#: the modes proven by a bound the daemon plans with or from (README, "Which jerk mode the daemon
#: plans with"); its third, ``verified``, is timed within the daemon's budget
DAEMON_MODES = (JerkBound.SPLIT, JerkBound.PEAK)


def random_states(rng, n, limits):
    out = []
    while len(out) < n:
        thrust = rng.uniform(limits.a_min + 1, limits.a_max - 1)
        tilt = rng.uniform(0, math.radians(40))
        h = rng.uniform(-math.pi, math.pi)
        f = thrust * np.array([math.sin(tilt) * math.cos(h), math.sin(tilt) * math.sin(h), math.cos(tilt)])
        out.append(InitialState(rng.uniform(-10, 10, 3), rng.uniform(-6, 6, 3), f - [0, 0, limits.g]))
    return out


def timed(fn, items):
    times = []
    for item in items:
        t0 = time.perf_counter()
        fn(item)
        times.append(time.perf_counter() - t0)
    us = np.array(times) * 1e6
    return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99))}


def interception_calls(rng, limits, n: int, ticks: int = 30):
    """Compute of interceptions from hover to random points (the first of each sequence) and of
    the per-tick replans that follow each, in microseconds."""
    first, replans, started = [], [], 0
    plan_interception(limits, np.zeros(3), np.zeros(3), np.zeros(3), np.array([1.0, 0, 0]), 1.0)  # compile
    while started < n:
        q, t_hat = rng.uniform([-4, -4, -2], [4, 4, 2]), rng.uniform(0.6, 1.5)
        t0 = time.perf_counter()
        try:
            last = plan_interception(limits, np.zeros(3), np.zeros(3), np.zeros(3), q, t_hat)
        except InterceptionError:
            continue
        first.append(time.perf_counter() - t0)
        started += 1
        for _ in range(ticks):
            pos, vel, acc, _ = (x[0] for x in last.plan.sample(0.01))
            q, t_hat = q + rng.normal(0.0, 0.005, 3), t_hat - 0.01
            t0 = time.perf_counter()
            try:
                last = plan_interception(limits, pos, vel, acc, q, t_hat, warm_start=last)
            except InterceptionError:
                break
            finally:
                replans.append(time.perf_counter() - t0)

    def stats(seconds):
        us = np.array(seconds) * 1e6
        return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)), "n": len(us)}
    return stats(first), stats(replans)


def ruckig_calls(states, dofs: int):
    """Time ruckig's offline ``calculate`` for ``dofs`` axes of each state, to rest at the origin."""
    import ruckig

    otg, inp, traj = ruckig.Ruckig(dofs), ruckig.InputParameter(dofs), ruckig.Trajectory(dofs)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [1e9] * dofs, [8.0] * dofs, [30.0] * dofs
    inp.target_position = inp.target_velocity = inp.target_acceleration = [0.0] * dofs

    def call(s):
        inp.current_position, inp.current_velocity = list(s.pos[:dofs]), list(s.vel[:dofs])
        inp.current_acceleration = [0.0] * dofs
        otg.calculate(inp, traj)

    return timed(call, states)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    warm_up()
    rng = np.random.default_rng(0)
    limits = VehicleLimits()
    states = random_states(rng, args.n, limits)
    axis_problems = [AxisProblem(s.pos[0], s.vel[0], 0.0, 30.0, AccelBound.constant(-8.0),
                                 AccelBound.constant(8.0)) for s in states]
    gen_fixed = Generator(limits, PlannerSettings(optimize="none", frame_yaw=0.0))
    params = DecouplingParams(1 / math.sqrt(2), 0.5, -4.4)
    gen_full = Generator(limits, PlannerSettings())
    target = np.zeros(3)
    res = {
        "axis_solve_us": timed(solve, axis_problems),
        "plan_minimal_us": timed(lambda s: gen_fixed.plan_fixed(s, target, params), states),
        "plan_full_us": timed(lambda s: gen_full.plan(s, target), states[: max(args.n // 4, 50)]),
    }
    for mode in DAEMON_MODES:  # from scratch as the full plan above, one mode after the other
        gen = Generator(limits, PlannerSettings(jerk_bound=mode))
        res[f"plan_full_{mode.value}_us"] = timed(lambda s: gen.plan(s, target), states[: max(args.n // 4, 50)])
    verified, budget = Generator(limits, PlannerSettings(jerk_bound=JerkBound.VERIFIED)), CoreConfig().plan_evaluations
    res["plan_verified_budget_us"] = timed(lambda s: verified.plan(s, target, max_evaluations=budget),
                                           states[: max(args.n // 4, 50)])
    res["intercept_first_us"], res["intercept_replan_us"] = interception_calls(rng, limits, max(args.n // 20, 20))
    res["ruckig_1dof_us"] = ruckig_calls(states, 1)
    res["ruckig_3dof_us"] = ruckig_calls(states, 3)
    pos = np.array([s.pos for s in states])
    vel = np.array([s.vel for s in states])
    acc = np.array([s.acc for s in states])
    plan_batch(gen_fixed, pos[:2], vel[:2], acc[:2], target)  # compile outside the timing
    t0 = time.perf_counter()
    for _ in range(5):
        plan_batch(gen_fixed, pos, vel, acc, target)
    res["batch_plans_per_s"] = 5 * len(states) / (time.perf_counter() - t0)
    if args.json:
        print(json.dumps(res))
        return
    for key in ("axis_solve_us", "ruckig_1dof_us", "plan_minimal_us", "ruckig_3dof_us", "plan_full_us",
                *(f"plan_full_{mode.value}_us" for mode in DAEMON_MODES), "plan_verified_budget_us",
                "intercept_first_us", "intercept_replan_us"):
        print(f"{key:23s} median {res[key]['median']:9.1f} us   p99 {res[key]['p99']:9.1f} us")
    print(f"batch_plans_per_s {res['batch_plans_per_s']:.0f} (minimal plans, compiled loop)")
    print(f"ratios: minimal/50us target = {res['plan_minimal_us']['median'] / 50:.2f}, "
          f"full/5ms target = {res['plan_full_us']['median'] / 5000:.2f}, "
          + ", ".join(f"{mode.value} {res[f'plan_full_{mode.value}_us']['median'] / 5000:.2f}" for mode in DAEMON_MODES))
    first, replan = res["intercept_first_us"], res["intercept_replan_us"]
    print(f"interception / 10 ms tick (p99): from scratch {first['p99'] / 1e4:.2f} ({first['n']} plans), "
          f"replanned per tick {replan['p99'] / 1e4:.2f} ({replan['n']} replans)")
    one = res["axis_solve_us"]["median"] / res["ruckig_1dof_us"]["median"]
    three = res["plan_minimal_us"]["median"] / res["ruckig_3dof_us"]["median"]
    print(f"ratios to ruckig (medians, same run): 1-D solve / 1-DoF = {one:.2f} (target <= 3), "
          f"minimal 3-D plan / 3-DoF = {three:.2f} (target <= 5)")


if __name__ == "__main__":
    main()
