"""``skylap plan``: one maneuver of the Paper II generator, printed, as JSON, sampled or plotted."""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys

import numpy as np

from protocol.frames import flu_to_frd, ned_to_zup, rot_to_quat, rot_zup_to_ned, zup_to_ned

from .common import CliError, finite, output_file, parse_vector, positive

def frame_yaw(text: str) -> float | None:
    """``--frame-yaw``: ``auto`` (None) or degrees."""
    if text == "auto":
        return None
    try:
        return math.radians(finite(text))
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected auto or degrees, got {text!r}") from None


def fraction(name: str):
    """An argparse type: a number in (0, 1)."""
    def convert(text):
        value = finite(text)
        if not 0 < value < 1:
            raise argparse.ArgumentTypeError(f"{name} must be in (0, 1), got {text!r}")
        return value
    return convert


def add_parser(sub) -> None:
    p = sub.add_parser("plan", help="plan one maneuver (Paper II)")
    p.add_argument("--to", default=None, help="target N,E,D [m] (or --intercept)")
    p.add_argument("--intercept", default=None, metavar="N,E,D",
                   help="pass this point at --at seconds, then rest as soon as possible (Paper III)")
    p.add_argument("--at", type=positive("--at"), default=None, help="[s] the interception time")
    p.add_argument("--space-min", default=None, metavar="N,E,D",
                   help="with --intercept: the box the whole maneuver stays in, lower corner")
    p.add_argument("--space-max", default=None, metavar="N,E,D", help="... and upper corner")
    p.add_argument("--from", dest="start", default="0,0,0", help="initial position N,E,D [m]")
    p.add_argument("--vel", default="0,0,0", help="initial velocity N,E,D [m/s]")
    p.add_argument("--acc", default="0,0,0",
                   help="initial kinematic acceleration N,E,D [m/s^2]; 0,0,0 = hover (Eq. (35))")
    p.add_argument("--a-min", type=positive("--a-min"), default=1.0, help="min thrust [m/s^2]")
    p.add_argument("--a-max", type=positive("--a-max"), default=20.0, help="max thrust [m/s^2]")
    p.add_argument("--omega-max", type=positive("--omega-max"), default=10.0,
                   help="roll/pitch rate limit [rad/s]")
    p.add_argument("--thrust-rate-max", type=positive("--thrust-rate-max"), default=math.inf,
                   help="how fast the motors change the thrust [m/s^3] (default: no limit, the thesis' model)")
    p.add_argument("--optimize", choices=("full", "alpha", "none"), default="full",
                   help="what the search optimises: alpha and zdd_min, alpha only, or nothing")
    p.add_argument("--eps", type=positive("--eps"), default=1e-3, help="alpha bisection tolerance")
    p.add_argument("--zmin-step", type=positive("--zmin-step"), default=0.25,
                   help="zdd_min grid step [m/s^2], grid anchored at a_min - g")
    p.add_argument("--alpha-x", type=fraction("--alpha-x"), default=1 / math.sqrt(2),
                   help="fixed alpha_x in (0, 1) for --optimize none (1/sqrt(2): x and y equal)")
    p.add_argument("--alpha-z", type=fraction("--alpha-z"), default=0.5,
                   help="fixed alpha_z in (0, 1) for --optimize none")
    p.add_argument("--zdd-min", type=finite, default=None,
                   help="fixed zdd_min for --optimize none|alpha (default (a_min - g) / 2)")
    p.add_argument("--jerk-bound", choices=("tight", "paper", "verified", "split", "capped", "peak"), default="tight",
                   help="per-axis jerk bound: tight, Paper II's as printed, verified, split, capped or peak (issue 11)")
    p.add_argument("--frame-yaw", type=frame_yaw, default="auto", help="decoupling frame yaw: auto or degrees")
    p.add_argument("--deadline-ms", type=positive("--deadline-ms"), default=None,
                   help="anytime budget: best feasible plan found within this time")
    p.add_argument("--samples", type=positive("--samples"), default=None,
                   help="also output samples every DT seconds")
    p.add_argument("--plot", type=output_file, default=None, help="write a plot of the plan to this PNG")
    p.add_argument("--json", action="store_true", help="last stdout line: one JSON object")


def use_ahead_of_time_kernels() -> None:
    """Plan with the kernels compiled ahead of time (:mod:`service.planning.jit`: 0.3 s of
    start-up instead of 1.0 s), building them on the first run; numba's JIT if that fails or
    ``SKYLAP_AOT=0``. Must run before the planner is imported."""
    from service.planning import aot
    from service.planning.jit import AOT_ENV

    if os.environ.get(AOT_ENV) == "0":
        return
    if aot.load() is None:
        print(f"skylap plan: first run: compiling the planner ahead of time, once (about 20 s; "
              f"{AOT_ENV}=0 skips it) ...", file=sys.stderr, flush=True)
        ours = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(aot.__file__))))
        built = subprocess.run([sys.executable, "-m", "service.planning.aot"], capture_output=True,
                               text=True, env={**os.environ, AOT_ENV: "0"},
                               cwd=ours)  # not a user's directory with a service/ of its own
        if built.returncode != 0:
            last = (built.stderr.strip().splitlines() or ["no output"])[-1]
            print(f"skylap plan: the ahead-of-time build failed ({last}); planning with numba's JIT",
                  file=sys.stderr)
            return
    os.environ[AOT_ENV] = "1"


