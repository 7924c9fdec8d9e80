"""Issue 11: where the generator's time goes, per kind of maneuver, against the certified
minimum time (Paper I, ``service.planning.timeoptimal``), on 40 hover-to-hover moves.

For each move: the minimum time (flips allowed, and without), the generator's plan in each jerk
mode, `capped` also with the motors' thrust rate bounded (the minimum time has none: its thrust is
an input), and `tight` with the rate limit raised to 10,000 rad/s (the same thrust box, the jerk
bound effectively gone). Their ratios split the gap into the jerk bound's part and the rest (the
per-axis decoupling, and braking without a flip).

    python bench/time_optimal_gap.py [--thrust-rate 300]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from service.optimality import TABLE_1, generator_duration
from service.planning.decoupling import JerkBound, VehicleLimits
from service.planning.timeoptimal import Boundary, Vehicle2D, solve

UP = (0.2, 0.5, 1.0, 2.0, 3.0, 5.0, 8.0)
ACROSS = (0.2, 0.5, 1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0)
DIAGONAL = ((1.0, 1.0), (2.0, 1.0), (1.0, 3.0), (3.0, 5.0), (5.0, 2.0), (5.0, 5.0), (10.0, 3.0), (10.0, 10.0))
KINDS = {
    "vertical up": [(0.0, z) for z in UP],
    "vertical down": [(0.0, -z) for z in UP],
    "horizontal": [(x, 0.0) for x in ACROSS],
    "diagonal, climbing": list(DIAGONAL),
    "diagonal, descending": [(x, -z) for x, z in DIAGONAL],
}
UNLIMITED_JERK = VehicleLimits(a_min=TABLE_1.a_min, a_max=TABLE_1.a_max, omega_xy_max=10_000.0)
MODES = (JerkBound.TIGHT, JerkBound.VERIFIED, JerkBound.SPLIT, JerkBound.CAPPED, JerkBound.PEAK)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--thrust-rate", type=float, default=300.0,
                        help="[m/s^3] the motors' thrust rate of the last capped column")
    args = parser.parse_args()
    motors = dataclasses.replace(TABLE_1, thrust_rate_max=args.thrust_rate)
    vehicle = Vehicle2D(TABLE_1.a_min, TABLE_1.a_max, TABLE_1.omega_xy_max)
    columns = [f"{mode.value}/min" for mode in MODES] + [
        f"capped {args.thrust_rate:g} m/s^3/min", "tight/(unlimited jerk)", "(unlimited jerk)/min"]
    began = time.perf_counter()
    print("median and worst per kind; the last column is min(no flip)/min, worst")
    print(f"{'kind':20s}  n   " + "   ".join(columns))
    every = []
    for kind, moves in KINDS.items():
        rows = []
        for across, up in moves:
            minimum = solve(vehicle, Boundary.rest_to_rest(across, up))
            no_flip = solve(vehicle, Boundary.rest_to_rest(across, up), flips=0)
            assert minimum.certified and no_flip.certified, (across, up)
            plans = [generator_duration(TABLE_1, mode, across, up) for mode in MODES]
            plans.append(generator_duration(motors, JerkBound.CAPPED, across, up))
            tight = plans[0]
            free = generator_duration(UNLIMITED_JERK, JerkBound.TIGHT, across, up)
            rows.append([p / minimum.duration for p in plans]
                        + [tight / free, free / minimum.duration, no_flip.duration / minimum.duration])
        every.append(np.array(rows))
        print_row(kind, every[-1])
    print_row("all", np.vstack(every))
    print(f"({time.perf_counter() - began:.0f} s)")


def print_row(kind: str, r: np.ndarray) -> None:
    cells = "   ".join(f"{np.median(r[:, k]):.2f} {np.max(r[:, k]):.2f}" for k in range(r.shape[1] - 1))
    print(f"{kind:20s} {len(r):2d}   {cells}   {np.max(r[:, -1]):.2f}", flush=True)


if __name__ == "__main__":
    main()
