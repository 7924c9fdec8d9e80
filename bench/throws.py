"""Issue 13's thrown balls: ``skylap fly intercept`` in fast time (default 100 throws) and over
MAVLink with the real daemon against ``skylap sitl`` (default 10), with the acceptance figure:
of the throws feasible at first detection, the share met within 5 cm (fast time: the miss at
t̂; over MAVLink: the SITL's closest approach).

    python bench/throws.py [--fast 100] [--udp 10] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np

from service.harness import running_sitl


def report(name: str, summary: dict) -> None:
    throws = summary["throws"]
    feasible = [t for t in throws if t["feasible"]]
    miss = np.array([t["miss_m"] for t in feasible]) * 100
    phases = {p: sum(t["phase"] == p for t in throws) for p in sorted({t["phase"] for t in throws})}
    print(f"{name}: {len(throws)} thrown, {len(feasible)} feasible, {summary['hits_within_5cm']} within 5 cm "
          f"({summary['hit_fraction_of_feasible'] * 100:.1f} % of feasible; target 95 %); phases {phases}")
    if len(miss):
        print("  miss median / p90 / p95 / max: " + " / ".join(f"{v:.1f}" for v in np.percentile(miss, [50, 90, 95, 100]))
              + " cm; predicted point's shift median / max: "
              + " / ".join(f"{v * 100:.0f}" for v in np.percentile([t["q_hat_shift_m"] for t in feasible], [50, 100])) + " cm")
        print(f"  choosing t̂: median {np.median([t['choice_ms'] for t in feasible]):.0f} ms, "
              f"max {max(t['choice_ms'] for t in feasible):.0f} ms of compute, over median "
              f"{np.median([t['choice_ticks'] for t in feasible]):.0f} / max {max(t['choice_ticks'] for t in feasible)} "
              f"ticks, dearest tick median {np.median([t['choice_tick_ms'] for t in feasible]):.1f} / max "
              f"{max(t['choice_tick_ms'] for t in feasible):.1f} ms")
        for t in throws:
            if t["aborted"]:
                print(f"  throw {t['throw']} stopped: {t['aborted']}")
        if "compute_ms" in feasible[0]:
            c = [t["compute_ms"] for t in feasible]
            print(f"  replans: median of the throws' medians {np.median([x['median'] for x in c]):.2f} ms, "
                  f"median p99 {np.median([x['p99'] for x in c]):.1f} ms, worst {max(x['max'] for x in c):.1f} ms "
                  f"(a 100 Hz tick: 10 ms)")


def run(args: list[str]) -> dict:
    out = subprocess.run([sys.executable, "-m", "service.cli", "fly", "intercept", *args, "--json"],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--fast", type=int, default=100)
    parser.add_argument("--udp", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.fast:
        report("fast time", run(["--throws", str(args.fast), "--fast-time", "--seed", str(args.seed)]))
    if args.udp:
        ball = {"throws": args.udp, "first_throw": 14.0, "interval": 6.0, "seed": args.seed}
        with running_sitl(ball=ball) as sitl:
            report("over MAVLink", run(["--throws", str(args.udp), "--connect", sitl.connect, "--no-zenoh",
                                        "--log-dir", "logs"]))


if __name__ == "__main__":
    main()
