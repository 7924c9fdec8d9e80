"""Fly waypoints with a running :class:`service.daemon.Service` and measure the flight.

Used by ``skylap fly goto`` and ``skylap demo``. Arrival is judged on the estimates the service
receives: within ``arrive_radius`` of the last waypoint and below ``arrive_speed``. The flight time
runs from the mission's first plan to arrival, so it compares directly with that plan's duration.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from protocol.frames import ned_to_zup, zup_to_ned

from .daemon import Service

log = logging.getLogger("skylap.fly")


@dataclass(frozen=True)
class FlySettings:
    arrive_radius: float = 0.1  #: [m]
    arrive_speed: float = 0.1  #: [m/s]
    hold: float = 5.0  #: seconds of hold measured after arrival
    timeout: float = 60.0  #: [s] to arrive
    land: bool = True


async def fly_waypoints(service: Service, waypoints_ned, settings: FlySettings | None = None,
                        progress: Callable[[str], None] | None = None) -> dict:
    """Engage, fly the waypoints, hold, (land); the summary of ``skylap fly goto --json``."""
    s = settings or FlySettings()
    say = progress or (lambda text: None)
    waypoints = [np.asarray(w, dtype=float) for w in waypoints_ned]
    if not service.engaged:
        await service.engage()
    #: (tick time, duration, target) of each leg's first plan, the mission's first plan first
    first_plan: list[tuple[float, float, np.ndarray]] = []

    def observe(now: float, est, out) -> None:
        target = service.core.target
        if out.plan is not None and service.engaged and (
                not first_plan or not np.array_equal(first_plan[-1][2], target)):
            first_plan.append((now, out.plan.duration, target))

    service.set_mission_ned(waypoints)
    service.tick_observers.append(observe)
    try:
        summary = await _fly(service, waypoints, s, say, first_plan)
    finally:
        service.tick_observers.remove(observe)
    if s.land and service.engaged:
        say("  landing")
        await service.hand_back("mission complete", "land")
        deadline = time.monotonic() + 30.0
        while service.vehicle_armed and time.monotonic() < deadline:
            await asyncio.sleep(0.1)
        say("  landed and disarmed" if not service.vehicle_armed else "  still armed after 30 s")
    summary["loop"] = {k: service.stats.summary()[k] for k in (
        "rate_hz", "period_jitter_p99_ms", "latency_p99_ms", "compute_p99_ms", "ticks",
        "missed_deadlines")}
    return summary


async def _fly(service: Service, waypoints: list[np.ndarray], s: FlySettings, say,
               first_plan: list[tuple[float, float, np.ndarray]]) -> dict:
    """Until arrival (then the hold) or the timeout; the summary without the loop figures."""
    say(f"flying {len(waypoints)} waypoint(s): " + " -> ".join(
        ",".join(f"{v:g}" for v in w) for w in waypoints))
    goal = waypoints[-1]
    started = time.monotonic()
    arrived_at = None
    last_said, seen_left = 0.0, service.core.waypoints_left
    while arrived_at is None and time.monotonic() - started < s.timeout:
        await asyncio.sleep(0.01)
        if not service.engaged:
            break
        est = service.estimate()
        if est is None:
            continue
        pos, vel = zup_to_ned(est.pos), zup_to_ned(est.vel)
        if service.core.waypoints_left != seen_left:
            seen_left = service.core.waypoints_left
            say(f"  switched to waypoint {len(waypoints) - seen_left} of {len(waypoints)}")
        dist = float(np.linalg.norm(pos - goal))
        to_go = float(np.linalg.norm(est.pos - service.core.target))
        if service.core.waypoints_left == 0 and dist < s.arrive_radius \
                and np.linalg.norm(vel) < s.arrive_speed:
            arrived_at = time.monotonic()
        elif time.monotonic() - last_said > 1.0:
            last_said = time.monotonic()
            say(f"  {to_go:6.2f} m to the current waypoint, {np.linalg.norm(vel):4.1f} m/s")
    plan_time, plan_duration, _ = first_plan[0] if first_plan else (None, None, None)
    summary = {"reached": arrived_at is not None, "first_plan_duration_s": plan_duration,
               "flight_time_s": arrived_at - plan_time
               if arrived_at is not None and plan_time is not None else None}
    if first_plan and np.array_equal(first_plan[-1][2], ned_to_zup(goal)):
        # the last waypoint's own first plan, from wherever the switch to it found the vehicle:
        # a mission's flight time covers every leg, this one the plan its arrival compares with
        leg_time, leg_duration, _ = first_plan[-1]
        summary["last_leg"] = {"first_plan_duration_s": leg_duration,
                               "flight_time_s": arrived_at - leg_time if arrived_at is not None else None}
    if arrived_at is None:
        reason = service.handed_back or f"not within {s.arrive_radius} m / {s.arrive_speed} m/s " \
                                        f"of the last waypoint after {s.timeout:.0f} s"
        say(f"  not reached: {reason}")
        summary["error"] = reason
    else:
        leg = summary.get("last_leg")
        last = f"; the last leg {leg['flight_time_s']:.2f} s (its first plan {leg['first_plan_duration_s']:.2f} s)" \
            if leg is not None and len(waypoints) > 1 else ""
        say(f"  arrived in {summary['flight_time_s']:.2f} s (first plan "
            f"{summary['first_plan_duration_s']:.2f} s){last}; holding {s.hold:.0f} s")
        summary.update(await _measure_hold(service, goal, s.hold))
        say(f"  hold: error {summary['final_pos_error_m'] * 1000:.0f} mm, "
            f"RMS speed {summary['hold']['rms_speed_mps']:.3f} m/s, "
            f"RMS rates {summary['hold']['rms_rates_radps']:.2f} rad/s")
    return summary


async def _measure_hold(service: Service, goal: np.ndarray, duration: float) -> dict:
    """Estimates and commands over ``duration`` of hold at ``goal``."""
    errors, speeds, rates = [], [], []
    end = time.monotonic() + duration
    while time.monotonic() < end and service.engaged:
        await asyncio.sleep(0.01)
        est, out = service.estimate(), service.last_output
        if est is None or out is None:
            continue
        errors.append(float(np.linalg.norm(zup_to_ned(est.pos) - goal)))
        speeds.append(float(np.linalg.norm(est.vel)))
        rates.append(float(np.linalg.norm(out.command.rates)))
    tail = max(1, len(errors) // 5)  # the last fifth: "once settled"

    def rms(values):
        return float(math.sqrt(np.mean(np.square(values)))) if values else float("nan")

    return {"final_pos_error_m": float(np.mean(errors[-tail:])) if errors else float("nan"),
            "final_speed_mps": float(np.mean(speeds[-tail:])) if speeds else float("nan"),
            "hold": {"duration_s": duration, "rms_speed_mps": rms(speeds),
                     "rms_rates_radps": rms(rates), "max_pos_error_m": max(errors, default=math.nan)}}


async def fly_laps(service: Service, runner, timeout: float, land: bool = True,
                   progress: Callable[[str], None] | None = None) -> None:
    """Engage, hand the loop to a :class:`service.laps.LapRunner` until it is done, then land
    (or hand back in HOLD)."""
    say = progress or (lambda text: None)
    if not service.engaged:
        await service.engage()
    service.set_controller(runner)
    started = time.monotonic()
    try:
        while not runner.done and service.engaged and time.monotonic() - started < timeout:
            await asyncio.sleep(0.05)
        if not runner.done:
            reason = service.handed_back or f"laps not finished within {timeout:.0f} s"
            runner.aborted = runner.aborted or reason
            say(f"  stopped: {reason}")
        await asyncio.sleep(1.0)  # let the hover settle before handing back
    finally:
        if service.engaged:
            await service.hand_back("laps complete", "land" if land else "hold")
        service.set_controller(None)
