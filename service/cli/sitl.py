"""``skylap sitl``: the built-in simulated vehicle on PX4 SITL's ports."""

from __future__ import annotations

import asyncio
import logging
import signal

from .common import positive


def add_parser(sub) -> None:
    p = sub.add_parser("sitl", help="run the built-in simulated vehicle (PX4-like MAVLink)")
    p.add_argument("--config", default=None, help="TOML file: [vehicle] and [plant] tables")
    p.add_argument("--speed", type=positive("--speed"), default=None, help="real-time factor")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--instance", type=int, default=None, help="PX4-style port/sysid offset")
    p.add_argument("--host", default=None, help="address to bind and send to (127.0.0.1)")


def run(args) -> int:
    from service.config import vehicle_config
    from sitl.endpoint import VehicleEndpoint

    config = vehicle_config(args.config, {key: getattr(args, key) for key in ("speed", "seed", "instance", "host")
                                          if getattr(args, key) is not None})
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    endpoint = VehicleEndpoint(config)

    async def main():
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, endpoint.stop)
        await endpoint.run()

    asyncio.run(main())
    print(endpoint.vehicle.report())
    return 0
