"""Learning figures in fast time (the SITL vehicle, all its effects, no sockets).

    python bench/learning.py sweep     # Paper IV Fig. 6: orders 0,1,2,5,8,10 x models, lambda 0.8
    python bench/learning.py fixed     # Sec. 4.3: figure-eight at 0.7, 10 laps + repeatability, seeds
    python bench/learning.py speed     # Fig. 7: lambda 1.0 from zero; time scaling from 0.8
    python bench/learning.py limits    # issue 16: 0.8 -> 1.0 by Eq. (19), constrained, and retimed, seeds

Prints per-lap RMS figures and ratios; no pass/fail. ``--workers`` runs configurations in
parallel processes (default 2).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from multiprocessing import Pool

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from service.control.position import TrackingGains  # noqa: E402
from service.core import CoreConfig  # noqa: E402
from service.laps import (LapKind, LapRunner, LapSettings, LearningSetup, build_learner,  # noqa: E402
                          repeatability_statistics)
from service.learning.constrained import ConstrainedLearning, InputLimits  # noqa: E402
from service.learning.timing import Retiming  # noqa: E402
from service.fasttime import fly  # noqa: E402
from sitl.vehicle import SimVehicle, VehicleConfig  # noqa: E402


def run(job: dict) -> dict:
    setup = LearningSetup(**job["setup"])
    settings = LapSettings(**job["settings"])
    gains = TrackingGains()
    mission, ilc = build_learner(setup, gains, np.array([0.0, 0.0, 5.0]))
    if job.get("rolloff"):
        k = np.arange(setup.order + 1)
        ilc.harmonic_gain = np.minimum(1.0, job["rolloff"] / np.maximum(k, 1))
    constrained = ConstrainedLearning(InputLimits(gains.thrust_min, gains.thrust_max, gains.rate_max)) \
        if job.get("constrained") else None
    runner = LapRunner(mission, ilc, settings, gains, CoreConfig(plan_deadline=None),  # no wall clock: reproducible
                       constrained=constrained, retiming=Retiming() if job.get("retimed") else None)
    seed = job.get("seed", 0)
    config = VehicleConfig(seed=seed, plant=dataclasses.replace(VehicleConfig().plant, seed=seed))
    vehicle = SimVehicle.hovering(config, (0.0, 0.0, -5.0))
    laps = settings.laps * (settings.settle_laps + settings.measure_laps) + settings.repeatability + 3
    cpu = time.process_time()
    fly(runner, vehicle, 15.0 + laps * mission.nominal_period / min(setup.speed, 1.0) * 1.2,
        on_tick=lambda t, out: runner.done)
    cpu = time.process_time() - cpu
    learnt = [r for r in runner.results if r.kind is LapKind.LEARNING]
    frozen = [r for r in runner.results if r.kind is LapKind.FROZEN]
    limit = repeatability_statistics(runner.results, mission.nominal_period)

    def share(laps, name):
        return [round(100 * getattr(r, name), 1) for r in laps]

    return {"label": job["label"], "rms_mm": [round(r.rms_m * 1000, 1) for r in learnt],
            "speeds": [r.speed for r in learnt], "frozen_mm": [round(r.rms_m * 1000, 1) for r in frozen],
            "repeatability_mm": round(limit.mean * 1000, 1),
            "repeatability_interval_mm": [round(limit.low * 1000, 1), round(limit.high * 1000, 1)],
            "thrust_capped_pct": share(learnt, "thrust_saturated"), "rate_capped_pct": share(learnt, "rate_saturated"),
            "frozen_thrust_capped_pct": share(frozen, "thrust_saturated"),
            "frozen_rate_capped_pct": share(frozen, "rate_saturated"),
            "lap_s": [round(r.lap_time_s, 3) for r in learnt + frozen],
            "aborted": runner.aborted, "simulated_s": vehicle.sim_time, "cpu_s": cpu}


def jobs(kind: str, seeds: int, measure_laps: int = 2, step: str = "schedule") -> list[dict]:
    out = []
    if kind == "sweep":
        for model in ("simple", "full"):
            for order in (0, 1, 2, 5, 8, 10):
                out.append({"label": f"{model} N={order}",
                            "setup": dict(model=model, order=order, speed=0.8),
                            "settings": dict(laps=25, measure_laps=1)})
        out.append({"label": "simple N=10, per-harmonic steps min(1, 5/k)", "rolloff": 5,
                    "setup": dict(model="simple", order=10, speed=0.8),
                    "settings": dict(laps=25, measure_laps=1)})
    elif kind == "fixed":
        for seed in range(seeds):
            out.append({"label": f"seed {seed}", "seed": seed, "setup": dict(step=step),
                        "settings": dict(laps=10, repeatability=15, measure_laps=measure_laps)})
    elif kind == "limits":
        for variant in ("Eq. (19)", "constrained", "retimed"):
            for seed in range(seeds):
                out.append({"label": f"{variant}, seed {seed}", "seed": seed, "setup": dict(speed=0.8, order=5),
                            "constrained": variant != "Eq. (19)", "retimed": variant == "retimed",
                            "settings": dict(laps=35, measure_laps=1, speed_step=0.05, speed_every=5,
                                             speed_max=1.0, repeatability=15)})
    elif kind == "speed":
        out.append({"label": "lambda 1.0 from zero", "setup": dict(speed=1.0, order=5),
                    "settings": dict(laps=10, measure_laps=1)})
        out.append({"label": "time scaling 0.8 + 0.05 every 5, N=5", "setup": dict(speed=0.8, order=5),
                    "settings": dict(laps=40, measure_laps=1, speed_step=0.05, speed_every=5,
                                     speed_max=1.15, repeatability=5)})
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("kind", choices=["sweep", "fixed", "speed", "limits"])
    parser.add_argument("--seeds", type=int, default=6)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--measure-laps", type=int, default=2, help="fixed: laps averaged per iteration")
    parser.add_argument("--step", default="schedule", help="fixed: the step size (as fly lap --step)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    with Pool(args.workers) as pool:
        results = pool.map(run, jobs(args.kind, args.seeds, args.measure_laps, args.step))
    for r in results:
        if args.json:
            print(json.dumps(r))
            continue
        low, high = r["repeatability_interval_mm"]
        print(f"{r['label']}: repeatability {r['repeatability_mm']} mm (95 % {low}-{high})" + (
            f", frozen laps {r['frozen_mm']} (mean {np.mean(r['frozen_mm']):.1f} mm, "
            f"{np.mean(r['frozen_mm']) / r['repeatability_mm']:.2f}x the limit)" if r["frozen_mm"] else ""))
        print(f"  last 5 iterations at the thrust cap {r['thrust_capped_pct'][-5:]} %, rate cap "
              f"{r['rate_capped_pct'][-5:]} %; last lap {r['lap_s'][-1]} s")
        speeds = r["speeds"]
        line = "  RMS mm: " + " ".join(
            (f"[{s:.2f}] " if i == 0 or s != speeds[i - 1] else "") + f"{x:g}"
            for i, (x, s) in enumerate(zip(r["rms_mm"], speeds)))
        print(line)
        if r["aborted"]:
            print(f"  stopped: {r['aborted']}")
    if not args.json:
        sim, cpu = sum(r["simulated_s"] for r in results), sum(r["cpu_s"] for r in results)
        print(f"fast time: {sim:.0f} s simulated in {cpu:.1f} s of CPU, {sim / cpu:.1f}x real time "
              f"per process (issue 9 target >= 20x: ratio {sim / cpu / 20:.2f})")


if __name__ == "__main__":
    main()
