"""``skylap bench optimality``: how much of the vehicle's performance skylap uses (issue 12).

Against the certified minimum time of Paper I (:mod:`service.planning.timeoptimal`), over a
fixed set of hover-to-hover maneuvers (every one lies in a vertical plane, so the 2-D optimum
is the vehicle's):

- the generator's plan duration (Paper II) in each jerk mode, with the same limits;
- the closed-loop flight of :class:`service.core.FlightCore` in fast time against the SITL (its
  arrival within 0.1 m and 0.1 m/s), against the minimum time in the planner's own limits;
- Paper I Sec. 6.2's linear controller (settled within 1 %), horizontal and vertical;
- Paper I Sec. 6.1: the 5 m horizontal move against the maximum thrust.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from service.planning.decoupling import JerkBound, VehicleLimits
from service.planning.generator import Generator, InitialState, PlannerSettings
from service.planning.timeoptimal import Boundary, Vehicle2D, solve
from service.planning.timeoptimal.linear import settle_time

#: (name, across [m], up [m]): short and long, vertical up and down, horizontal, diagonal
MANEUVERS = (("up 0.5 m", 0.0, 0.5), ("up 2 m", 0.0, 2.0), ("up 5 m", 0.0, 5.0),
             ("down 0.5 m", 0.0, -0.5), ("down 2 m", 0.0, -2.0), ("down 5 m", 0.0, -5.0),
             ("across 0.5 m", 0.5, 0.0), ("across 2 m", 2.0, 0.0), ("across 5 m", 5.0, 0.0),
             ("across 10 m", 10.0, 0.0), ("across 20 m", 20.0, 0.0),
             ("5 across 5 up", 5.0, 5.0), ("5 across 5 down", 5.0, -5.0), ("10 across 3 down", 10.0, -3.0),
             ("2 across 1 up", 2.0, 1.0))
MODES = (JerkBound.TIGHT, JerkBound.PAPER, JerkBound.PEAK, JerkBound.VERIFIED)
TABLE_1 = VehicleLimits(a_min=1.0, a_max=20.0, omega_xy_max=10.0)
START_NED = np.array([0.0, 0.0, -20.0])  #: high enough for the 5 m descents


@dataclass(frozen=True)
class Row:
    name: str
    minimum: float  #: [s] certified minimum time, Table 1 limits
    certified: bool
    generator: dict  #: jerk mode -> plan duration [s], Table 1 limits
    minimum_planner_box: float  #: [s] the minimum time in FlightCore's own limits
    flight: float  #: [s] FlightCore's arrival in fast time against the SITL (nan: never)
    first_plan: float  #: [s] FlightCore's first plan


def _vehicle(limits: VehicleLimits) -> Vehicle2D:
    return Vehicle2D(limits.a_min, limits.a_max, limits.omega_xy_max, limits.g)


def generator_duration(limits: VehicleLimits, mode: JerkBound, across: float, up: float) -> float:
    plan = Generator(limits, PlannerSettings(jerk_bound=mode)).plan(InitialState(np.zeros(3)),
                                                                    np.array([across, 0.0, up]))
    return plan.duration


def closed_loop(across: float, up: float, seed: int = 0) -> tuple[float, float]:
    """FlightCore's arrival and first plan [s] for the move from a hover, fast time."""
    from service.core import CoreConfig, FlightCore
    from service.fasttime import fly_goto
    from sitl.vehicle import SimVehicle, VehicleConfig

    target = START_NED + np.array([across, 0.0, -up])
    core = FlightCore(CoreConfig(plan_deadline=None))
    figures = fly_goto(core, SimVehicle.hovering(VehicleConfig(seed=seed), START_NED), target,
                       duration=12.0, hold=2.0)
    return figures.arrival, figures.first_plan


def benchmark(progress=None, flights: bool = True) -> list[Row]:
    from service.core import CoreConfig

    box = CoreConfig().limits
    rows = []
    for i, (name, across, up) in enumerate(MANEUVERS):
        optimum = solve(_vehicle(TABLE_1), Boundary.rest_to_rest(across, up))
        generator = {mode.value: generator_duration(TABLE_1, mode, across, up) for mode in MODES}
        in_box = solve(_vehicle(box), Boundary.rest_to_rest(across, up)).duration if flights else math.nan
        flight, first = closed_loop(across, up) if flights else (math.nan, math.nan)
        rows.append(Row(name, optimum.duration, optimum.certified, generator, in_box, flight, first))
        if progress is not None:
            progress(i + 1, len(MANEUVERS), rows[-1])
    return rows


def linear_benchmark(direction: str, distances) -> list[tuple[float, float, float]]:
    """Paper I Figs. 9 and 10: (distance, linear controller's settle time, minimum time) [m, s, s]."""
    vehicle = _vehicle(TABLE_1)
    out = []
    for d in distances:
        x, z = (d, 0.0) if direction == "horizontal" else (0.0, d)
        out.append((float(d), settle_time(vehicle, x, z), solve(vehicle, Boundary.rest_to_rest(x, z)).duration))
    return out


def thrust_benchmark(thrusts, distance: float = 5.0) -> list[tuple[float, float, bool]]:
    """Paper I Fig. 8: (maximum thrust [m/s^2], minimum time [s], certified) of a horizontal move."""
    out = []
    for a_max in thrusts:
        m = solve(Vehicle2D(a_min=1.0, a_max=float(a_max), omega_max=10.0), Boundary.rest_to_rest(distance, 0.0))
        out.append((float(a_max), m.duration, m.certified))
    return out
