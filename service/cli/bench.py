"""``skylap bench optimality``: the generator and the feedback law against the minimum time."""

from __future__ import annotations

import json
import logging
import math
import sys

import numpy as np

from .common import CliError, output_file

PARTS = ("generator", "linear", "thrust")
LINEAR_DISTANCES = (0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0)
THRUSTS = tuple(np.arange(10.0, 30.01, 2.0))


def add_parser(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks against the minimum time (Paper I)")
    kinds = p.add_subparsers(dest="bench", required=True)
    o = kinds.add_parser("optimality", help="generator, feedback law and Paper I's linear controller "
                                            "against certified minimum times")
    o.add_argument("--parts", default=",".join(PARTS),
                   help="comma-separated: generator (with the closed-loop flights), linear (Sec. 6.2), "
                        "thrust (Sec. 6.1)")
    o.add_argument("--no-flights", action="store_true", help="skip FlightCore's fast-time flights")
    o.add_argument("--plot", type=output_file, default=None, help="PNG of the ratios and curves")
    o.add_argument("--json", action="store_true", help="last stdout line: one JSON object")


def run(args) -> int:
    from service import optimality

    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        raise CliError(f"--parts: unknown {', '.join(unknown)}; choose from {', '.join(PARTS)}")
    logging.disable(logging.WARNING)  # the flights' own warnings (failsafes would show in the table)
    say = (lambda text: print(text, file=sys.stderr, flush=True)) if args.json else \
        (lambda text: print(text, flush=True))
    out: dict = {}
    if "generator" in parts:
        modes = [mode.value for mode in optimality.MODES]
        say("maneuver          min [s]  " + "  ".join(f"{m:>5s}" for m in modes)
            + "  (plan / min)   flight [s]  flight / min in planner box")

        def row(i, n, r):
            ratios = "  ".join(f"{r.generator[m] / r.minimum:5.2f}" for m in modes)
            flight = f"{r.flight:6.3f}   {r.flight / r.minimum_planner_box:5.2f}" if math.isfinite(r.flight) \
                else "     -" if args.no_flights else " never"
            say(f"{r.name:16s} {r.minimum:6.3f}{'' if r.certified else '*'}   {ratios}           {flight}")

        rows = optimality.benchmark(row, flights=not args.no_flights)
        out["generator"] = [r.__dict__ for r in rows]
        for mode in modes:
            ratio = np.array([r.generator[mode] / r.minimum for r in rows])
            say(f"{mode:8s}: plan / minimum median {np.median(ratio):.2f}, worst {np.max(ratio):.2f}")
        flown = np.array([r.flight / r.minimum_planner_box for r in rows if math.isfinite(r.flight)])
        if len(flown):
            say(f"flight  : arrival / minimum in the planner's box median {np.median(flown):.2f}, "
                f"worst {np.max(flown):.2f}")
    if "linear" in parts:
        for direction in ("horizontal", "vertical"):
            curve = optimality.linear_benchmark(direction, LINEAR_DISTANCES)
            out[f"linear_{direction}"] = curve
            ratios = [100 * t / m for _, t, m in curve]
            say(f"linear controller, {direction}: settle time / minimum time " +
                ", ".join(f"{d:g} m {r:.0f} %" for (d, _, _), r in zip(curve, ratios)))
    if "thrust" in parts:
        curve = optimality.thrust_benchmark(THRUSTS)
        out["thrust"] = curve
        say("5 m across against the maximum thrust: " +
            ", ".join(f"{a:g} m/s^2 {t:.3f} s{'' if ok else '*'}" for a, t, ok in curve))
    if args.plot:
        from service.plots import plot_optimality

        plot_optimality(out, args.plot)
        say(f"plot: {args.plot}")
    if args.json:
        print(json.dumps(out))
    return 0
