"""``skylap fly pendulum``: balance an inverted pendulum on the vehicle, at standstill or flying
a circle, and learn the circle (issue 14, thesis Papers VI and V)."""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import replace

from .common import (CliError, add_fast_time_arguments, add_service_arguments, fast_time_core, finite, output_file,
                     parse_vector, positive, positive_int, run_service, service_config, setup_logging)


def add_parser(sub) -> None:
    p = sub.add_parser("pendulum", help="balance an inverted pendulum, at standstill or on a circle (Papers VI, V)")
    p.add_argument("maneuver", choices=["balance", "circle"], help="balance at standstill, or fly a circle")
    p.add_argument("--radius", type=positive("--radius"), default=0.3, help="circle: [m]")
    p.add_argument("--duration", type=positive("--duration"), default=None,
                   help="[s] of flight (default: 60 balancing, 30 circling, or what --learn needs)")
    p.add_argument("--length", type=positive("--length"), default=0.565,
                   help="[m] base to centre of mass (Paper VI 0.565, Paper V 0.59); --fast-time: the SITL's too")
    p.add_argument("--base-offset", type=finite, default=0.05,
                   help="[m] of the pendulum's base above the vehicle's centre of mass")
    p.add_argument("--no-integral", action="store_true", help="the thesis' LQR, without integral states")
    p.add_argument("--learn", action="store_true", help="circle: learn the circle's error (Paper V)")
    p.add_argument("--iterations", type=positive_int("--iterations"), default=10, help="--learn: updates")
    p.add_argument("--gamma", type=positive("--gamma"), default=0.3, help="--learn: step size")
    p.add_argument("--order", type=positive_int("--order"), default=1, help="--learn: Fourier order N")
    p.add_argument("--measure-laps", type=positive_int("--measure-laps"), default=3, help="--learn: laps averaged")
    p.add_argument("--wait-laps", type=int, default=2, help="--learn: laps waited after an update")
    p.add_argument("--store", default="skylap-learning.json", help="--learn: learnt coefficients file")
    p.add_argument("--no-store", action="store_true", help="--learn: neither load nor save coefficients")
    add_fast_time_arguments(p, "the SITL's noise and the placement", "[vehicle], [plant] and [pendulum]")
    p.add_argument("--plot", type=output_file, default=None, metavar="F.png",
                   help="errors over time and the flown circle (Paper VI Figs. 4-6; with --learn Paper V Figs. 4-5)")
    p.add_argument("--json", action="store_true", help="last stdout line: JSON summary")
    add_service_arguments(p)


def run(args) -> int:
    from service.learning.circle import CircleLearning, CircleLearningSettings
    from service.pendulum import PendulumRunner, PendulumSettings

    if args.learn and args.maneuver != "circle":
        raise CliError("--learn learns a circle: fly pendulum circle --learn")
    if args.wait_laps < 0:
        raise CliError(f"--wait-laps must be >= 0, got {args.wait_laps}")
    start = parse_vector(args.start, "--start")
    config = service_config(args)
    setup_logging(args.verbose)
    say = (lambda text: print(text, file=sys.stderr)) if args.json else print
    radius = args.radius if args.maneuver == "circle" else 0.0
    settings = PendulumSettings(length=args.length, base_offset=args.base_offset, radius=radius,
                                integral=not args.no_integral, rate_hz=config.rate_hz)
    learning_settings = CircleLearningSettings(args.gamma, args.order, args.measure_laps, args.wait_laps,
                                               args.iterations)
    circle = settings.nominal(radius)
    duration = args.duration or _duration(settings, circle, learning_settings if args.learn else None)

    def runner_for(core) -> PendulumRunner:
        runner = PendulumRunner(core, settings)
        if args.learn:
            runner.learning = CircleLearning(runner.designs[-1], learning_settings, settings.integral)
            if not args.no_store:
                _resume(args.store, runner.learning, say)
        return runner

    say(_describe(circle) + f"; {duration:.0f} s")
    if args.fast_time:
        result, record = _fast_time(args, config, settings, start, duration, runner_for)
    else:
        # Rate setpoints, as Paper VI flies: an attitude setpoint adds the autopilot's attitude loop's lag.
        flown = run_service(replace(config, setpoint="rates"),
                            lambda service: _over_mavlink(service, start, duration, runner_for, say), args.realtime)
        if flown is None:
            return 130
        result, record = flown
    _report(result, say)
    if args.plot:
        from service.plots import plot_pendulum

        plot_pendulum(record, result, args.plot, circle)
        say(f"plot: {args.plot}")
    if args.json:
        print(json.dumps(result))
    return 1 if result["fell"] or result["engaged_at_s"] is None else 0


def _duration(settings, circle, learning) -> float:
    engage = 1.0 + 0.6 + 1.0  # placement, hold, engage margin
    if circle.radius == 0:
        return engage + 60.0
    reach = engage + settings.circle_after + settings.spiral
    if learning is None:
        return reach + 30.0
    laps = learning.wait_laps + (learning.iterations + 1) * (learning.measure_laps + learning.wait_laps)
    return reach + laps * circle.period + 1.0


