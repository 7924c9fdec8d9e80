"""``skylap fly lap``: learn a periodic mission lap after lap (Paper IV ILC), in fast time or
with the daemon against a vehicle."""

from __future__ import annotations

import copy
import dataclasses
import json
import logging
import math
import os
import sys
import time

import numpy as np

from protocol.frames import ned_to_zup, zup_to_ned

from .common import (CliError, add_service_arguments, finite, output_file, parse_vector, positive, positive_int,
                     run_service, service_config, setup_logging)

log = logging.getLogger("skylap.laps")


def add_parser(sub) -> None:
    lap = sub.add_parser("lap", help="learn a periodic mission lap after lap (Paper IV ILC)")
    lap.add_argument("mission", choices=["figure8", "circle", "sinusoid"], help="the periodic mission")
    lap.add_argument("--laps", type=positive_int("--laps"), default=10, help="learning iterations (measured laps)")
    lap.add_argument("--speed", type=positive("--speed"), default=0.7, help="speed factor lambda")
    lap.add_argument("--speed-step", type=finite, default=0.0,
                     help="lambda added every --speed-every iterations (time scaling; 0: fixed speed)")
    lap.add_argument("--speed-every", type=positive_int("--speed-every"), default=5,
                     help="iterations between speed steps")
    lap.add_argument("--speed-max", type=positive("--speed-max"), default=1.0,
                     help="lambda the speed steps stop at")
    lap.add_argument("--order", type=positive_int("--order"), default=10, help="Fourier series order N")
    lap.add_argument("--model", choices=["simple", "full"], default="full",
                     help="closed-loop model: simple = Eq. (11), full = with attitude loop, lags, latency")
    lap.add_argument("--step", default=None,
                     help="measured[:FRACTION] | schedule | constant:MU | mmse[:VAR_D0,VAR_GAMMA,VAR_N] "
                          "(default: measured with 2 or more --measure-laps, else schedule)")
    lap.add_argument("--measure-laps", type=positive_int("--measure-laps"), default=2, help="laps averaged per iteration")
    lap.add_argument("--repeatability", type=int, default=0, metavar="K",
                     help="fly K extra laps with frozen corrections and report the repeatability")
    lap.add_argument("--max-rms", type=positive("--max-rms"), default=2.5,
                     help="a lap with a larger RMS error [m] stops learning and hovers")
    lap.add_argument("--max-peak", type=positive("--max-peak"), default=4.0,
                     help="[m] a lap whose peak error exceeds this stops learning (safe hover)")
    lap.add_argument("--center", default="0,0,-5", help="mission origin N,E,D (figure8: first obstacle)")
    lap.add_argument("--store", default="skylap-learning.json", help="learnt coefficients file")
    lap.add_argument("--no-store", action="store_true", help="neither load nor save coefficients")
    lap.add_argument("--fresh", action="store_true",
                     help="start from zero; a corrupt store is moved aside, never overwritten")
    lap.add_argument("--constrained", action="store_true",
                     help="each update within the thrust and tilt-rate limits (a QP; issue 16)")
    lap.add_argument("--margin", type=positive("--margin"), default=0.05,
                     help="--constrained: fraction of each limit kept free for the feedback")
    lap.add_argument("--time-scaling", action="store_true",
                     help="--constrained: slow the lap where even the constrained update saturates")
    lap.add_argument("--fast-time", action="store_true", help="in-process plant, no sockets")
    lap.add_argument("--seed", type=int, default=0, help="SITL seed for --fast-time")
    lap.add_argument("--plot", type=output_file, default=None, help="write RMS per lap and before/after top view")
    lap.add_argument("--json", action="store_true", help="last line: JSON summary")
    lap.add_argument("--no-land", action="store_true", help="hand back in HOLD instead of landing")
    add_service_arguments(lap)


