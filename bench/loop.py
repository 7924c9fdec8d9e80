"""Real-time loop figures under load: the daemon flies ``skylap sitl`` (its own process) with K
busy processes beside it, and prints tick period jitter, compute time and estimate-to-command
latency (p50, p99), missed deadlines, the arrival ratio, the hold figures and the failsafes, as
medians over ``--runs`` flights, with their ratio to issue 9's targets. No pass/fail: shared
machines are noisy.

    python bench/loop.py --load 1            # one busy process beside the flight
    python bench/loop.py --load 2 --realtime # two, with SCHED_FIFO and locked memory if permitted
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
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
from service.realtime import request_realtime  # noqa: E402
from sitl.plant import PlantConfig  # noqa: E402

TARGETS = {"period_jitter_p99_ms": 2.0, "compute_p50_ms": 0.25, "compute_p99_ms": 1.5,
           "missed_pct": 0.5, "arrival_ratio": 1.15}
QUIET_COMPUTE_P99_MS = 1.0  #: issue 9's compute p99 target without load (1.5 ms beside it)


def targets(load: int) -> dict[str, float]:
    """Issue 9's targets for a flight beside ``load`` busy processes."""
    return TARGETS if load else {**TARGETS, "compute_p99_ms": QUIET_COMPUTE_P99_MS}


async def flight(connect: str, rate_hz: float, hold: float, jerk_bound: str) -> dict:
    defaults = CoreConfig()
    auto = jerk_bound == AUTO
    core = defaults if auto else replace(defaults, planner=replace(defaults.planner, jerk_bound=jerk_bound))
    service = Service(ServiceConfig(connect=connect, rate_hz=rate_hz, zenoh=False, log_dir=None, core=core,
                                    jerk_bound_auto=auto))
    await service.start()
    try:
        await service.wait_vehicle(timeout=30)
        await fly_waypoints(service, [(0, 0, -5)], FlySettings(hold=1.0, land=False))
        goto = await fly_waypoints(service, [(10, 0, -8)], FlySettings(hold=hold, land=False))
    finally:
        loop = await service.stop()
    ratio = goto["flight_time_s"] / goto["first_plan_duration_s"] if goto["reached"] else float("nan")
    return {**loop, "missed_pct": 100.0 * loop["missed_deadlines"] / max(1, loop["ticks"] + loop["missed_deadlines"]),
            "reached": goto["reached"], "arrival_ratio": ratio,
            "hold_rms_speed_mps": goto.get("hold", {}).get("rms_speed_mps", float("nan")),
            "hold_rms_rates_radps": goto.get("hold", {}).get("rms_rates_radps", float("nan")),
            "failsafes": service.counters.get("failsafe_episodes", 0),
            "jerk_bound": service.core.config.planner.jerk_bound.value,
            "handed_back": service.handed_back}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rate", type=float, default=100.0)
    parser.add_argument("--hold", type=float, default=10.0)
    parser.add_argument("--load", type=int, default=0, help="busy processes beside the flight")
    parser.add_argument("--realtime", action="store_true")
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--jerk-bound", default=AUTO, choices=(AUTO, *(mode.value for mode in JerkBound)),
                        help="the planner's jerk bound (default: a service file's, auto: by the SITL's mixer)")
    parser.add_argument("--airmode", type=int, choices=(0, 1, 2), default=PlantConfig().airmode,
                        help="the SITL's mixer, PX4's MC_AIRMODE (default: the SITL's)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.realtime:
        for granted, what in request_realtime():
            print(f"realtime: {what}", file=sys.stderr)
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.load)]
    results = []
    try:
        for run in range(args.runs):
            print(f"run {run + 1}/{args.runs}: {args.rate:.0f} Hz, load {args.load}, {args.jerk_bound}, airmode "
                  f"{args.airmode}: take-off, 10 m north + 3 m up, {args.hold:.0f} s hold", file=sys.stderr)
            with running_sitl(plant={"airmode": args.airmode}) as sitl:
                results.append(run_loop(flight(sitl.connect, args.rate, args.hold, args.jerk_bound)))
    finally:
        for proc in busy:
            proc.kill()
    numeric = [k for k, v in results[0].items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    median = {k: float(np.median([r[k] for r in results])) for k in numeric}
    median["reached"] = sum(r["reached"] for r in results)
    if args.json:
        print(json.dumps({"median": median, "runs": results}))
        return
    print(f"{args.runs} run(s), load {args.load}{', realtime' if args.realtime else ''}: medians")
    for key in ("period_jitter_p50_ms", "period_jitter_p99_ms", "compute_p50_ms", "compute_p99_ms",
                "latency_p50_ms", "latency_p99_ms", "missed_pct", "arrival_ratio",
                "hold_rms_speed_mps", "hold_rms_rates_radps", "failsafes"):
        target = targets(args.load).get(key)
        ratio = f"   /target {median[key] / target:.2f}" if target else ""
        print(f"  {key:22s} {median[key]:9.3f}{ratio}")
    print(f"  planned with {', '.join(sorted({r['jerk_bound'] for r in results}))}")
    print(f"  reached {median['reached']}/{args.runs}; ticks {median['ticks']:.0f}, "
          f"missed deadlines {median['missed_deadlines']:.0f}")
    for r in results:
        if r["handed_back"] and "stopping" not in r["handed_back"]:
            print(f"  handed back: {r['handed_back']}")


if __name__ == "__main__":
    main()