def _intercept_from_args(args):
    from service.planning.decoupling import VehicleLimits
    from service.planning.intercept import InterceptionError, InterceptSettings, SpaceLimits, plan_interception

    if args.at is None:
        raise CliError("--intercept needs --at T (seconds from now)")
    if (args.space_min is None) != (args.space_max is None):
        raise CliError("give both --space-min and --space-max, or neither")
    space = None
    if args.space_min is not None:
        lo, hi = parse_vector(args.space_min, "--space-min"), parse_vector(args.space_max, "--space-max")
        corners = np.sort(np.stack([ned_to_zup(lo), ned_to_zup(hi)]), axis=0)
        if not np.all(lo < hi):
            raise CliError(f"--space-min {args.space_min} must be below --space-max {args.space_max} on every axis")
        space = SpaceLimits(corners[0], corners[1])
    limits = VehicleLimits(a_min=args.a_min, a_max=args.a_max, omega_xy_max=args.omega_max,
                           thrust_rate_max=args.thrust_rate_max)
    try:
        return plan_interception(limits, ned_to_zup(parse_vector(args.start, "--from")),
                                 ned_to_zup(parse_vector(args.vel, "--vel")), ned_to_zup(parse_vector(args.acc, "--acc")),
                                 ned_to_zup(parse_vector(args.intercept, "--intercept")), args.at, space,
                                 InterceptSettings(frame_yaw=args.frame_yaw))
    except InterceptionError as exc:
        raise CliError(f"--intercept {args.intercept} --at {args.at:g}: {exc}") from None


def _plan_from_args(args):
    from service.planning.decoupling import VehicleLimits
    from service.planning.generator import Generator, InitialState, PlannerSettings, warm_up
    from service.planning.jit import aot_active

    limits = VehicleLimits(a_min=args.a_min, a_max=args.a_max, omega_xy_max=args.omega_max,
                           thrust_rate_max=args.thrust_rate_max)
    settings = PlannerSettings(jerk_bound=args.jerk_bound, optimize=args.optimize, eps=args.eps,
                               zmin_step=args.zmin_step, alpha_x=args.alpha_x, alpha_z=args.alpha_z,
                               zdd_min=args.zdd_min, frame_yaw=args.frame_yaw)
    initial = InitialState(ned_to_zup(parse_vector(args.start, "--from")),
                           ned_to_zup(parse_vector(args.vel, "--vel")),
                           ned_to_zup(parse_vector(args.acc, "--acc")))
    target = ned_to_zup(parse_vector(args.to, "--to"))
    if np.array_equal(initial.pos, target) and not np.any(initial.vel) and not np.any(initial.acc):
        raise CliError(f"--to {args.to} is where the vehicle already rests (--from {args.start}): "
                       "nothing to plan")
    deadline = None if args.deadline_ms is None else args.deadline_ms / 1000.0
    if not aot_active():  # the plan's compute time without the JIT kernels' loading
        warm_up((settings.jerk_bound,))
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
        "max_body_rate": verdict.max_body_rate, "max_thrust_rate": verdict.max_thrust_rate,
        "thrust_min": verdict.thrust_min,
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


def run(args) -> int:
    if (args.to is None) == (args.intercept is None):
        raise CliError("give --to N,E,D, or --intercept N,E,D --at T")
    use_ahead_of_time_kernels()
    interception = None
    if args.intercept is not None:
        interception = _intercept_from_args(args)
        plan = interception.plan
    else:
        plan = _plan_from_args(args)
    summary = plan_summary(plan, args.samples)
    if interception is not None:
        summary.update({"intercept_time": interception.t_hat, "intercept_error_m": interception.intercept_error,
                        "time_to_rest_s": interception.time_to_rest, "c_x": interception.c_x,
                        "c_z": interception.c_z, "intercept_ned": zup_to_ned(interception.q_hat).tolist(),
                        "rest_ned": zup_to_ned(plan.target).tolist(),
                        "axis_cases": [c.name.lower() for c in interception.cases],
                        "compute_us": interception.compute_s * 1e6})
    if args.plot:
        from service.plots import plot_plan
        plot_plan(plan, args.plot)
    if not args.json:
        if interception is not None:
            print(f"passes {summary['intercept_ned']} at {interception.t_hat:.3f} s (miss "
                  f"{interception.intercept_error:.1e} m), at rest at {np.round(summary['rest_ned'], 3).tolist()} "
                  f"after {interception.time_to_rest:.3f} s; c_x {interception.c_x:.3f} c_z {interception.c_z:.3f}; "
                  f"axes {', '.join(summary['axis_cases'])}")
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
