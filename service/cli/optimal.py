"""``skylap optimal``: certified minimum-time maneuvers of Paper I, one or a sweep.

Positions and velocities are local NED like every other command; the maneuver must lie in one
vertical plane (Paper I's 2-D model), whose horizontal direction is taken from the displacement
(or the velocities) and reported as a heading.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np

from .common import CliError, finite, output_file, parse_vector, positive

PARALLEL = 1e-9


def add_parser(sub) -> None:
    p = sub.add_parser("optimal", help="certified minimum-time maneuvers of the 2-D model (Paper I)")
    _vehicle_arguments(p)
    p.add_argument("--to", default=None, help="final position N,E,D [m]")
    p.add_argument("--from", dest="start", default="0,0,0", help="initial position N,E,D [m]")
    p.add_argument("--vel", default="0,0,0", help="initial velocity N,E,D [m/s]")
    p.add_argument("--vel-to", default="0,0,0", help="final velocity N,E,D [m/s]")
    p.add_argument("--pitch", type=finite, default=0.0,
                   help="initial pitch [deg], positive tilting the thrust along the plane's heading")
    p.add_argument("--pitch-to", type=finite, default=0.0, help="final pitch [deg], before flips")
    p.add_argument("--flips", type=int, default=None,
                   help="full turns added to the final pitch; without it 0, +1 and -1 are tried and the fastest kept")
    p.add_argument("--samples", type=positive("--samples"), default=None, help="also output samples every DT seconds")
    p.add_argument("--plot", type=output_file, default=None,
                   help="PNG of states, inputs and switching functions (Paper I Figs. 4 and 7)")
    p.add_argument("--json", action="store_true", help="last stdout line: one JSON object")
    sweeps = p.add_subparsers(dest="sweep", required=False, metavar="sweep")
    s = sweeps.add_parser("sweep", help="rest-to-rest maneuvers over a range of distances (Paper I Figs. 2 and 5)")
    s.add_argument("direction", choices=("vertical", "horizontal"), help="straight up, or across")
    s.add_argument("--to-max", type=positive("--to-max"), required=True, help="largest distance [m]")
    s.add_argument("--step", type=positive("--step"), default=0.1, help="distance step [m]")
    s.add_argument("--plot", dest="sweep_plot", type=output_file, default=None,
                   help="PNG of duration and switching times against distance")
    s.add_argument("--json", dest="sweep_json", action="store_true", help="last stdout line: one JSON object")


def _vehicle_arguments(p) -> None:
    p.add_argument("--a-min", type=positive("--a-min"), default=1.0, help="min thrust [m/s^2] (Table 1)")
    p.add_argument("--a-max", type=positive("--a-max"), default=20.0, help="max thrust [m/s^2] (Table 1)")
    p.add_argument("--omega-max", type=positive("--omega-max"), default=10.0, help="pitch rate limit [rad/s] (Table 1)")


def in_plane(start, end, vel, vel_to, pitch: float, pitch_to: float):
    """NED end points to Paper I's plane: (x, xd, z, zd, theta) each, and the plane's heading."""
    displacement = end - start
    horizontal = [displacement[:2], vel[:2], vel_to[:2]]
    scale = max(1.0, *(np.linalg.norm(h) for h in horizontal))
    direction = next((h / np.linalg.norm(h) for h in horizontal if np.linalg.norm(h) > PARALLEL * scale),
                     np.array([1.0, 0.0]))
    for h in horizontal:
        if abs(direction[0] * h[1] - direction[1] * h[0]) > PARALLEL * scale:
            raise CliError("the maneuver does not lie in one vertical plane (its displacement and velocities "
                           "point different ways horizontally): only the 2-D model of Paper I is solved")
    along = lambda v: float(direction @ v[:2])  # noqa: E731
    start_state = (0.0, along(vel), 0.0, -float(vel[2]), math.radians(pitch))
    end_state = (along(displacement), along(vel_to), -float(displacement[2]), -float(vel_to[2]),
                 math.radians(pitch_to))
    return start_state, end_state, math.degrees(math.atan2(direction[1], direction[0]))


def run(args) -> int:
    from service.planning import timeoptimal as to

    try:
        vehicle = to.Vehicle2D(args.a_min, args.a_max, args.omega_max)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    try:
        if args.sweep:
            return _run_sweep(args, vehicle)
        return _run_one(args, vehicle)
    except to.SolverUnavailable as exc:
        raise CliError(str(exc)) from None


def _run_one(args, vehicle) -> int:
    from service.planning import timeoptimal as to

    if args.to is None:
        raise CliError("--to is required (or: skylap optimal sweep vertical|horizontal --to-max M)")
    vectors = [parse_vector(getattr(args, name), option) for name, option in
               (("start", "--from"), ("to", "--to"), ("vel", "--vel"), ("vel_to", "--vel-to"))]
    say = (lambda text: print(text, file=sys.stderr)) if args.json else print
    try:
        start, end, heading = in_plane(*vectors, args.pitch, args.pitch_to)
    except CliError:
        if np.any(vectors[3]) or args.pitch or args.pitch_to or args.flips is not None:
            raise CliError("the maneuver does not lie in one vertical plane: the 3-D solver takes a start "
                           "position and velocity to rest at --to, without --vel-to, --pitch, --pitch-to "
                           "or --flips") from None
        return _run_spatial(args, vehicle, vectors, say)
    maneuver = to.solve(vehicle, to.Boundary(start, end), flips=args.flips)
    for line in describe(maneuver, heading):
        say(line)
    if args.plot:
        from service.plots import plot_optimal

        plot_optimal(maneuver, args.plot)
        say(f"plot: {args.plot}")
    if args.json:
        out = {**maneuver.summary(), "heading_deg": heading}
        if args.samples:
            out["samples"] = {k: v.tolist() for k, v in maneuver.samples(args.samples).items()}
        print(json.dumps(out))
    return 0 if maneuver.certified else 1


def _run_spatial(args, vehicle, vectors, say) -> int:
    """A move out of every vertical plane: the 3-D direct method (``timeoptimal.spatial``)."""
    from protocol.frames import ned_to_zup, zup_to_ned
    from service.planning.timeoptimal.spatial import solve_spatial

    start, end, vel = vectors[0], vectors[1], vectors[2]
    result = solve_spatial(vehicle, ned_to_zup(start), ned_to_zup(end), ned_to_zup(vel))
    say(f"minimum time {result.duration:.4f} s by the 3-D direct method (not certified: not refined; "
        f"{'converged' if result.converged else 'NOT converged: ' + result.status}); optimality residuals: "
        f"H spread {result.hamiltonian_spread:.2g}, thrust law broken on {100 * result.thrust_law:.0f} % of "
        f"the judged intervals, rate law 1 - cos {result.rate_law:.2g}")
    say(f"the Paper II generator's plan of the same move: {result.generator_duration:.4f} s "
        f"({result.generator_duration / result.duration:.2f}x); compute {result.compute_s:.2f} s")
    if args.plot:
        from service.plots import plot_spatial

        plot_spatial(result, args.plot)
        say(f"plot: {args.plot}")
    if args.json:
        out = result.summary()
        if args.samples:
            t = np.arange(0.0, result.duration + 1e-12, args.samples)
            def at(series):
                return zup_to_ned(np.array([np.interp(t, result.t, series[:, k]) for k in range(3)]).T).tolist()

            out["samples"] = {"t": t.tolist(), "pos_ned": at(result.position), "vel_ned": at(result.velocity)}
        print(json.dumps(out))
    return 0 if result.converged else 1


def describe(maneuver, heading: float | None = None) -> list[str]:
    verdict = "certified" if maneuver.certified else \
        "NOT certified: " + ", ".join(f"{name} {getattr(maneuver.certificate, name):.2g}"
                                      for name in maneuver.certificate.failures)
    lines = [f"minimum time {maneuver.duration:.4f} s, {verdict}; flips {maneuver.flips}"
             + (f"; plane heading {heading:.1f} deg" if heading is not None else "")]
    lines.append("rate:   " + ", ".join(f"{a.kind} {a.start:.4f}-{a.end:.4f} s" for a in maneuver.arcs))
    lines.append(f"thrust: starts at {'max' if maneuver.thrust_starts_high else 'min'}, switches at "
                 + (", ".join(f"{t:.4f}" for t in maneuver.thrust_switches) or "none") + " s")
    tried = ", ".join(f"{n:+d}: {d:.4f} s" + ("" if c else " (not certified)" if c is False else " (direct, slower)")
                      for n, d, c in maneuver.candidates)
    lines.append(f"starts (flips): {tried}; compute {maneuver.compute_s:.2f} s")
    return lines


def _run_sweep(args, vehicle) -> int:
    from service.planning import timeoptimal as to

    say = (lambda text: print(text, file=sys.stderr, flush=True)) if args.sweep_json else \
        (lambda text: print(text, flush=True))

    def progress(i, n, m):
        mark = "" if m.certified else "  NOT certified: " + ", ".join(m.certificate.failures)
        say(f"[{i:3d}/{n}] {i * args.step:6.2f} m  {m.duration:.4f} s  flips {m.flips:+d}  "
            f"{'/'.join(a.kind for a in m.arcs)}  {m.compute_s:.1f} s{mark}")

    results = to.sweep(vehicle, args.direction, args.to_max, args.step, progress)
    changes = to.structure_changes(results)
    times = np.array([m.compute_s for m in results])
    failed = [m for m in results if not m.certified]
    say(f"{len(results) - len(failed)} of {len(results)} certified; compute median {np.median(times):.2f} s, "
        f"worst {np.max(times):.2f} s")
    for distance, before, after in changes:
        say(f"structure change at {distance:.2f} m: {before} -> {after}")
    if args.sweep_plot:
        from service.plots import plot_optimal_sweep

        plot_optimal_sweep(results, args.direction, changes, args.sweep_plot)
        say(f"plot: {args.sweep_plot}")
    if args.sweep_json:
        print(json.dumps({"direction": args.direction, "maneuvers": [
            {"distance": d, **m.summary()} for d, m in zip(args.step * np.arange(1, len(results) + 1), results)],
            "structure_changes": [{"distance": d, "before": b, "after": a} for d, b, a in changes]}))
    return 0 if not failed else 1
