"""The ``skylap`` command. User-facing positions are local NED metres, like every MAVLink tool.

One module per subcommand, each with ``add_parser(subparsers)`` and ``run(args) -> exit status``.
A bad value or configuration exits with status 2 and one line that names it.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from . import demo, goto, identify, lap, monitor, plan, serve, sitl


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="skylap", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for module in (plan, sitl, serve, identify):
        module.add_parser(sub)
    fly = sub.add_parser("fly", help="fly a mission and report")
    flights = fly.add_subparsers(dest="flight", required=True)
    goto.add_parser(flights)
    lap.add_parser(flights)
    monitor.add_parser(sub)
    demo.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = plan.join_negative_vectors(list(sys.argv[1:] if argv is None else argv))
    argv, waypoints = goto.split_waypoints(argv)
    args = build_parser().parse_args(argv)
    if waypoints:
        args.waypoints = list(args.waypoints) + waypoints
    command = {"fly": goto if getattr(args, "flight", None) == "goto" else lap}.get(args.command) \
        or {"plan": plan, "sitl": sitl, "serve": serve, "monitor": monitor, "demo": demo,
            "identify": identify}[args.command]
    try:
        return command.run(args)
    except ValueError as exc:  # CliError and ConfigError included
        print(f"skylap {args.command}: error: {exc}", file=sys.stderr)
        return 2
