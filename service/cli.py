"""The ``skylap`` command. User-facing positions are local NED metres, like every MAVLink tool."""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from typing import Sequence

import numpy as np

from protocol.frames import flu_to_frd, ned_to_zup, rot_to_quat, rot_zup_to_ned, zup_to_ned

_VECTOR_OPTIONS = ("--to", "--from", "--vel", "--acc")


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


def _join_negative_vectors(argv: Sequence[str]) -> list[str]:
    """Accept ``--from -3,2,-5`` as well as ``--from=-3,2,-5`` (argparse reads -3,... as an option)."""
    out, i = [], 0
    argv = list(argv)
    while i < len(argv):
        if argv[i] in _VECTOR_OPTIONS and i + 1 < len(argv) and argv[i + 1].startswith("-") \
                and "," in argv[i + 1]:
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def _positive(name):
    def convert(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: not a number: {text!r}") from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be a finite number > 0, got {text!r}")
        return value
    return convert


def _finite(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def add_plan_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--to", required=True, help="target N,E,D [m]")
    p.add_argument("--from", dest="start", default="0,0,0", help="initial position N,E,D [m]")
    p.add_argument("--vel", default="0,0,0", help="initial velocity N,E,D [m/s]")
    p.add_argument("--acc", default="0,0,0",
                   help="initial kinematic acceleration N,E,D [m/s^2]; 0,0,0 = hover (Eq. (35))")
    p.add_argument("--a-min", type=_positive("--a-min"), default=1.0, help="min thrust [m/s^2]")
    p.add_argument("--a-max", type=_positive("--a-max"), default=20.0, help="max thrust [m/s^2]")
    p.add_argument("--omega-max", type=_positive("--omega-max"), default=10.0,
                   help="roll/pitch rate limit [rad/s]")
    p.add_argument("--optimize", choices=("full", "alpha", "none"), default="full")
    p.add_argument("--eps", type=_positive("--eps"), default=1e-3, help="alpha bisection tolerance")
    p.add_argument("--zmin-step", type=_positive("--zmin-step"), default=0.25,
                   help="zdd_min grid step [m/s^2], grid anchored at a_min - g")
    p.add_argument("--alpha-x", type=_finite, default=1 / math.sqrt(2),
                   help="fixed alpha_x for --optimize none (default 1/sqrt(2): x and y equal)")
    p.add_argument("--alpha-z", type=_finite, default=0.5, help="fixed alpha_z for --optimize none")
    p.add_argument("--zdd-min", type=_finite, default=None,
                   help="fixed zdd_min for --optimize none|alpha (default (a_min - g) / 2)")
    p.add_argument("--jerk-bound", choices=("tight", "paper", "verified"), default="tight")
    p.add_argument("--frame-yaw", default="auto", help="decoupling frame yaw: auto or degrees")
    p.add_argument("--deadline-ms", type=_positive("--deadline-ms"), default=None,
                   help="anytime budget: best feasible plan found within this time")
    p.add_argument("--samples", type=_positive("--samples"), default=None,
                   help="also output samples every DT seconds")
    p.add_argument("--plot", default=None, help="write a plot of the plan to this PNG")
    p.add_argument("--json", action="store_true", help="last stdout line: one JSON object")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="skylap", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    add_plan_arguments(sub.add_parser("plan", help="plan one maneuver (Paper II)"))
    sitl = sub.add_parser("sitl", help="run the built-in simulated vehicle (PX4-like MAVLink)")
    sitl.add_argument("--config", default=None, help="TOML file: [vehicle] and [plant] tables")
    sitl.add_argument("--speed", type=_positive("--speed"), default=None, help="real-time factor")
    sitl.add_argument("--seed", type=int, default=None)
    sitl.add_argument("--instance", type=int, default=None, help="PX4-style port/sysid offset")
    sitl.add_argument("--host", default=None, help="address to bind and send to (127.0.0.1)")
    serve = sub.add_parser("serve", help="the companion daemon: fly targets received on zenoh")
    _add_service_arguments(serve)
    serve.add_argument("--mission", default=None, metavar="N,E,D;N,E,D",
                       help="waypoints to fly at start (otherwise wait for zenoh targets)")
    fly = sub.add_parser("fly", help="fly a mission and report")
    fly_sub = fly.add_subparsers(dest="flight", required=True)
    goto = fly_sub.add_parser("goto", help="take off if needed, fly waypoints N,E,D, hold, land")
    goto.add_argument("waypoints", nargs="*", metavar="N,E,D")
    _add_service_arguments(goto)
    goto.add_argument("--hold", type=_positive("--hold"), default=5.0, help="hold time [s]")
    goto.add_argument("--timeout", type=_positive("--timeout"), default=60.0)
    goto.add_argument("--no-land", action="store_true", help="hand back in HOLD instead of landing")
    goto.add_argument("--json", action="store_true", help="last line: JSON summary")
    lap = fly_sub.add_parser("lap", help="learn a periodic mission lap after lap (Paper IV ILC)")
    lap.add_argument("mission", choices=["figure8", "circle", "sinusoid"])
    lap.add_argument("--laps", type=int, default=10, help="learning iterations (measured laps)")
    lap.add_argument("--speed", type=_positive("--speed"), default=0.7, help="speed factor lambda")
    lap.add_argument("--speed-step", type=float, default=0.0)
    lap.add_argument("--speed-every", type=int, default=5)
    lap.add_argument("--speed-max", type=_positive("--speed-max"), default=1.0)
    lap.add_argument("--order", type=int, default=10, help="Fourier series order N")
    lap.add_argument("--model", choices=["simple", "full"], default="full",
                     help="closed-loop model: simple = Eq. (11), full = with attitude loop, lags, latency")
    lap.add_argument("--step", default="schedule", help="schedule | constant:MU | mmse")
    lap.add_argument("--measure-laps", type=int, default=2, help="laps averaged per iteration")
    lap.add_argument("--repeatability", type=int, default=0, metavar="K",
                     help="fly K extra laps with frozen corrections and report the repeatability")
    lap.add_argument("--max-rms", type=_positive("--max-rms"), default=2.5,
                     help="a lap with a larger RMS error [m] stops learning and hovers")
    lap.add_argument("--max-peak", type=_positive("--max-peak"), default=4.0)
    lap.add_argument("--center", default="0,0,-5", help="mission origin N,E,D (figure8: first obstacle)")
    lap.add_argument("--store", default="skylap-learning.json", help="learnt coefficients file")
    lap.add_argument("--no-store", action="store_true", help="neither load nor save coefficients")
    lap.add_argument("--fresh", action="store_true",
                     help="start from zero; a corrupt store is moved aside, never overwritten")
    lap.add_argument("--fast-time", action="store_true", help="in-process plant, no sockets")
    lap.add_argument("--seed", type=int, default=0, help="SITL seed for --fast-time")
    lap.add_argument("--plot", default=None, help="write RMS per lap and before/after top view")
    lap.add_argument("--json", action="store_true", help="last line: JSON summary")
    lap.add_argument("--no-land", action="store_true")
    _add_service_arguments(lap)
    monitor = sub.add_parser("monitor", help="show a vehicle's status and plans from zenoh")
    monitor.add_argument("--vehicle", default="sysid1")
    monitor.add_argument("--zenoh-connect", action="append", default=None,
                         help=f"endpoint to connect to (default {DEFAULT_ZENOH})")
    monitor.add_argument("--zenoh-listen", action="append", default=[])
    monitor.add_argument("--duration", type=_positive("--duration"), default=None,
                         help="stop after this many seconds")
    demo = sub.add_parser("demo", help="showcase: a SITL flight with a target switch, plotted")
    demo.add_argument("--plot", default="skylap-demo.png")
    return parser


DEFAULT_ZENOH = "tcp/127.0.0.1:7447"


def _add_service_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", default=None, help="MAVLink URL (udpin:0.0.0.0:14540)")
    p.add_argument("--config", default=None, help="TOML file: [service], [core], [limits] tables")
    p.add_argument("--rate", type=_positive("--rate"), default=None, help="control rate, 50-100 Hz")
    p.add_argument("--log-dir", default=None, help="where .tlog and .csv logs go (logs)")
    p.add_argument("--zenoh-listen", action="append", default=None)
    p.add_argument("--zenoh-connect", action="append", default=None)
    p.add_argument("--no-zenoh", action="store_true")
    p.add_argument("-v", "--verbose", action="store_true")


def _load_toml(path: str | None) -> dict:
    import tomllib

    if not path:
        return {}
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise CliError(f"--config {path}: {exc}") from None


def _table(data: dict, name: str, cls) -> dict:
    import dataclasses

    table = dict(data.get(name, {}))
    unknown = set(table) - {f.name for f in dataclasses.fields(cls)}
    if unknown:
        raise CliError(f"--config: unknown [{name}] keys {sorted(unknown)}")
    return table


def service_config(args):
    """ServiceConfig from the TOML file (if any) with command-line overrides."""
    import dataclasses

    from service.core import CoreConfig
    from service.daemon import ServiceConfig
    from service.planning.decoupling import VehicleLimits

    data = _load_toml(args.config)
    unknown = set(data) - {"service", "core", "limits"}
    if unknown:
        raise CliError(f"--config: unknown tables {sorted(unknown)} (use [service], [core], [limits])")
    service = _table(data, "service", ServiceConfig)
    core = _table(data, "core", CoreConfig)
    limits = _table(data, "limits", VehicleLimits)
    for key in ("zenoh_listen", "zenoh_connect", "geofence_lower_ned", "geofence_upper_ned"):
        if key in service:
            service[key] = tuple(service[key])
    for key, value in (("connect", args.connect), ("rate_hz", args.rate), ("log_dir", args.log_dir),
                       ("zenoh_listen", args.zenoh_listen), ("zenoh_connect", args.zenoh_connect)):
        if value is not None:
            service[key] = tuple(value) if isinstance(value, list) else value
    if args.no_zenoh:
        service["zenoh"] = False
    try:
        if limits:
            core["limits"] = dataclasses.replace(CoreConfig().limits, **limits)
        return ServiceConfig(**service, core=CoreConfig(**core))
    except TypeError as exc:
        raise CliError(f"--config: {exc}") from None


def _logging(verbose: bool) -> None:
    import logging

    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")


async def _with_service(config, body):
    """Start the daemon, run ``body(service)``, hand back and stop on exit, SIGINT or SIGTERM."""
    import asyncio
    import signal

    from service.daemon import Service

    service = Service(config)
    await service.start()
    loop = asyncio.get_running_loop()
    task = asyncio.current_task()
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


def cmd_fly(args) -> int:
    if args.flight == "lap":
        return cmd_fly_lap(args)
    return cmd_fly_goto(args)


def _lap_progress(out, total: int):
    def show(result) -> None:
        label = f"lap {result.iteration + 1:3d}/{total}" if result.iteration >= 0 else "frozen lap"
        bar = "#" * max(1, min(40, int(round(8 * math.log10(max(result.rms_m * 1000, 1.0))))))
        out(f"{label}  speed {result.speed:.2f}  RMS {result.rms_m * 1000:8.1f} mm  "
            f"peak {result.peak_m * 1000:8.1f} mm  {bar}")
    return show


def cmd_fly_lap(args) -> int:
    """Learn a periodic mission: fast time against the in-process SITL, or the real daemon."""
    import asyncio
    import os
    import time as _time

    from service.control.position import TrackingGains
    from service.laps import LapRunner, LapSettings, LearningSetup, build_learner, repeatability, resume, save
    from service.learning.store import CorruptStoreError, LearningStore

    for name, least in (("laps", 0), ("order", 0), ("speed_every", 1), ("measure_laps", 1),
                        ("repeatability", 0)):
        if getattr(args, name) < least:
            raise CliError(f"--{name.replace('_', '-')} must be >= {least}")
    if args.speed > args.speed_max and args.speed_step > 0:
        raise CliError("--speed is above --speed-max")
    setup = LearningSetup(args.mission, args.speed, args.order, args.model, args.step)
    gains = TrackingGains()
    center = ned_to_zup(parse_vector(args.center, "--center"))
    mission, ilc = build_learner(setup, gains, center)
    out = (lambda text: print(text, file=sys.stderr, flush=True)) if args.json else \
        (lambda text: print(text, flush=True))
    store = None if args.no_store else LearningStore(args.store)
    if store is not None:
        try:
            note = None if args.fresh else resume(store, setup, ilc)
            if args.fresh:
                store.load()
        except CorruptStoreError as exc:
            if not args.fresh:
                raise CliError(f"{exc}; pass --fresh to move it aside and start from zero") from None
            aside = f"{args.store}.corrupt-{_time.strftime('%Y%m%d-%H%M%S')}"
            os.replace(args.store, aside)
            out(f"corrupt learning file moved to {aside}")
            note = None
        out(note or f"learning {args.mission} from zero correction")
    settings = LapSettings(laps=args.laps, speed_step=args.speed_step, speed_every=args.speed_every,
                           speed_max=args.speed_max, measure_laps=args.measure_laps,
                           repeatability=args.repeatability, max_rms=args.max_rms,
                           max_peak=args.max_peak)
    show = _lap_progress(out, args.laps)
    publish = []

    def on_lap(result):
        show(result)
        if store is not None and result.iteration >= 0:
            save(store, setup, ilc)
        for fn in publish:
            fn(result)

    runner = LapRunner(mission, ilc, settings, gains, on_lap=on_lap)
    period = mission.nominal_period / args.speed
    budget = 60.0 + (args.laps * (settings.settle_laps + settings.measure_laps)
                     + args.repeatability + 3) * period * 1.5
    out(f"{args.mission}: period {mission.nominal_period:.3f} s at lambda 1, "
        f"{period:.3f} s at {args.speed:g}; order {args.order}, {args.model} model, step {args.step}")
    if args.fast_time:
        import dataclasses

        from sitl.fasttime import fly, hovering_vehicle
        from sitl.vehicle import VehicleConfig

        config = VehicleConfig(seed=args.seed, plant=dataclasses.replace(VehicleConfig().plant, seed=args.seed))
        vehicle = hovering_vehicle(config, zup_to_ned(runner.hover.target))
        fly(runner, vehicle, budget, on_tick=lambda t, o: runner.done)
    else:
        from service.fly import fly_laps

        config = service_config(args)
        _logging(args.verbose)

        async def body(service):
            await service.wait_vehicle(timeout=15.0)
            publish.append(lambda r: service.publish("learning", _learning_message(r, ilc)))
            await fly_laps(service, runner, budget, land=not args.no_land, progress=out)

        try:
            asyncio.run(_with_service(config, body))
        except RuntimeError as exc:
            raise CliError(str(exc)) from None
    rep = repeatability(runner.results, mission.nominal_period)
    summary = {"mission": args.mission, "period_s": mission.nominal_period,
               "laps": [{"speed": r.speed, "rms_m": r.rms_m, "peak_m": r.peak_m}
                        for r in runner.results if r.iteration >= 0],
               "aborted": runner.aborted}
    frozen = [r.rms_m for r in runner.results if r.iteration < 0]
    if frozen:
        summary["frozen_laps_rms_m"] = frozen
        summary["repeatability_rms_m"] = rep
        out(f"repeatability limit {rep * 1000:.1f} mm; frozen laps RMS mean "
            f"{np.mean(frozen) * 1000:.1f} mm ({np.mean(frozen) / rep:.2f}x)")
    if runner.aborted:
        out(f"learning stopped: {runner.aborted}")
    if args.plot:
        from service.plots import plot_learning

        plot_learning(runner.results, mission, ilc, args.plot)
        out(f"plot written to {args.plot}")
    if args.json:
        print(json.dumps(summary))
    return 1 if runner.aborted else 0


def _learning_message(result, ilc) -> dict:
    return {"iteration": result.iteration, "speed": result.speed, "rms_m": result.rms_m,
            "peak_m": result.peak_m, "order": ilc.order, "step": ilc.step_size(),
            "coefficients": {"re": ilc.coefficients.real.tolist(), "im": ilc.coefficients.imag.tolist()}}


def cmd_fly_goto(args) -> int:
    import asyncio

    from service.fly import FlySettings, fly_waypoints

    if not args.waypoints:
        raise CliError("fly goto: give at least one waypoint N,E,D")
    waypoints = [parse_vector(w, "waypoint") for w in args.waypoints]
    config = service_config(args)
    _logging(args.verbose)
    settings = FlySettings(hold=args.hold, timeout=args.timeout, land=not args.no_land)
    progress = (lambda text: print(text, file=sys.stderr)) if args.json else print

    async def body(service):
        await service.wait_vehicle(timeout=15.0)
        return await fly_waypoints(service, waypoints, settings, progress)

    try:
        summary = asyncio.run(_with_service(config, body))
    except RuntimeError as exc:
        raise CliError(str(exc)) from None
    if summary is None:
        return 130
    if args.json:
        print(json.dumps(summary))
    return 0 if summary["reached"] else 1


def cmd_serve(args) -> int:
    import asyncio

    config = service_config(args)
    _logging(True)
    mission = None
    if args.mission:
        mission = [parse_vector(w, "--mission") for w in args.mission.split(";")]

    async def body(service):
        if mission is not None:
            await service.wait_vehicle(timeout=30.0)
            service.set_mission_ned(mission)
            await service.engage()
        await asyncio.Event().wait()  # until SIGINT/SIGTERM

    try:
        asyncio.run(_with_service(config, body))
    except RuntimeError as exc:
        raise CliError(str(exc)) from None
    return 0


def cmd_monitor(args) -> int:
    import time

    import zenoh

    from protocol import monitor

    connect = args.zenoh_connect or [DEFAULT_ZENOH]
    session = zenoh.open(zenoh.Config.from_json5(monitor.zenoh_config_json(args.zenoh_listen, connect)))
    counts = {"plan": 0, "status": 0}
    last = {}

    def on_sample(sample):
        topic = str(sample.key_expr).rsplit("/", 1)[-1]
        try:
            data = monitor.decode(bytes(sample.payload.to_bytes()))
        except monitor.PayloadError as exc:
            print(f"{topic}: bad payload: {exc}")
            return
        counts[topic] = counts.get(topic, 0) + 1
        last[topic] = data

    subs = [session.declare_subscriber(monitor.key(args.vehicle, t), on_sample)
            for t in ("plan", "status", "learning")]
    print(f"monitoring skylap/{args.vehicle}/ via {connect} (Ctrl-C to stop)")
    started = time.monotonic()
    try:
        while args.duration is None or time.monotonic() - started < args.duration:
            time.sleep(1.0)
            status, plan = last.get("status"), last.get("plan")
            line = f"{time.monotonic() - started:6.1f} s  plans {counts['plan']:5d}"
            if plan:
                line += f"  last plan {plan['duration_s']:.2f} s to {plan['target_ned']}"
            if status:
                loop = status["loop"]
                line += (f"  | {status['vehicle_mode']} {status['core_mode']} "
                         f"compute p99 {loop['compute_p99_ms']:.2f} ms")
                if status.get("failsafe"):
                    line += f"  FAILSAFE {status['failsafe']}"
            learning = last.get("learning")
            if learning:
                line += (f"  | lap {learning['iteration'] + 1} at {learning['speed']:.2f}: RMS "
                         f"{learning['rms_m'] * 1000:.1f} mm")
            print(line, flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        for sub in subs:
            sub.undeclare()
        session.close()
    return 0


def _plan_from_args(args):
    from service.planning.decoupling import VehicleLimits
    from service.planning.generator import Generator, InitialState, PlannerSettings, warm_up

    warm_up()
    limits = VehicleLimits(a_min=args.a_min, a_max=args.a_max, omega_xy_max=args.omega_max)
    if args.frame_yaw == "auto":
        frame_yaw = None
    else:
        frame_yaw = math.radians(_finite(args.frame_yaw))
    settings = PlannerSettings(jerk_bound=args.jerk_bound, optimize=args.optimize, eps=args.eps,
                               zmin_step=args.zmin_step, alpha_x=args.alpha_x, alpha_z=args.alpha_z,
                               zdd_min=args.zdd_min, frame_yaw=frame_yaw)
    initial = InitialState(ned_to_zup(parse_vector(args.start, "--from")),
                           ned_to_zup(parse_vector(args.vel, "--vel")),
                           ned_to_zup(parse_vector(args.acc, "--acc")))
    target = ned_to_zup(parse_vector(args.to, "--to"))
    deadline = None if args.deadline_ms is None else args.deadline_ms / 1000.0
    return Generator(limits, settings).plan(initial, target, deadline_s=deadline)


def plan_summary(plan, samples_dt: float | None = None) -> dict:
    """The JSON object of ``skylap plan --json``."""
    from service.planning.inputs import plan_inputs, verify

    verdict = verify(plan)
    axes = {}
    for name, axis, lim in zip("xyz", plan.axes, plan.axis_limits):
        axes[name] = {"duration": axis.tf, "switch_times": axis.switch_times(),
                      "acc_min": lim.lower.steady, "acc_max": lim.upper.steady, "jerk_max": lim.jerk}
    out = {
        "duration": plan.duration, "alpha_x": plan.params.alpha_x, "alpha_z": plan.params.alpha_z,
        "zdd_min": plan.params.zdd_min, "jerk_max": max(plan.jerks),
        "frame_yaw_deg": math.degrees(plan.frame_yaw), "feasible": verdict.feasible,
        "max_body_rate": verdict.max_body_rate, "thrust_min": verdict.thrust_min,
        "thrust_max": verdict.thrust_max, "axes": axes, "compute_us": plan.compute_s * 1e6,
    }
    if not verdict.feasible:
        out["infeasible_reasons"] = list(verdict.reasons)
    if samples_dt is not None:
        n = int(math.floor(plan.duration / samples_dt + 1e-9))
        t = np.arange(n + 1) * samples_dt
        if t[-1] < plan.duration:
            t = np.append(t, plan.duration)
        t[-1] = plan.duration
        pos, vel, acc, _ = plan.sample(t)
        inputs = plan_inputs(plan, t)
        out["samples"] = {
            "t": t.tolist(), "pos_ned": zup_to_ned(pos).tolist(), "vel_ned": zup_to_ned(vel).tolist(),
            "acc_ned": zup_to_ned(acc).tolist(), "thrust": inputs.thrust.tolist(),
            "rates_frd": flu_to_frd(inputs.rates).tolist(),
            "q_ned_frd": [rot_to_quat(rot_zup_to_ned(R)).tolist() for R in inputs.attitude],
        }
    return out


def cmd_plan(args) -> int:
    plan = _plan_from_args(args)
    summary = plan_summary(plan, args.samples)
    if args.plot:
        from service.plots import plot_plan
        plot_plan(plan, args.plot)
    if not args.json:
        print(f"duration {summary['duration']:.4f} s  feasible {summary['feasible']}  "
              f"alpha_x {plan.params.alpha_x:.4f} alpha_z {plan.params.alpha_z:.4f} "
              f"zdd_min {plan.params.zdd_min:.3f}  frame yaw {summary['frame_yaw_deg']:.1f} deg")
        print(f"jerk bound {summary['jerk_max']:.3f} m/s^3  peak body rate "
              f"{summary['max_body_rate']:.3f} rad/s  thrust [{summary['thrust_min']:.3f}, "
              f"{summary['thrust_max']:.3f}] m/s^2  computed in {summary['compute_us']:.0f} us")
        for name, ax in summary["axes"].items():
            times = ", ".join(f"{t:.3f}" for t in ax["switch_times"])
            print(f"  {name}: {ax['duration']:.4f} s, switches at [{times}]")
    else:
        print(json.dumps(summary))
    return 0


def cmd_demo(args) -> int:
    """Start the SITL in-process, fly a showcase with a target switch, plot it."""
    import asyncio
    import threading

    from service.daemon import Service, ServiceConfig
    from service.fly import FlySettings, fly_waypoints
    from service.plots import plot_flight
    from sitl.vehicle import SimVehicle, VehicleConfig, loopback_ports

    vehicle = SimVehicle(VehicleConfig(**loopback_ports()))
    sim_loop = asyncio.new_event_loop()
    thread = threading.Thread(target=sim_loop.run_until_complete, args=(vehicle.run(),), daemon=True)
    thread.start()
    config = ServiceConfig(connect=f"udpin:127.0.0.1:{vehicle.config.ports()['offboard_remote']}",
                           zenoh=False, log_dir=None)
    track, plans = [], []

    async def run():
        service = Service(config)
        await service.start()

        async def record():  # the flown path at 50 Hz, a plan every 0.5 s
            while True:
                est, out = service.estimate(), service.last_output
                if est is not None and service.engaged:
                    track.append(zup_to_ned(est.pos))
                    if out is not None and out.plan is not None and len(track) % 25 == 0:
                        plans.append(out.plan)
                await asyncio.sleep(0.02)

        recorder = asyncio.create_task(record())
        try:
            await service.wait_vehicle()
            print("skylap demo: take-off to 5 m")
            await fly_waypoints(service, [(0, 0, -5)], FlySettings(hold=1.0, land=False), print)
            print("skylap demo: 8 m north and 3 m up, switching within 1 m to 8 m east, then home")
            summary = await fly_waypoints(service, [(8, 0, -8), (8, 8, -8), (0, 0, -5)],
                                          FlySettings(hold=2.0), print)
        finally:
            recorder.cancel()
            await service.stop()
        return summary

    try:
        summary = asyncio.run(run())
    finally:
        sim_loop.call_soon_threadsafe(vehicle.stop)
        thread.join(timeout=5)
    plot_flight(np.array(track), plans, args.plot)
    print(f"reached {summary['reached']}, loop {summary['loop']}")
    print(f"plot written to {args.plot}")
    return 0 if summary["reached"] else 1


def sitl_config(args):
    """VehicleConfig from the TOML file (if any) with command-line overrides."""
    import dataclasses
    import tomllib

    from sitl.plant import PlantConfig
    from sitl.vehicle import VehicleConfig

    data = {}
    if args.config:
        try:
            with open(args.config, "rb") as fh:
                data = tomllib.load(fh)
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise CliError(f"--config {args.config}: {exc}") from None
    vehicle, plant = dict(data.get("vehicle", {})), dict(data.get("plant", {}))
    for name, table, cls in (("vehicle", vehicle, VehicleConfig), ("plant", plant, PlantConfig)):
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(table) - known
        if unknown:
            raise CliError(f"--config: unknown [{name}] keys {sorted(unknown)}")
    for key in ("speed", "seed", "instance", "host"):
        if getattr(args, key) is not None:
            vehicle[key] = getattr(args, key)
    if "wind" in plant:
        plant["wind"] = tuple(plant["wind"])
    try:
        return VehicleConfig(**vehicle, plant=PlantConfig(**plant))
    except TypeError as exc:
        raise CliError(f"--config: {exc}") from None


def cmd_sitl(args) -> int:
    import asyncio
    import logging
    import signal

    from sitl.vehicle import SimVehicle

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    vehicle = SimVehicle(sitl_config(args))

    async def run():
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, vehicle.stop)
        await vehicle.run()

    asyncio.run(run())
    print(vehicle.report())
    return 0


def _split_waypoints(argv: list[str]) -> tuple[list[str], list[str]]:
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


def main(argv: Sequence[str] | None = None) -> int:
    argv = _join_negative_vectors(sys.argv[1:] if argv is None else argv)
    argv, waypoints = _split_waypoints(argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if waypoints:
        args.waypoints = list(args.waypoints) + waypoints
    try:
        return {"plan": cmd_plan, "demo": cmd_demo, "sitl": cmd_sitl, "serve": cmd_serve,
                "fly": cmd_fly, "monitor": cmd_monitor}[args.command](args)
    except ValueError as exc:  # CliError included
        print(f"skylap {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
