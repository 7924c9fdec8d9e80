"""The ``skylap`` command. User-facing positions are local NED metres, like every MAVLink tool."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Sequence

import numpy as np

from protocol.frames import ned_to_zup, rot_zup_to_ned, rot_to_quat, zup_to_ned, flu_to_frd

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
    demo = sub.add_parser("demo", help="showcase: plan the thesis maneuvers and plot them")
    demo.add_argument("--plot", default="skylap-demo.png")
    return parser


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
    from service.planning.decoupling import VehicleLimits
    from service.planning.generator import Generator, InitialState, PlannerSettings
    from service.plots import plot_plans

    print("skylap demo: the Paper II Sec. 8.1 maneuvers (a_max 20, a_min 1, omega 10 rad/s)")
    plans = []
    for label, to_ned in (("8 m north + 8 m up", (8, 0, -8)), ("10 m north", (10, 0, 0))):
        for mode in ("paper", "tight", "verified"):
            gen = Generator(VehicleLimits(), PlannerSettings(jerk_bound=mode))
            plan = gen.plan(InitialState(np.zeros(3)), ned_to_zup(np.array(to_ned, float)))
            s = plan_summary(plan)
            print(f"  {label:20s} {mode:9s} {plan.duration:.3f} s  peak rate "
                  f"{s['max_body_rate']:.2f} rad/s  feasible {s['feasible']}")
            plans.append((f"{label}, {mode}", plan))
    plot_plans(plans, args.plot)
    print(f"plot written to {args.plot}")
    return 0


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


def main(argv: Sequence[str] | None = None) -> int:
    argv = _join_negative_vectors(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return {"plan": cmd_plan, "demo": cmd_demo, "sitl": cmd_sitl}[args.command](args)
    except ValueError as exc:  # CliError included
        print(f"skylap {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
