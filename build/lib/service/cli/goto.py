"""``skylap fly goto``: take off if needed, fly waypoints, hold, land; a JSON summary of the flight."""

from __future__ import annotations

import json
import re
import sys

from .common import CliError, add_service_arguments, parse_vector, positive, run_service, service_config, setup_logging


def add_parser(sub) -> None:
    goto = sub.add_parser("goto", help="take off if needed, fly waypoints N,E,D, hold, land")
    goto.add_argument("waypoints", nargs="*", metavar="N,E,D", help="waypoints, local NED [m]")
    add_service_arguments(goto)
    goto.add_argument("--hold", type=positive("--hold"), default=5.0, help="hold time [s]")
    goto.add_argument("--timeout", type=positive("--timeout"), default=60.0, help="[s] to arrive")
    goto.add_argument("--no-land", action="store_true", help="hand back in HOLD instead of landing")
    goto.add_argument("--json", action="store_true", help="last line: JSON summary")


def run(args) -> int:
    from service.fly import FlySettings, fly_waypoints

    if not args.waypoints:
        raise CliError("fly goto: give at least one waypoint N,E,D")
    waypoints = [parse_vector(w, "waypoint") for w in args.waypoints]
    config = service_config(args)
    setup_logging(args.verbose)
    settings = FlySettings(hold=args.hold, timeout=args.timeout, land=not args.no_land)
    progress = (lambda text: print(text, file=sys.stderr)) if args.json else print

    async def body(service):
        await service.wait_vehicle(timeout=15.0)
        return await fly_waypoints(service, waypoints, settings, progress)

    summary = run_service(config, body, args.realtime)
    if summary is None:
        return 130
    if args.json:
        print(json.dumps(summary))
    return 0 if summary["reached"] else 1


def split_waypoints(argv: list[str]) -> tuple[list[str], list[str]]:
    """``fly goto`` waypoints may start with '-' (argparse would read them as options)."""
    if argv[:2] != ["fly", "goto"]:
        return argv, []
    vector = re.compile(r"^[-+0-9.eE]+,[-+0-9.eE]+,[-+0-9.eE]+$")
    rest, points = argv[:2], []
    for i, token in enumerate(argv[2:], start=2):
        previous = argv[i - 1]
        if vector.match(token) and not previous.startswith("--mission"):
            points.append(token)
        else:
            rest.append(token)
    return rest, points
