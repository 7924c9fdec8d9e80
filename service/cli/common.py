"""What the ``skylap`` subcommands share: value parsing, the daemon's options, running the daemon."""

from __future__ import annotations

import argparse
import logging
import math
import os
import re
import signal
import sys

import numpy as np


class CliError(ValueError):
    """A bad command-line value; printed as one line, exit status 2."""


def parse_vector(text: str, name: str) -> np.ndarray:
    parts = text.split(",")
    try:
        vec = np.array([float(p) for p in parts])
    except ValueError:
        raise CliError(f"{name}: expected N,E,D numbers, got {text!r}") from None
    if vec.shape != (3,) or not np.all(np.isfinite(vec)):
        raise CliError(f"{name}: expected 3 finite numbers N,E,D, got {text!r}")
    return vec


def positive(name: str):
    """An argparse type: a finite number > 0."""
    def convert(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: not a number: {text!r}") from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be a finite number > 0, got {text!r}")
        return value
    return convert


def output_file(text: str) -> str:
    """An argparse type: a path whose directory exists and is writable (checked before any
    work, not after it)."""
    folder = os.path.dirname(os.path.abspath(text))
    if not os.path.isdir(folder):
        raise argparse.ArgumentTypeError(f"no such directory: {folder}")
    if not os.access(folder, os.W_OK):
        raise argparse.ArgumentTypeError(f"directory not writable: {folder}")
    return text


NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d)")


def join_negative_values(argv: list[str]) -> list[str]:
    """Accept ``--center -1,0,-5`` as well as ``--center=-1,0,-5``: argparse reads a value that
    starts with '-' as an option, so an option followed by a negative number or vector is joined
    to it with '='."""
    out, i = [], 0
    while i < len(argv):
        if argv[i].startswith("--") and "=" not in argv[i] and i + 1 < len(argv) \
                and NEGATIVE_VALUE.match(argv[i + 1]):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def positive_int(name: str):
    """An argparse type: an integer >= 1."""
    def convert(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < 1:
            raise argparse.ArgumentTypeError(f"{name} must be >= 1, got {text!r}")
        return value
    return convert


def finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def add_fast_time_arguments(p, seeded: str, tables: str) -> None:
    """``--fast-time`` and the SITL it builds in this process: ``--start``, ``--seed`` (of
    ``seeded``) and ``--sitl-config`` (the TOML ``tables``)."""
    p.add_argument("--fast-time", action="store_true",
                   help="fly in fast time against the SITL vehicle in this process, instead of over MAVLink")
    p.add_argument("--start", default="0,0,-3", metavar="N,E,D", help="where the vehicle hovers [m]")
    p.add_argument("--seed", type=int, default=0, help=f"--fast-time: seed of {seeded}")
    p.add_argument("--sitl-config", default=None, help=f"--fast-time: TOML file, the SITL's {tables} tables")


def add_service_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", default=None, help="MAVLink URL (udpin:127.0.0.1:14540)")
    p.add_argument("--autopilot", choices=("auto", "px4", "ardupilot"), default=None,
                   help="whose modes and parameters to use; auto: from the vehicle's heartbeat "
                        "([service] autopilot, auto)")
    p.add_argument("--config", default=None, help="TOML file: [service], [core], [limits] tables")
    p.add_argument("--rate", type=positive("--rate"), default=None, help="control rate, 50-100 Hz")
    p.add_argument("--log-dir", default=None, help="where .tlog and .csv logs go (logs)")
    p.add_argument("--zenoh-listen", action="append", default=None, metavar="ENDPOINT",
                   help="zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--zenoh-connect", action="append", default=None, metavar="ENDPOINT",
                   help="zenoh endpoint (a router or peer) to connect to (repeatable)")
    p.add_argument("--zenoh-config", default=None,
                   help="zenoh JSON5 session config (authentication, access control); "
                        "replaces --zenoh-listen/--zenoh-connect")
    p.add_argument("--zenoh-hub", default=None, metavar="ENDPOINT",
                   help="a skylap hub's endpoint: join a fleet's zenoh fabric as a client of it")
    p.add_argument("--no-zenoh", action="store_true", help="fly without zenoh monitoring")
    p.add_argument("--realtime", action="store_true",
                   help="ask for a real-time scheduling class and locked memory (see the README)")
    p.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")


def fast_time_core(config, vehicle):
    """The core ``config`` (a ServiceConfig) flies in fast time against the SITL of ``vehicle``
    (a VehicleConfig): as the daemon would beside it (the jerk mode of its mixer, which only
    PX4's reports), with no wall clock, so a seed's flight is reproducible."""
    from dataclasses import replace

    from protocol.autopilots import AUTOPILOTS

    airmode = vehicle.plant.airmode if AUTOPILOTS[vehicle.autopilot].airmode_param else None
    return replace(config.core_beside(airmode), plan_deadline=None)


def service_config(args):
    """ServiceConfig from ``--config`` with the command-line options on top."""
    from service.config import service_config as load

    overrides = {key: value for key, value in (
        ("connect", args.connect), ("autopilot", args.autopilot), ("rate_hz", args.rate), ("log_dir", args.log_dir),
        ("zenoh_listen", args.zenoh_listen), ("zenoh_connect", args.zenoh_connect),
        ("zenoh_config", args.zenoh_config), ("zenoh_hub", args.zenoh_hub))
        if value is not None}
    if args.no_zenoh:
        overrides["zenoh"] = False
    if getattr(args, "auto_arm", False):
        overrides["auto_arm"] = True
    return load(args.config, overrides)


def setup_logging(verbose: bool) -> None:
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")


def run_service(config, body, realtime: bool = False):
    """Run the daemon around ``await body(service)``: hand back and stop on return, on an error,
    on SIGINT or SIGTERM. ``body``'s result, or None when interrupted."""
    import asyncio

    from service.daemon import Service
    from service.loop import run as run_loop
    from service.realtime import request_realtime

    if realtime:
        request_realtime()

    async def main():
        service = Service(config)
        await service.start()
        loop, task = asyncio.get_running_loop(), asyncio.current_task()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, task.cancel)
        try:
            return await body(service)
        except asyncio.CancelledError:
            print("skylap: interrupted: handing back", file=sys.stderr)
            return None
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(sig)
            await service.stop()
            if service.log_paths:
                print("logs: " + " ".join(service.log_paths) + " (skylap log summary|plot F.csv)",
                      file=sys.stderr)

    try:
        return run_loop(main())
    except RuntimeError as exc:  # the daemon's refusals: no vehicle, arming or the offboard mode refused
        raise CliError(str(exc)) from None