def run(args) -> int:
    """Learn a periodic mission: fast time against the in-process SITL, or the real daemon."""
    from service.control.position import TrackingGains
    from service.laps import LapKind, LapRunner, LapSettings, LearningSetup, build_learner, repeatability_statistics, save

    for name, least in (("laps", 0), ("order", 0), ("speed_every", 1), ("measure_laps", 1),
                        ("repeatability", 0)):
        if getattr(args, name) < least:
            raise CliError(f"--{name.replace('_', '-')} must be >= {least}")
    if args.speed > args.speed_max and args.speed_step > 0:
        raise CliError("--speed is above --speed-max")
    if args.time_scaling and not args.constrained:
        raise CliError("--time-scaling needs --constrained")
    step = args.step or ("measured" if args.measure_laps >= 2 else "schedule")
    if step.startswith("measured") and args.measure_laps < 2:
        raise CliError("--step measured needs --measure-laps 2 or more (it measures the noise between them)")
    setup = LearningSetup(args.mission, args.speed, args.order, args.model, step, retimed=args.time_scaling)
    gains = TrackingGains()
    center = ned_to_zup(parse_vector(args.center, "--center"))
    mission, ilc = build_learner(setup, gains, center)
    out = (lambda text: print(text, file=sys.stderr, flush=True)) if args.json else \
        (lambda text: print(text, flush=True))
    settings = LapSettings(laps=args.laps, speed_step=args.speed_step, speed_every=args.speed_every,
                           speed_max=args.speed_max, measure_laps=args.measure_laps,
                           repeatability=args.repeatability, max_rms=args.max_rms,
                           max_peak=args.max_peak)
    show = lap_progress(out, args.laps)
    publish = []
    worker = []  #: over MAVLink, the executor that also takes the saves off the loop's thread

    def persist(learner, warp) -> None:
        try:
            save(store, setup, learner, warp)
        except OSError as exc:  # a full disk must not stop the flight; the next lap saves again
            log.error("saving the learnt correction failed: %s", exc)

    def on_lap(result):
        show(result)
        if store is not None and result.kind is LapKind.LEARNING:
            if worker:  # a save (write, fsync, rename) takes 1-6 ms: not on the tick
                worker[0].submit(persist, copy.deepcopy(ilc), runner.warp)
            else:
                persist(ilc, runner.warp)
        for fn in publish:
            fn(result)

    constrained = None
    if args.constrained:
        from service.learning.constrained import ConstrainedLearning, InputLimits

        constrained = ConstrainedLearning(InputLimits(gains.thrust_min, gains.thrust_max, gains.rate_max,
                                                      margin=args.margin))
    retiming = None
    if args.time_scaling:
        from service.learning.timing import Retiming

        retiming = Retiming()
    if args.fast_time:
        from service.core import CoreConfig

        core_config = CoreConfig(plan_deadline=None)  # no wall clock: reproducible for a seed
    else:
        config = service_config(args)
        core_config = config.core
    runner = LapRunner(mission, ilc, settings, gains, core_config, on_lap=on_lap, constrained=constrained,
                       retiming=retiming)
    store = None if args.no_store else open_store(args.store, setup, ilc, args.fresh, out, runner)
    period = mission.nominal_period / args.speed
    budget = 60.0 + (args.laps * (settings.settle_laps + settings.measure_laps)
                     + args.repeatability + 3) * period * 1.5
    out(f"{args.mission}: period {mission.nominal_period:.3f} s at lambda 1, "
        f"{period:.3f} s at {args.speed:g}; order {args.order}, {args.model} model, step {step}")
    if args.fast_time:
        from service.fasttime import fly
        from sitl.vehicle import SimVehicle, VehicleConfig

        vehicle_config = VehicleConfig(seed=args.seed, plant=dataclasses.replace(VehicleConfig().plant, seed=args.seed))
        vehicle = SimVehicle.hovering(vehicle_config, zup_to_ned(runner.hover.target))
        fly(runner, vehicle, budget, on_tick=lambda t, o: runner.done)
    else:
        from service.fly import fly_laps

        loop = {}
        setup_logging(args.verbose)

        async def body(service):
            from concurrent.futures import ThreadPoolExecutor

            await service.wait_vehicle(timeout=15.0)
            publish.append(lambda r: service.monitoring.publish("learning", lambda: learning_message(r, ilc)))
            with ThreadPoolExecutor(1, thread_name_prefix="skylap-learning") as updates:
                runner.background = updates.submit  # an update (10-22 ms constrained) must not hold the tick
                worker.append(updates)
                await fly_laps(service, runner, budget, land=not args.no_land, progress=out)
            loop.update({k: service.stats.summary()[k] for k in (
                "rate_hz", "period_jitter_p99_ms", "latency_p99_ms", "compute_p99_ms", "compute_max_ms", "ticks",
                "missed_deadlines")})

        run_service(config, body, args.realtime)
    rep = repeatability_statistics(runner.results, mission.nominal_period)
    summary = {"mission": args.mission, "period_s": mission.nominal_period,
               "laps": [{"speed": r.speed, "rms_m": r.rms_m, "peak_m": r.peak_m,
                         "thrust_saturated": r.thrust_saturated, "rate_saturated": r.rate_saturated,
                         "lap_time_s": r.lap_time_s}
                        for r in runner.results if r.kind is LapKind.LEARNING],
               "aborted": runner.aborted}
    if not args.fast_time:
        summary["loop"] = loop
    if constrained is not None:
        summary["constrained_steps"] = [{k: v for k, v in dataclasses.asdict(step).items() if k != "acceleration"}
                                        for step in constrained.steps]
    frozen = [r for r in runner.results if r.kind is LapKind.FROZEN]
    if frozen:
        summary["frozen_laps_rms_m"] = [r.rms_m for r in frozen]
        summary["frozen_laps"] = [{"rms_m": r.rms_m, "thrust_saturated": r.thrust_saturated,
                                   "rate_saturated": r.rate_saturated, "lap_time_s": r.lap_time_s} for r in frozen]
        summary["repeatability_rms_m"] = rep.mean
        summary["repeatability"] = dataclasses.asdict(rep)
        mean = np.mean(summary["frozen_laps_rms_m"])
        out(f"repeatability limit {rep.mean * 1000:.1f} mm (95 % interval {rep.low * 1000:.1f}-"
            f"{rep.high * 1000:.1f} mm over {rep.laps} laps, sd {rep.std * 1000:.1f}); frozen laps RMS mean "
            f"{mean * 1000:.1f} mm ({mean / rep.mean:.2f}x)")
    if runner.aborted:
        out(f"learning stopped: {runner.aborted}")
    if args.plot:
        from service.plots import plot_learning

        plot_learning(runner.results, mission, ilc, args.plot)
        out(f"plot written to {args.plot}")
    if args.json:
        print(json.dumps(summary))
    return 1 if runner.aborted else 0


