"""Issue 11's flight check: the jerk modes flown by ``FlightCore`` in fast time against the SITL,
from a hover at 5 m, under each of the SITL's mixers (``[plant] airmode``: 2 keeps the torques by
raising the thrust; 0, PX4's own default and the SITL's, never does). Prints, per move and mode, the
arrival (within 0.1 m and 0.1 m/s) and its ratio to the first plan on each seed, and the worst
hold RMS speed. Fast time: about 10 s on two cores.

    python bench/flown_modes.py --modes split capped peak --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from multiprocessing import Pool

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from service.core import CoreConfig, FlightCore  # noqa: E402
from service.fasttime import fly_goto  # noqa: E402
from service.planning.decoupling import JerkBound  # noqa: E402
from service.planning.generator import PlannerSettings  # noqa: E402
from sitl.vehicle import SimVehicle, VehicleConfig  # noqa: E402

HOVER_NED = (0.0, 0.0, -5.0)
MOVES_NED = {"4 m up": (0, 0, -9), "5 m up": (0, 0, -10), "2 m down": (0, 0, -3), "0.5 m up": (0, 0, -5.5),
             "3 N 1 up": (3, 0, -6), "10 N 3 up": (10, 0, -8), "5 N 5 up": (5, 0, -10),
             "5 N 3 down": (5, 0, -2), "2 N": (2, 0, -5), "0.5 N": (0.5, 0, -5)}


def flight(job: tuple[str, int, str, int]) -> tuple[float, float, float]:
    """(first plan, arrival, hold RMS speed) of one move."""
    mode, airmode, move, seed = job
    plant = dataclasses.replace(VehicleConfig().plant, seed=seed, airmode=airmode)
    vehicle = SimVehicle.hovering(VehicleConfig(seed=seed, plant=plant), HOVER_NED)
    core = FlightCore(CoreConfig(plan_deadline=None, planner=PlannerSettings(jerk_bound=JerkBound(mode))))
    f = fly_goto(core, vehicle, MOVES_NED[move], duration=6.0, hold=2.0)
    return f.first_plan, f.arrival, f.rms_speed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--modes", nargs="+", default=["split", "capped", "peak"], choices=[m.value for m in JerkBound])
    parser.add_argument("--airmodes", nargs="+", type=int, default=[2, 0])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    args = parser.parse_args()
    jobs = [(m, a, move, s) for a in args.airmodes for m in args.modes for move in MOVES_NED for s in args.seeds]
    with Pool(os.cpu_count()) as pool:
        results = dict(zip(jobs, pool.map(flight, jobs)))
    for airmode in args.airmodes:
        print(f"airmode {airmode}: arrival [s] (/ first plan) per seed, worst hold RMS speed")
        for move in MOVES_NED:
            cells = []
            for mode in args.modes:
                runs = [results[(mode, airmode, move, s)] for s in args.seeds]
                arrivals = " ".join(f"{arrival:.2f} ({arrival / first:.2f})" for first, arrival, _ in runs)
                cells.append(f"{mode}: {arrivals}, hold {max(r[2] for r in runs):.3f} m/s")
            print(f"  {move:11s} " + " | ".join(cells))


if __name__ == "__main__":
    main()