def _describe(nominal) -> str:
    if nominal.radius == 0:
        return f"balancing a {nominal.length:g} m pendulum at standstill"
    return (f"circle R {nominal.radius:g} m: Omega {nominal.rate:.3f} rad/s, lap {nominal.period:.3f} s, "
            f"{nominal.rate * nominal.radius:.2f} m/s, thrust {nominal.thrust0:.2f} m/s^2 tilted "
            f"{math.degrees(-nominal.mu0):.1f} deg, the pendulum leaning {-100 * nominal.p0:.1f} cm in")


def _resume(path: str, learning, say) -> None:
    """Load saved coefficients for this circle; a corrupt store is an error (it is never overwritten),
    and every iteration is saved as it ends."""
    from service.learning.store import CorruptStoreError, LearningStore

    store = LearningStore(path)
    try:
        saved = store.get(learning.key())
        if saved:
            learning.restore(saved)
            say(f"resumed {learning.key()} after {len(learning.iterations)} measured iterations")
    except (CorruptStoreError, ValueError) as exc:
        raise CliError(f"{exc}; pass --no-store, or another --store") from None
    learning.on_iteration = lambda _: store.put(learning.key(), learning.state())


def _report(result: dict, say) -> None:
    for it in result.get("learning", []):
        say(f"iteration {it['number']:2d}: peak {100 * it['peak_error_m']:5.1f} cm, height "
            f"{100 * it['peak_height_error_m']:4.1f} cm, |C a0| {100 * it['mean_norm_m']:4.1f}, "
            f"|C a1| {100 * it['cos_norm_m']:4.1f}, |C b1| {100 * it['sin_norm_m']:4.1f} cm")
    figures = result.get("truth") or result.get("estimated")
    if result["engaged_at_s"] is None:
        say("never engaged: no pendulum stood still for 0.5 s (is the SITL's [pendulum] present, and placed "
            "after the take-off: place_at?)")
        return
    state = f"fell ({result['fell_why']})" if result["fell"] else "balanced"
    say(f"{state} for {result['balanced_s']:.1f} s" + ("" if not figures else (
        f"; pendulum {figures['pendulum_rms_deg']:.2f} deg RMS, vehicle error mean "
        f"{100 * figures['error_mean_norm_m']:.1f} cm, RMS {100 * figures['error_rms_m']:.1f} cm")))


def _fast_time(args, config, settings, start, duration, runner_for):
    from protocol.frames import ned_to_zup
    from service.config import vehicle_config
    from service.core import FlightCore
    from service.pendulum import fly_fast_time
    from sitl.vehicle import SimVehicle

    vehicle_cfg = vehicle_config(args.sitl_config, {"seed": args.seed})
    vehicle_cfg = replace(vehicle_cfg, plant=replace(vehicle_cfg.plant, seed=args.seed),  # the gusts too
                          pendulum=replace(vehicle_cfg.pendulum, present=True, seed=args.seed, length=args.length,
                                           base_offset=args.base_offset))
    vehicle = SimVehicle.hovering(vehicle_cfg, pos_ned=tuple(start))
    core = FlightCore(fast_time_core(config, vehicle_cfg), config.geofence())
    core.set_target(ned_to_zup(start))
    runner = runner_for(core)
    started = time.monotonic()
    result = fly_fast_time(runner, vehicle, duration)
    result["compute_s"] = time.monotonic() - started
    return result, runner.record


async def _over_mavlink(service, start, duration, runner_for, say):
    """Take off to ``start``, then balance for ``duration`` seconds with the daemon; the SITL's
    reports (STATUSTEXT, :data:`sitl.pendulum.FELL`) say whether the pendulum fell off."""
    import asyncio

    from service.fly import FlySettings, fly_waypoints
    from service.pendulum import Phase, figures, steady_since, summary
    from sitl.pendulum import FELL

    await service.wait_vehicle(timeout=15.0)
    fell: list[str] = []

    def on_text(msg, now: float) -> None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
        if FELL.match(text.rstrip("\x00")):
            fell.append(text.rstrip("\x00"))

    service.link.handlers["STATUSTEXT"] = on_text
    takeoff = await fly_waypoints(service, [start], FlySettings(hold=1.0, land=False), say)
    if not takeoff["reached"]:
        raise CliError(f"fly pendulum: the vehicle did not reach {start.tolist()}: {takeoff}")
    runner = runner_for(service.core)
    service.set_controller(runner)
    began = loop_time = asyncio.get_running_loop().time()
    while loop_time - began < duration and runner.phase is not Phase.FALLEN:
        if not service.engaged:
            raise CliError(f"fly pendulum: the vehicle was handed back: {service.handed_back}")
        await asyncio.sleep(0.1)
        loop_time = asyncio.get_running_loop().time()
    service.set_controller(None)  # the core holds its target, or where the balancing gave up
    record = runner.record
    result = summary(runner, record.t[-1] if record.t else 0.0)
    result["fell_off"] = bool(fell)
    arrays = record.arrays()
    since = steady_since(runner, 2.0)
    keep = arrays["t"] >= since
    if keep.any():
        result["estimated"] = figures(arrays["t"][keep], arrays["error"][keep], arrays["pendulum"][keep],
                                      runner.settings.length)
    if runner.rejected_sightings:
        result["rejected_sightings"] = runner.rejected_sightings
    return result, record
