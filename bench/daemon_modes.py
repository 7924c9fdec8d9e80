"""The daemon's jerk mode flown in real time: ``Service`` against ``skylap sitl`` (its own
process) under one of the SITL's mixers, each mode in its own flights, alternating. Prints per
move the arrival [s] (median and range over the runs), its ratio to the first plan, and the hold
RMS speed. Real time: about 45 s per mode and run.

    python bench/daemon_modes.py --airmode 0 --modes split auto --runs 3
"""

from __future__ import annotations

import argparse
import os
import sys
from collections import defaultdict
from dataclasses import replace

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from service.config import AUTO  # noqa: E402
from service.core import CoreConfig  # noqa: E402
from service.daemon import Service, ServiceConfig  # noqa: E402
from service.fly import FlySettings, fly_waypoints  # noqa: E402
from service.harness import running_sitl  # noqa: E402
from service.loop import run as run_loop  # noqa: E402
from service.planning.decoupling import JerkBound  # noqa: E402

HOVER_NED = (0.0, 0.0, -5.0)
MOVES_NED = {"4 m up": (0, 0, -9), "5 m up": (0, 0, -10), "0.5 m up": (0, 0, -5.5),
             "10 N 3 up": (10, 0, -8), "5 N 5 up": (5, 0, -10)}


async def flights(connect: str, mode: str, hold: float) -> tuple[str, dict]:
    """The mode planned with, and move -> (arrival, first plan, hold RMS speed)."""
    defaults, auto = CoreConfig(), mode == AUTO
    core = defaults if auto else replace(defaults, planner=replace(defaults.planner, jerk_bound=JerkBound(mode)))
    service = Service(ServiceConfig(connect=connect, zenoh=False, log_dir=None, core=core, jerk_bound_auto=auto))
    await service.start()
    figures = {}
    try:
        await fly_waypoints(service, [HOVER_NED], FlySettings(hold=1.0, land=False))
        for name, target in MOVES_NED.items():
            s = await fly_waypoints(service, [target], FlySettings(hold=hold, land=False))
            figures[name] = (s["flight_time_s"] if s["reached"] else float("nan"), s["first_plan_duration_s"],
                             s["hold"]["rms_speed_mps"])
            await fly_waypoints(service, [HOVER_NED], FlySettings(hold=1.0, land=False))
    finally:
        await service.stop()
    return service.core.config.planner.jerk_bound.value, figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--airmode", type=int, choices=(0, 1, 2), default=0, help="the SITL's mixer (MC_AIRMODE)")
    parser.add_argument("--modes", nargs="+", default=["split", AUTO],
                        choices=[AUTO, *(m.value for m in JerkBound)])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--hold", type=float, default=2.0)
    args = parser.parse_args()
    results: dict[str, dict[str, list]] = {mode: defaultdict(list) for mode in args.modes}
    planned = defaultdict(set)
    for run in range(args.runs):
        for mode in args.modes:
            print(f"run {run + 1}/{args.runs}: {mode}, airmode {args.airmode}", file=sys.stderr, flush=True)
            with running_sitl(plant={"airmode": args.airmode}) as sitl:
                used, figures = run_loop(flights(sitl.connect, mode, args.hold))
            planned[mode].add(used)
            for move, row in figures.items():
                results[mode][move].append(row)
    print(f"airmode {args.airmode}, {args.runs} runs: arrival [s] median (range), arrival / first plan, hold RMS")
    for mode in args.modes:
        print(f"{mode} (planned with {', '.join(sorted(planned[mode]))})")
        for move, rows in results[mode].items():
            a = np.array(rows)
            ratio = a[:, 0] / a[:, 1]
            print(f"  {move:10s} {np.median(a[:, 0]):.3f} ({a[:, 0].min():.3f}-{a[:, 0].max():.3f})   "
                  f"{ratio.min():.2f}-{ratio.max():.2f}x   hold {np.median(a[:, 2]):.3f} m/s (max {a[:, 2].max():.3f})")


if __name__ == "__main__":
    main()
