"""``skylap fly intercept``: meet thrown balls mid-flight (issue 13, thesis Paper III)."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace

from .common import CliError, parse_vector, positive_int


def add_parser(sub) -> None:
    p = sub.add_parser("intercept", help="meet thrown balls mid-flight, then rest (Paper III)")
    p.add_argument("--throws", type=positive_int("--throws"), default=10, help="balls to throw")
    p.add_argument("--fast-time", action="store_true",
                   help="fly in fast time against the SITL vehicle in this process (the only mode so far)")
    p.add_argument("--start", default="0,0,-3", metavar="N,E,D", help="where the vehicle hovers [m]")
    p.add_argument("--seed", type=int, default=0, help="seed of the throws and the SITL's noise")
    p.add_argument("--config", default=None, help="TOML file: [service], [core], [limits]")
    p.add_argument("--sitl-config", default=None,
                   help="TOML file: the SITL's [vehicle], [plant] and [ball] (the launcher) tables")
    p.add_argument("--json", action="store_true", help="last stdout line: JSON summary")


def run(args) -> int:
    from protocol.frames import ned_to_zup
    from service.config import service_config, vehicle_config
    from service.core import FlightCore
    from service.interception import InterceptRunner, fly_throws
    from sitl.vehicle import SimVehicle

    if not args.fast_time:
        raise CliError("fly intercept: only --fast-time is available so far (over UDP: not yet)")
    start = parse_vector(args.start, "--start")
    config = service_config(args.config, {})
    vehicle_cfg = vehicle_config(args.sitl_config, {"seed": args.seed})
    vehicle_cfg = replace(vehicle_cfg, ball=replace(vehicle_cfg.ball, throws=args.throws, seed=args.seed))
    vehicle = SimVehicle.hovering(vehicle_cfg, pos_ned=tuple(start))

    def runner():
        core = FlightCore(config.core, config.geofence())
        core.set_target(ned_to_zup(start))
        return InterceptRunner(core)

    results = []
    for result in fly_throws(runner, vehicle, args.throws):
        results.append(result)
        print(f"throw {result['throw']}: {result['phase']}, miss {result['miss_m'] * 100:.1f} cm at t̂ "
              f"{result['t_hat_after_release_s']:.2f} s after release, predicted point moved "
              f"{result['q_hat_shift_m'] * 100:.0f} cm", file=sys.stderr if args.json else sys.stdout)
    feasible = [r for r in results if r["feasible"]]
    hits = [r for r in feasible if r["miss_m"] < 0.05]
    summary = {"throws": results, "feasible": len(feasible), "hits_within_5cm": len(hits),
               "hit_fraction_of_feasible": len(hits) / len(feasible) if feasible else math.nan}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{len(hits)} of {len(feasible)} feasible throws met within 5 cm ({args.throws} thrown)")
    return 0