def open_store(path: str, setup, ilc, fresh: bool, out, runner=None):
    """The learning store at ``path``, its saved corrections loaded into ``ilc`` (unless ``fresh``).
    A corrupt store is an error, or with ``fresh`` moved aside (never overwritten)."""
    from service.laps import resume
    from service.learning.store import CorruptStoreError, LearningStore

    store = LearningStore(path)
    try:
        note = None if fresh else resume(store, setup, ilc, runner)
        if fresh:
            store.load()
    except CorruptStoreError as exc:
        if not fresh:
            raise CliError(f"{exc}; pass --fresh to move it aside and start from zero") from None
        aside = f"{path}.corrupt-{time.strftime('%Y%m%d-%H%M%S')}"
        os.replace(path, aside)
        out(f"corrupt learning file moved to {aside}")
        note = None
    out(note or f"learning {setup.mission} from zero correction")
    return store


def lap_progress(out, total: int):
    def show(result) -> None:
        from service.laps import LapKind

        label = f"lap {result.iteration + 1:3d}/{total}" if result.kind is LapKind.LEARNING else "frozen lap"
        bar = "#" * max(1, min(40, int(round(8 * math.log10(max(result.rms_m * 1000, 1.0))))))
        out(f"{label}  speed {result.speed:.2f}  RMS {result.rms_m * 1000:8.1f} mm  "
            f"peak {result.peak_m * 1000:8.1f} mm  at the thrust cap {100 * result.thrust_saturated:4.1f} %, "
            f"rate cap {100 * result.rate_saturated:4.1f} %  lap {result.lap_time_s:.3f} s  {bar}")
    return show


def learning_message(result, ilc):
    from protocol.monitor import Learning

    return Learning(result.iteration, result.speed, result.rms_m, result.peak_m, ilc.order,
                    ilc.step_size(), {"re": ilc.coefficients.real.tolist(),
                                      "im": ilc.coefficients.imag.tolist()})
