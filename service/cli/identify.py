"""``skylap identify``: a short excitation flight from a hover, the vehicle's models fitted to it,
and the feedback law's settings written as a configuration file (:mod:`service.identify`)."""

from __future__ import annotations

import dataclasses
import json
import sys
import time

from ..files import write_atomically
from .common import (CliError, add_service_arguments, fast_time_core, output_file, parse_vector, positive,
                     positive_int, run_service, service_config, setup_logging)


def add_parser(sub) -> None:
    p = sub.add_parser("identify", help="identify the vehicle from a short flight; write its settings")
    add_service_arguments(p)
    p.add_argument("--out", type=output_file, default="identified.toml",
                   help="configuration file to write: the --config file's tables with the "
                        "identified [core] and [service] keys on top")
    p.add_argument("--start", default=None, metavar="N,E,D",
                   help="hover point the flight starts from (default: here, at least 3 m up)")
    p.add_argument("--box", type=positive("--box"), default=2.5,
                   help="[m] an experiment stops this far from the start; twice it, the failsafe")
    p.add_argument("--rounds", type=positive_int("--rounds"), default=4, help="rounds of experiments, about 9 s each")
    p.add_argument("--plot", type=output_file, default=None, metavar="F.png",
                   help="measured against the fitted models")
    p.add_argument("--json", action="store_true", help="last line: JSON summary")
    p.add_argument("--no-land", action="store_true", help="hand back in HOLD instead of landing")
    p.add_argument("--fast-time", action="store_true",
                   help="fly the built-in SITL vehicle in process, no sockets (--airframe, --seed)")
    p.add_argument("--airframe", default="default", metavar="default|micro|heavy",
                   help="with --fast-time: the SITL airframe profile")
    p.add_argument("--seed", type=int, default=0, help="with --fast-time: the SITL's seed")


def run(args) -> int:
    from service.config import load_toml
    from service.identify.excitation import ExcitationSettings
    from service.identify.fit import identify
    from service.identify.margins import derive, margins
    from service.identify.report import config_text, describe, plot, summary

    settings = ExcitationSettings(rounds=args.rounds, box=args.box)
    start = None if args.start is None else parse_vector(args.start, "--start")
    config = service_config(args)
    setup_logging(args.verbose)
    say = (lambda text: print(text, file=sys.stderr)) if args.json else print
    say(f"identification flight: {settings.rounds} rounds, about {settings.duration():.0f} s, "
        f"within {settings.box:g} m of the start")
    if args.fast_time:
        excitation = _fly_fast_time(args, config, settings, say)
    else:
        excitation = run_service(dataclasses.replace(config, setpoint="rates"),
                                 lambda service: _fly(service, config, settings, start, not args.no_land, say),
                                 args.realtime)
        if excitation is None:
            return 130
    if excitation.aborted:
        raise CliError(f"identification flight stopped: {excitation.aborted} (a hover that drifts off "
                       f"is often a wrong [service] thrust_at_full, {config.thrust_at_full:g} m/s^2 now)")
    started = time.monotonic()
    ident = identify(excitation.recording)
    gain = config.attitude_gains[0] if config.setpoint == "attitude" else 0.0
    derived = derive(ident, gain, config.core.limits.omega_xy_max)
    core = config.core
    default = margins(ident.rate_loop, core.latency, core.rate_lag, core.horizon, gain)
    for line in describe(ident, derived, default):
        say(line)
    say(f"  (fitted in {time.monotonic() - started:.1f} s)")
    base = load_toml(args.config, ("service", "core", "limits"))
    write_atomically(args.out, config_text(derived.tables(), ident, base))
    say(f"wrote {args.out}: fly with --config {args.out}")
    if args.plot is not None:
        plot(excitation.recording, ident, args.plot)
        say(f"wrote {args.plot}")
    if args.json:
        print(json.dumps(summary(ident, derived, default)))
    return 0


def _fly_fast_time(args, config, settings, say):
    from service.core import FlightCore
    from service.identify.excitation import fly_in_fast_time
    from sitl.airframes import PROFILES
    from sitl.vehicle import SimVehicle, VehicleConfig

    if args.airframe not in PROFILES:
        raise CliError(f"--airframe must be one of {', '.join(PROFILES)}, got {args.airframe!r}")
    base = VehicleConfig(seed=args.seed, rate_noise=0.02,
                         plant=dataclasses.replace(VehicleConfig().plant, seed=args.seed))
    flown = PROFILES[args.airframe].apply(base)
    vehicle = SimVehicle.hovering(flown, (0.0, 0.0, -5.0))
    # The configuration's thrust_at_full is the service's belief; the fit measures the truth.
    core = FlightCore(fast_time_core(config, flown))
    excitation = fly_in_fast_time(core, vehicle, config.thrust_at_full, settings)
    say(f"flew {vehicle.sim_time:.1f} s in fast time ({args.airframe}, seed {args.seed}, gyro noise 0.02 rad/s)")
    return excitation


async def _fly(service, config, settings, start, land, say):
    import asyncio

    import numpy as np

    from protocol.frames import zup_to_ned
    from service.fly import FlySettings, fly_waypoints
    from service.identify.excitation import Excitation

    await service.wait_vehicle(timeout=15.0)
    if start is None:
        here = zup_to_ned(service.estimate().pos)
        start = np.array([here[0], here[1], min(here[2], -3.0)])
    summary = await fly_waypoints(service, [start], FlySettings(hold=1.0, land=False), say)
    if not summary["reached"]:
        raise CliError(f"did not reach the start {start.tolist()}: {summary.get('error')}")
    excitation = Excitation(service.core, config.thrust_at_full, settings)
    service.set_controller(excitation)
    phase, deadline = None, time.monotonic() + settings.duration() + 30.0
    try:
        while not excitation.done and service.engaged and time.monotonic() < deadline:
            if excitation.phase != phase:
                phase = excitation.phase
                say(f"  {phase.value}")
            await asyncio.sleep(0.02)
        if not excitation.done:
            excitation.aborted = service.handed_back or "the flight did not finish in time"
    finally:
        service.set_controller(None)
        if service.engaged:
            await service.hand_back("identification complete", "land" if land else "hold")
    return excitation
