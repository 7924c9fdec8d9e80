"""``skylap fly intercept``: meet thrown balls mid-flight (issue 13, thesis Paper III)."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace

from .common import (CliError, add_fast_time_arguments, add_service_arguments, fast_time_core, parse_vector,
                     positive, positive_int, run_service, service_config, setup_logging)


def add_parser(sub) -> None:
    p = sub.add_parser("intercept", help="meet thrown balls mid-flight, then rest (Paper III)")
    add_service_arguments(p)
    p.add_argument("--throws", type=positive_int("--throws"), default=10, help="balls to meet")
    add_fast_time_arguments(p, "the throws and the SITL's noise", "[vehicle], [plant] and [ball] (the launcher)")
    p.add_argument("--timeout", type=positive("--timeout"), default=30.0,
                   help="over MAVLink: [s] to wait for each throw")
    p.add_argument("--plot", default=None, metavar="F.png",
                   help="one throw's candidates, replans and flight (Paper III Figs. 3 and 4)")
    p.add_argument("--plot-throw", type=positive_int("--plot-throw"), default=None, metavar="N",
                   help="--plot: the throw shown (default: the first one intercepted)")
    p.add_argument("--json", action="store_true", help="last stdout line: JSON summary")


def run(args) -> int:
    start = parse_vector(args.start, "--start")
    config = service_config(args)
    setup_logging(args.verbose)
    say = (lambda text: print(text, file=sys.stderr)) if args.json else print
    records: dict = {}  #: throw -> InterceptRecord
    if args.fast_time:
        results = _fast_time(args, config, start, say, records)
    else:
        # Rate setpoints, as Papers II and III fly: an attitude setpoint lags by the autopilot's
        # attitude loop, which the interception cannot afford (bench/throws.py: 2 of 6 met with it).
        results = run_service(replace(config, setpoint="rates"),
                              lambda service: _over_mavlink(service, args, start, say, records), args.realtime)
        if results is None:
            return 130
    if args.plot:
        _plot(args, results, records, say)
    feasible = [r for r in results if r["feasible"]]
    hits = [r for r in feasible if r["miss_m"] < 0.05]
    summary = {"throws": results, "feasible": len(feasible), "hits_within_5cm": len(hits),
               "hit_fraction_of_feasible": len(hits) / len(feasible) if feasible else math.nan}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{len(hits)} of {len(feasible)} feasible throws met within 5 cm ({len(results)} thrown)")
    return 0


def _plot(args, results: list[dict], records: dict, say) -> None:
    from service.plots import plot_interception

    shown = args.plot_throw or next((r["throw"] for r in results if r["phase"] != "infeasible"), None)
    if shown not in records:
        raise CliError(f"--plot: no throw {shown} flown to plot" if shown else "--plot: no throw was intercepted")
    result = next(r for r in results if r["throw"] == shown)
    miss = f"miss {result['miss_m'] * 100:.1f} cm" if math.isfinite(result["miss_m"]) else "not intercepted"
    plot_interception(records[shown], args.plot, f"throw {shown}: {result['phase']}, {miss}")
    say(f"plot: {args.plot} (throw {shown})")


def _fast_time(args, config, start, say, records: dict) -> list[dict]:
    from protocol.frames import ned_to_zup
    from service.config import vehicle_config
    from service.core import FlightCore
    from service.interception import AT_ONCE, InterceptRunner, fly_throws
    from sitl.vehicle import SimVehicle

    vehicle_cfg = vehicle_config(args.sitl_config, {"seed": args.seed})
    vehicle_cfg = replace(vehicle_cfg, ball=replace(vehicle_cfg.ball, throws=args.throws, seed=args.seed))
    vehicle = SimVehicle.hovering(vehicle_cfg, pos_ned=tuple(start))

    core_config = fast_time_core(config, vehicle_cfg)

    def runner():
        core = FlightCore(core_config, config.geofence())
        core.set_target(ned_to_zup(start))
        made = InterceptRunner(core, AT_ONCE)
        records[len(records) + 1] = made.record
        return made

    results = fly_throws(runner, vehicle, args.throws)
    for r in results:
        say(f"throw {r['throw']}: {r['phase']}, miss {r['miss_m'] * 100:.1f} cm at t̂ "
            f"{r['t_hat_after_release_s']:.2f} s after release, predicted point moved {r['q_hat_shift_m'] * 100:.0f} cm")
    return results


async def _over_mavlink(service, args, start, say, records: dict) -> list[dict]:
    """Take off to ``start``; for each throw, intercept it with a fresh runner, and take the
    SITL's landing report (STATUSTEXT, :data:`sitl.ball.LANDED`) as the truth: the closest
    approach; then back to ``start``."""
    import asyncio
    import time

    from protocol.frames import ned_to_zup
    from service.fly import FlySettings, fly_waypoints
    from service.interception import InterceptRunner
    from sitl.ball import LANDED

    await service.wait_vehicle(timeout=15.0)
    landed: dict[int, float] = {}

    def on_text(msg, now: float) -> None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
        found = LANDED.match(text.rstrip("\x00"))
        if found:
            landed[int(found.group(1))] = float(found.group(2))

    service.link.handlers["STATUSTEXT"] = on_text
    takeoff = await fly_waypoints(service, [start], FlySettings(hold=1.0, land=False), say)
    if not takeoff["reached"]:
        raise CliError(f"fly intercept: the vehicle did not reach {args.start}: {takeoff}")
    results, last = [], 0
    for _ in range(args.throws):
        runner = InterceptRunner(service.core, after_throw=last)
        service.set_controller(runner)
        deadline = time.monotonic() + args.timeout
        while (runner.tracker.throw is None or runner.tracker.throw not in landed) and time.monotonic() < deadline:
            if not service.engaged:
                raise CliError(f"fly intercept: the vehicle was handed back: {service.handed_back}")
            await asyncio.sleep(0.05)
        service.set_controller(None)
        service.core.set_target(ned_to_zup(start))
        throw = runner.tracker.throw
        if throw is None or throw not in landed:
            raise CliError(f"fly intercept: no ball landed within {args.timeout:g} s (is the SITL throwing: [ball] throws?)")
        result = {"throw": throw, **runner.summary(), "closest_m": landed[throw]}
        result["miss_m"] = landed[throw] if result["feasible"] else math.nan
        results.append(result)
        records[throw] = runner.record
        last = throw
        say(f"ball {throw}: {result['phase']}, closest approach {landed[throw] * 100:.1f} cm")
    return results
