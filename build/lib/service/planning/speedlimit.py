"""A speed limit for the replanning law, which Paper II's per-axis plans do not have.

The planner has no velocity constraint: a rest-to-rest plan over D metres peaks near
sqrt(a D), 24.8 m/s for a 400 m target. The law instead plans, every tick, to a *look-ahead
point* no further from the vehicle than the distance it needs to stop from the speed limit, and
the replanning does the rest: below that speed the plan accelerates, at it the plan must brake,
so the speed settles at the limit and the vehicle arrives at the target with the plan's own
final approach once the target is nearer than that distance.

Per direction of travel: the limit is shared between the horizontal and vertical parts of the
direction u to the target (v_h = v_max |u_h|, v_z = v_max |u_z|, so |v| <= v_max), and each
part's look-ahead is the stopping distance of this generator from that speed, measured once on
the generator itself (:meth:`StoppingDistances.measure`): a plan from speed v back to the point
where it started overshoots by exactly the distance it needs to stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .generator import Generator, InitialState
from .plan import sample_world

GRID = 12  #: speeds at which the stopping distance is measured, 0 to the limit


@dataclass(frozen=True)
class StoppingDistances:
    """Stopping distances [m] of the generator's plans at ``speeds`` [m/s], moving horizontally,
    up and down."""

    max_speed: float
    speeds: np.ndarray
    horizontal: np.ndarray
    up: np.ndarray
    down: np.ndarray

    @classmethod
    def measure(cls, generator: Generator, max_speed: float) -> "StoppingDistances":
        if not (math.isfinite(max_speed) and max_speed > 0):
            raise ValueError(f"max_speed must be a finite number > 0, got {max_speed}")
        speeds = np.linspace(0.0, max_speed, GRID)
        tables = []
        for direction in ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0)):
            e = np.array(direction)
            distances = [0.0]
            for v in speeds[1:]:
                plan = generator.plan(InitialState(np.zeros(3), v * e, np.zeros(3)), np.zeros(3))
                t = np.linspace(0.0, plan.duration, 400)
                positions = sample_world(*plan.pieces, plan.frame_yaw, plan.target, t)[0]
                distances.append(float(np.max(positions @ e)))
            tables.append(np.maximum.accumulate(distances))
        return cls(max_speed, speeds, *tables)

    def look_ahead_point(self, pos: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The point to plan to this tick (z-up world): ``target`` itself once it is near."""
        d = target - pos
        dist = float(np.linalg.norm(d))
        if dist == 0.0:
            return target
        h = d[:2]
        h_len = float(np.linalg.norm(h))
        reach_h = np.interp(self.max_speed * h_len / dist, self.speeds, self.horizontal)
        reach_z = np.interp(self.max_speed * abs(d[2]) / dist, self.speeds,
                            self.up if d[2] > 0 else self.down)
        step = np.empty(3)
        step[:2] = h * min(1.0, reach_h / h_len) if h_len > 0 else 0.0
        step[2] = math.copysign(min(abs(d[2]), reach_z), d[2])
        return pos + step
