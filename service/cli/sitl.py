"""``skylap sitl``: the built-in simulated vehicle on PX4 SITL's ports."""

from __future__ import annotations

import asyncio
import logging
import signal
import sys

from .common import positive


def add_parser(sub) -> None:
    p = sub.add_parser("sitl", help="run the built-in simulated vehicle (PX4 or ArduPilot MAVLink)")
    p.add_argument("--config", default=None, help="TOML file: [vehicle] and [plant] tables")
    p.add_argument("--speed", type=positive("--speed"), default=None, help="real-time factor")
    p.add_argument("--seed", type=int, default=None, help="seed of the noise, gusts and packet loss (0)")
    p.add_argument("--instance", type=int, default=None, help="PX4-style port/sysid offset, 0-254 (0)")
    p.add_argument("--host", default=None, help="address to bind and send to (127.0.0.1)")
    p.add_argument("--autopilot", choices=("px4", "ardupilot"), default=None,
                   help="whose heartbeat, modes, parameters and offboard rules to speak ([vehicle] "
                        "autopilot, px4)")
    p.add_argument("--airframe", default=None, metavar="default|micro|heavy",
                   help="airframe profile (sitl/airframes.py), replacing the [plant] airframe, its "
                        "rate and motor lags, the link latencies and thrust_at_full")


def run(args) -> int:
    from protocol.autopilots import GUID_OPTIONS_THRUST
    from protocol.frames import GRAVITY
    from service.config import vehicle_config
    from service.loop import run as run_loop
    from sitl.airframes import PROFILES
    from sitl.endpoint import VehicleEndpoint

    if args.airframe is not None and args.airframe not in PROFILES:
        print(f"skylap sitl: error: --airframe must be one of {', '.join(PROFILES)}, got {args.airframe!r}",
              file=sys.stderr)
        return 2
    config = vehicle_config(args.config, {key: getattr(args, key) for key in ("speed", "seed", "instance", "host", "autopilot")
                                          if getattr(args, key) is not None})
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if args.airframe is not None:
        profile = PROFILES[args.airframe]
        config = profile.apply(config)
        af = profile.airframe
        logging.getLogger("skylap.sitl").info(
            "airframe %s: %.3f kg, thrust-to-weight %.2f; fly it with [service] thrust_at_full = %.2f "
            "and [limits] a_max <= %.2f, a_min >= %.2f", args.airframe, af.mass,
            profile.thrust_to_weight(GRAVITY), af.a_max, af.a_max, af.a_min)
    if config.autopilot == "ardupilot" and not config.guid_options & GUID_OPTIONS_THRUST:
        logging.getLogger("skylap.sitl").warning(
            "ArduPilot with GUID_OPTIONS = %d, its default: SET_ATTITUDE_TARGET's thrust is read as a "
            "climb rate, and skylap refuses to fly it; set [vehicle] guid_options = %d or PARAM_SET "
            "GUID_OPTIONS from a ground station", config.guid_options, config.guid_options | GUID_OPTIONS_THRUST)
    endpoint = VehicleEndpoint(config)

    async def main():
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, endpoint.stop)
        await endpoint.run()

    run_loop(main())
    print(endpoint.vehicle.report())
    return 0
