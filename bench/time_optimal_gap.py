"""Issue 11's first step: where the generator's time goes, per kind of maneuver, against the
certified minimum time (Paper I, ``service.planning.timeoptimal``), on 40 hover-to-hover moves.

For each move: the minimum time (flips allowed, and without), the generator's plan in `tight`,
`verified` and `split`, and `tight` with the rate limit raised to 10,000 rad/s (the same thrust box, the
jerk bound effectively gone). Their ratios split the gap into the jerk bound's part and the rest
(the per-axis decoupling, and braking without a flip).

    python bench/time_optimal_gap.py
"""

from __future__ import annotations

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


def main() -> None:
    vehicle = Vehicle2D(TABLE_1.a_min, TABLE_1.a_max, TABLE_1.omega_xy_max)
    began = time.perf_counter()
    print("kind                  n   tight/min med worst   verified/min med worst   split/min med worst   "
          "tight/(unlimited jerk) med worst   (unlimited jerk)/min med worst   min(no flip)/min worst")
    every = []
    for kind, moves in KINDS.items():
        rows = []
        for across, up in moves:
            minimum = solve(vehicle, Boundary.rest_to_rest(across, up))
            no_flip = solve(vehicle, Boundary.rest_to_rest(across, up), flips=0)
            assert minimum.certified and no_flip.certified, (across, up)
            tight = generator_duration(TABLE_1, JerkBound.TIGHT, across, up)
            verified = generator_duration(TABLE_1, JerkBound.VERIFIED, across, up)
            split = generator_duration(TABLE_1, JerkBound.SPLIT, across, up)
            free = generator_duration(UNLIMITED_JERK, JerkBound.TIGHT, across, up)
            rows.append((tight / minimum.duration, verified / minimum.duration, split / minimum.duration,
                         tight / free, free / minimum.duration, no_flip.duration / minimum.duration))
        r = np.array(rows)
        every.append(r)
        cells = "   ".join(f"{np.median(r[:, k]):.2f} {np.max(r[:, k]):.2f}" for k in range(5))
        print(f"{kind:20s} {len(r):2d}   {cells}   {np.max(r[:, 5]):.2f}")
    r = np.vstack(every)
    cells = "   ".join(f"{np.median(r[:, k]):.2f} {np.max(r[:, k]):.2f}" for k in range(5))
    print(f"{'all':20s} {len(r):2d}   {cells}   {np.max(r[:, 5]):.2f}")
    print(f"({time.perf_counter() - began:.0f} s)")


if __name__ == "__main__":
    main()
