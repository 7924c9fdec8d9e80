"""Issue 13's checks of the interception planner (thesis Paper III), at scale:

1. the 1-D interception against an independent discretised LP (tests/service/planning/
   intercept_lp.py): on random cases, the LP's shortest time to rest is never more than 1 %
   shorter, and its reachable interval against the exact one (relative gap at three step counts);
2. the 3-D planner's compute time (median and p99) on random interceptions from hover, against
   the 10 ms of a 100 Hz tick, and the share of returned plans the rigorous verifier passes.

    python bench/intercept.py [--cases 3000] [--plans 300]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests", "service", "planning"))
from intercept_lp import reachable_lp, shortest_rest_lp  # noqa: E402

from service.planning.axis import AccelBound  # noqa: E402
from service.planning.decoupling import VehicleLimits  # noqa: E402
from service.planning.inputs import verify  # noqa: E402
from service.planning.intercept import Case, InterceptionError, intercept_axis, plan_interception, reachable_interval  # noqa: E402

LOWER, UPPER, JERK = -6.0, 8.0, 40.0


def one_axis(cases: int, rng) -> None:
    better, ratios, waits = 0, [], 0
    started = time.perf_counter()
    for k in range(cases):
        p0, v0 = rng.uniform(-2, 2), rng.uniform(-3, 3)
        a0 = rng.uniform(0.8 * LOWER, 0.8 * UPPER)
        t_hat = rng.uniform(0.2, 1.5)
        lo, hi = reachable_interval(p0, v0, a0, JERK, AccelBound.constant(LOWER), AccelBound.constant(UPPER), t_hat)
        q_hat = rng.uniform(lo, hi)
        found = intercept_axis(p0, v0, a0, JERK, AccelBound.constant(LOWER), AccelBound.constant(UPPER), t_hat, q_hat)
        if found.case is Case.WAIT:
            waits += 1
            continue
        lp = shortest_rest_lp(p0, v0, a0, JERK, LOWER, UPPER, t_hat, q_hat, 3 * found.time_to_rest)
        ratios.append(lp / found.time_to_rest)
        better += lp < 0.99 * found.time_to_rest
        if (k + 1) % 250 == 0:
            print(f"  {k + 1}/{cases} cases, {time.perf_counter() - started:.0f} s", flush=True)
    r = np.array(ratios)
    if len(r):
        print(f"1-D interception vs LP on {cases} cases ({waits} WAIT, {len(r)} PASS): LP / ours median "
              f"{np.median(r):.4f}, min {r.min():.4f}, max {r.max():.4f}; LP more than 1 % sooner: {better}")
    errors = {200: [], 400: [], 800: [], 1600: []}
    for _ in range(30):
        p0, v0, a0 = rng.uniform(-2, 2), rng.uniform(-3, 3), rng.uniform(0.8 * LOWER, 0.8 * UPPER)
        t_hat = rng.uniform(0.2, 1.5)
        lo, hi = reachable_interval(p0, v0, a0, JERK, AccelBound.constant(LOWER), AccelBound.constant(UPPER), t_hat)
        for n in errors:
            lp_lo, lp_hi = reachable_lp(p0, v0, a0, JERK, LOWER, UPPER, t_hat, n=n)
            errors[n].append(max(lp_lo - lo, hi - lp_hi) / (hi - lo))
    print("reachable interval, LP vs exact, worst relative gap of 30 cases: " +
          ", ".join(f"{n} steps {max(e):.2e}" for n, e in errors.items()))


def three_axes(plans: int, rng) -> None:
    limits = VehicleLimits()
    times, verified, unreachable, errors, refused = [], 0, 0, [], []
    plan_interception(limits, np.zeros(3), np.zeros(3), np.zeros(3), np.array([1.0, 0, 0]), 1.0)  # compile
    for _ in range(plans):
        q = rng.uniform([-6, -6, -3], [6, 6, 3])
        t_hat = rng.uniform(0.5, 2.5)
        started = time.perf_counter()
        try:
            found = plan_interception(limits, np.zeros(3), np.zeros(3), np.zeros(3), q, t_hat)
        except InterceptionError:
            unreachable += 1
            refused.append(time.perf_counter() - started)
            continue
        times.append(time.perf_counter() - started)
        verified += verify(found.plan).feasible
        errors.append(found.intercept_error)
    t, r = np.array(times) * 1000, np.array(refused) * 1000
    print(f"3-D from hover, {plans} random points within 6 m (N, E) and 3 m (up) at t̂ 0.5-2.5 s: {plans - unreachable} "
          f"intercepted, {unreachable} refused (unreachable); verifier passed {verified} of {plans - unreachable}; "
          f"worst miss at t̂ {max(errors):.1e} m; compute of an interception median {np.median(t):.1f} ms, "
          f"p99 {np.percentile(t, 99):.1f} ms, of a refusal median {np.median(r):.1f} ms, p99 "
          f"{np.percentile(r, 99):.1f} ms (a 100 Hz tick has 10 ms)")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--cases", type=int, default=3000)
    parser.add_argument("--plans", type=int, default=300)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    three_axes(args.plans, rng)
    one_axis(args.cases, rng)


if __name__ == "__main__":
    main()
