"""SITL cost: CPU per simulated second of the vehicle (physics, link effects, telemetry), in
OFFBOARD on a setpoint stream and in its own HOLD, and the fast-time rate of core + SITL.
Target (issue 9): at most 30 ms of CPU per simulated second; fast time at least 20x real time."""

from __future__ import annotations

import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from protocol.frames import GRAVITY, ned_to_zup  # noqa: E402
from service.core import FlightCore  # noqa: E402
from service.fasttime import fly  # noqa: E402
from sitl.vehicle import SimVehicle, VehicleConfig  # noqa: E402


def vehicle_cost(offboard: bool, attitude: bool = False, seconds: float = 5.0) -> float:
    """CPU [ms] per simulated second, the endpoint's per-millisecond work without sockets; in
    OFFBOARD on rate setpoints or, with ``attitude``, attitude setpoints (the daemon's default)."""
    vehicle = SimVehicle.hovering(VehicleConfig())
    hover = GRAVITY / vehicle.config.thrust_at_full
    level = np.array([1.0, 0.0, 0.0, 0.0]) if attitude else None
    if offboard:
        vehicle.accept_setpoint(np.zeros(3), hover, level)  # before the first step: no offboard loss
    else:
        vehicle.commander.enter("HOLD", 0.0, vehicle.plant.state.pos)
    vehicle.step(0.01)  # compile and settle
    start = time.process_time()
    for k in range(int(seconds * 1000)):
        if offboard and k % 10 == 0:
            vehicle.accept_setpoint(np.zeros(3), hover, level)
        vehicle.step(0.001)
        vehicle.due_telemetry()
    assert vehicle.commander.offboard == offboard, "measured the wrong mode"
    return (time.process_time() - start) / seconds * 1000


def fast_time_factor(seconds: float = 8.0) -> float:
    core = FlightCore()
    core.set_target(ned_to_zup([10.0, 0.0, -8.0]))
    fly(core, SimVehicle.hovering(VehicleConfig()), 0.2)  # compile
    core = FlightCore()
    core.set_target(ned_to_zup([10.0, 0.0, -8.0]))
    start = time.perf_counter()
    fly(core, SimVehicle.hovering(VehicleConfig()), seconds, 100.0)
    return seconds / (time.perf_counter() - start)


def main() -> None:
    runs = [(vehicle_cost(True), vehicle_cost(True, attitude=True), vehicle_cost(False)) for _ in range(5)]
    rates, attitude, hold = (float(np.median(x)) for x in zip(*runs))
    print(f"SITL CPU per simulated second: OFFBOARD on rates {rates:.1f} ms, on attitudes "
          f"{attitude:.1f} ms, HOLD {hold:.1f} ms (target <= 30 ms: ratio {max(rates, attitude) / 30:.2f})")
    factor = float(np.median([fast_time_factor() for _ in range(3)]))
    print(f"fast time, core at 100 Hz + SITL: {factor:.1f}x real time (target >= 20x: ratio "
          f"{factor / 20:.2f})")


if __name__ == "__main__":
    main()
