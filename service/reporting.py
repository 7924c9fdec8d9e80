"""What the daemon reports of its ticks: CSV rows and zenoh messages, built from plain data.

Pure functions of immutable inputs (the plan, the estimate, the output), so the zenoh thread can
build a message after the tick has moved on; :class:`Schedule` decimates them to their rates.
"""

from __future__ import annotations

import math

import numpy as np

from protocol import monitor
from protocol.frames import flu_to_frd, rot_to_quat, rot_zup_to_ned, zup_to_ned
from protocol.mavlink import euler_of

from .core import Estimate, Output


class Schedule:
    """Per-topic publishing rates: ``due(topic, now)`` is True at most ``rate`` times a second."""

    def __init__(self, rates_hz: dict[str, float]):
        self.periods = {topic: 1.0 / hz for topic, hz in rates_hz.items()}
        self._next = {topic: 0.0 for topic in rates_hz}

    def due(self, topic: str, now: float) -> bool:
        if now < self._next[topic]:
            return False
        self._next[topic] = now + self.periods[topic]
        return True


def csv_row(now: float, wall: float, est: Estimate | None, out: Output | None, thrust: float | None,
            compute_s: float | None, vehicle_mode: str | None, target) -> tuple:
    """One row of the flight log, in the order of :data:`service.flightlog.CSV_COLUMNS`; ``out``
    None while the daemon is not streaming (before engaging, after handing back)."""
    nan3 = (math.nan,) * 3
    pos = zup_to_ned(est.pos) if est is not None else nan3
    vel = zup_to_ned(est.vel) if est is not None else nan3
    euler = nan3
    if est is not None and np.all(np.isfinite(est.attitude)):
        euler = np.degrees(euler_of(rot_to_quat(rot_zup_to_ned(est.attitude))))
    rates = flu_to_frd(out.command.rates) if out is not None else (None,) * 3
    return (now, wall, out.mode.value if out is not None else "idle", vehicle_mode,
            *map(float, pos), *map(float, vel), *map(float, euler),
            *(None if r is None else float(r) for r in rates), thrust,
            *(map(float, zup_to_ned(target)) if target is not None else (None,) * 3),
            out.plan.duration if out is not None and out.plan is not None else None,
            compute_s * 1000 if compute_s is not None else None,
            str(out.failsafe) if out is not None and out.failsafe else None)


def plan_message(plan, t: float, samples: int = 40, intercept: tuple | None = None) -> monitor.PlanMessage:
    """The ``plan`` message: per-axis switching times (planning frame) and an NED polyline;
    for an interception, ``intercept`` = (role, :class:`~service.planning.intercept.Interception`)."""
    times = np.linspace(0.0, plan.duration, samples)
    pos = plan.sample(times)[0]
    meets = None
    if intercept is not None:
        role, interception = intercept
        meets = {"role": role, "t_hat_s": interception.t_hat, "q_hat_ned": zup_to_ned(interception.q_hat).tolist()}
    return monitor.PlanMessage(
        t, plan.duration, zup_to_ned(plan.target).tolist(), math.degrees(plan.frame_yaw),
        plan.compute_s * 1000,
        [{"duration_s": ax.tf, "switch_times": [float(x) for x in ax.switch_times()], "jerk": lim.jerk}
         for ax, lim in zip(plan.axes, plan.axis_limits)],
        {"t": times.round(4).tolist(), "ned": zup_to_ned(pos).round(4).tolist()}, meets)


def state_message(now: float, est: Estimate | None, out: Output, thrust_at_full: float) -> monitor.State:
    return monitor.State(now, out.mode.value, zup_to_ned(est.pos).tolist() if est else None,
                         zup_to_ned(est.vel).tolist() if est else None,
                         flu_to_frd(out.command.rates).tolist(), out.command.thrust / thrust_at_full)


def status_message(now: float, vehicle, session, out: Output | None, est: Estimate | None, core,
                   loop: dict, counters: dict, final: bool = False) -> monitor.Status:
    """The ``status`` message from the vehicle view, the offboard session, the last output, the
    estimate, the core's targets, the loop statistics and the counters."""
    return monitor.Status(
        vehicle_mode=vehicle.mode,
        core_mode=out.mode.value if out else None, loop=loop, final=final, armed=vehicle.armed,
        engaged=session.engaged, session=session.phase.value,
        failsafe=str(out.failsafe) if out and out.failsafe else None, handed_back=session.handed_back,
        pos_ned=zup_to_ned(est.pos).tolist() if est is not None else None,
        speed_mps=float(np.linalg.norm(est.vel)) if est is not None else None,
        estimate_age_s=now - est.time if est is not None else None,
        target_ned=zup_to_ned(core.target).tolist() if core.target is not None else None,
        waypoints_left=core.waypoints_left, counters=counters)
