"""``skylap demo``: the SITL in its own process, a flight with a target switch, plotted."""

from __future__ import annotations

import numpy as np

from protocol.frames import zup_to_ned

from .common import output_file


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="showcase: a SITL flight with a target switch, plotted")
    p.add_argument("--plot", type=output_file, default="skylap-demo.png", help="the flight's plot (PNG)")


def run(args) -> int:
    from service.daemon import ServiceConfig
    from service.fly import FlySettings, fly_waypoints
    from service.harness import running_sitl
    from service.plots import plot_flight

    from .common import run_service

    track, plans = [], []

    def record(now, est, out) -> None:  # the flown path at the tick rate, a plan every 0.5 s
        if est is not None:
            track.append(zup_to_ned(est.pos))
            if out.plan is not None and len(track) % 50 == 0:
                plans.append(out.plan)

    async def body(service):
        await service.wait_vehicle()
        service.tick_observers.append(record)
        print("skylap demo: take-off to 5 m")
        await fly_waypoints(service, [(0, 0, -5)], FlySettings(hold=1.0, land=False), print)
        print("skylap demo: 8 m north and 3 m up, switching within 1 m to 8 m east, then home")
        return await fly_waypoints(service, [(8, 0, -8), (8, 8, -8), (0, 0, -5)],
                                   FlySettings(hold=2.0), print)

    print("skylap demo: starting the SITL (skylap sitl) in its own process")
    with running_sitl() as sitl:
        # a service file's defaults, the planner chosen by the SITL's mixer ([planner] jerk_bound = "auto")
        summary = run_service(ServiceConfig(connect=sitl.connect, zenoh=False, jerk_bound_auto=True), body)
    if summary is None:
        return 130
    plot_flight(np.array(track), plans, args.plot)
    print(f"reached {summary['reached']}, loop {summary['loop']}")
    print(f"plot written to {args.plot}")
    return 0 if summary["reached"] else 1
