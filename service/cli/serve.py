"""``skylap serve``: the companion daemon, flying a mission given at start or targets from zenoh."""

from __future__ import annotations

from .common import add_service_arguments, parse_vector, run_service, service_config, setup_logging


def add_parser(sub) -> None:
    p = sub.add_parser("serve", help="the companion daemon: fly targets received on zenoh")
    add_service_arguments(p)
    p.add_argument("--mission", default=None, metavar="N,E,D;N,E,D",
                   help="waypoints to fly at start (otherwise wait for zenoh targets)")
    p.add_argument("--auto-arm", action="store_true",
                   help="let a zenoh target arm the vehicle and take OFFBOARD (off by default)")


def run(args) -> int:
    config = service_config(args)
    setup_logging(True)
    mission = None
    if args.mission:
        mission = [parse_vector(w, "--mission") for w in args.mission.split(";")]

    async def body(service):
        if mission is not None:
            await service.wait_vehicle(timeout=30.0)
            service.set_mission_ned(mission)
            await service.engage()
        import asyncio

        await asyncio.Event().wait()  # until SIGINT/SIGTERM

    run_service(config, body, args.realtime)
    return 0
