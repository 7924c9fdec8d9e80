"""The ``skylap`` command. User-facing positions are local NED metres, like every MAVLink tool.

One module per subcommand, each with ``add_parser(subparsers)`` and ``run(args) -> exit status``.
A bad value or configuration exits with status 2 and one line that names it.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from . import bench, demo, goto, hub, identify, intercept, lap, log, monitor, optimal, pendulum, plan, serve, sitl
from .common import join_negative_values


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="skylap", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action=_Version, nargs=0, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in (plan, optimal, sitl, serve, identify, log, hub, bench):
        module.add_parser(sub)
    fly = sub.add_parser("fly", help="fly a mission and report")
    flights = fly.add_subparsers(dest="flight", required=True)
    goto.add_parser(flights)
    lap.add_parser(flights)
    intercept.add_parser(flights)
    pendulum.add_parser(flights)
    monitor.add_parser(sub)
    demo.add_parser(sub)
    for subparser in _subparsers(parser):
        subparser.formatter_class = argparse.ArgumentDefaultsHelpFormatter
    return parser


def _subparsers(parser: argparse.ArgumentParser):
    """Every subcommand's parser, depth first."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                yield child
                yield from _subparsers(child)


class _Version(argparse.Action):
    """``--version``, read from the installed package's metadata only when asked (22 ms)."""

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"skylap {_version()}")
        parser.exit()


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("skylap")
    except PackageNotFoundError:
        return "unknown (not installed)"


def main(argv: Sequence[str] | None = None) -> int:
    argv = join_negative_values(list(sys.argv[1:] if argv is None else argv))
    argv, waypoints = goto.split_waypoints(argv)
    args = build_parser().parse_args(argv)
    if waypoints:
        args.waypoints = list(args.waypoints) + waypoints
    command = {"fly": {"goto": goto, "lap": lap, "intercept": intercept, "pendulum": pendulum}.get(getattr(args, "flight", None))}.get(args.command) \
        or {"plan": plan, "optimal": optimal, "bench": bench, "sitl": sitl, "serve": serve, "monitor": monitor, "demo": demo,
            "identify": identify, "log": log, "hub": hub}[args.command]
    try:
        return command.run(args)
    except ValueError as exc:  # CliError and ConfigError included
        print(f"skylap {args.command}: error: {exc}", file=sys.stderr)
        return 2


def entry() -> None:
    """The ``skylap`` executable: run :func:`main`, then leave without finalising the interpreter.

    zenoh's Rust threads take the GIL whenever they have something for Python (a log record, a
    callback, a call returning to a Python thread). One that tries while the interpreter
    finalises is ended by ``pthread_exit``, whose unwinding Rust's frames catch, and the process
    aborts (SIGABRT, "FATAL: exception not rethrown"; seen at the end of a lap flight whose laps,
    logs and JSON were all complete). Every command has closed what it must keep (sessions,
    sockets, logs, learnt coefficients) by the time :func:`main` returns, so what remains is to
    flush the output streams and exit with ``os._exit``.
    """
    import logging
    import os
    import traceback

    try:
        code = main()
    except SystemExit as exc:  # argparse's --help and usage errors
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        if exc.code is not None and not isinstance(exc.code, int):
            print(exc.code, file=sys.stderr)
    except KeyboardInterrupt:
        code = 130
    except BaseException:
        traceback.print_exc()
        code = 1
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more can be said
            pass
    os._exit(code)
