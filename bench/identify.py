"""Issue 17's acceptance figures: ``skylap identify`` in fast time on each SITL airframe profile,
four seeds each; the identified parameters against the profile's true ones, then a goto from
hover (3 m north and 1 m up; 4 m up; 2 m down) flown with the identified settings and with the
defaults.

    python bench/identify.py [--seeds 4] [--profiles default,micro,heavy]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import time

import numpy as np

from service.control.setpoint import SetpointSettings
from service.core import CoreConfig, FlightCore
from service.fasttime import fly_goto
from service.identify.excitation import fly_in_fast_time
from service.identify.fit import identify
from service.identify.margins import Settings, derive, margins
from service.planning.decoupling import VehicleLimits
from sitl.airframes import PROFILES, true_parameters
from sitl.vehicle import SimVehicle, VehicleConfig

TARGET_NED = (3.0, 0.0, -6.0)
#: from a hover 5 m up: issue 17's goto, and the vertical moves that brake at low thrust
MOVES = {"3 m N 1 m up": TARGET_NED, "4 m up": (0.0, 0.0, -9.0), "2 m down": (0.0, 0.0, -3.0)}
KEYS = ("delay", "natural_freq", "damping", "thrust_at_full", "motor_tau", "rotor_drag", "body_drag")


def vehicle_config(profile: str, seed: int) -> VehicleConfig:
    base = VehicleConfig(seed=seed, rate_noise=0.02, plant=dataclasses.replace(VehicleConfig().plant, seed=seed))
    return PROFILES[profile].apply(base)


def core_config(profile: str, derived: Settings | None = None, **settings) -> CoreConfig:
    """The planner limits with the default margins for ``profile``; ``derived``'s tables on top."""
    a_min, a_max = PROFILES[profile].planner_thrust()
    limits = VehicleLimits(a_min=a_min, a_max=a_max, omega_xy_max=8.0, omega_z_max=3.0)
    if derived is not None:
        tables = derived.tables()
        limits, settings = dataclasses.replace(limits, **tables["limits"]), {**tables["core"], **settings}
    return CoreConfig(limits=limits, plan_deadline=None, **settings)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--profiles", default=",".join(PROFILES))
    args = parser.parse_args()
    logging.disable(logging.WARNING)
    gain = SetpointSettings().gains[0]
    print("identified / true - 1 [%], per seed; then goto 3 m N 1 m up from hover: arrival / first plan, "
          "last 3 s RMS speed [m/s], max error [m], RMS rates [rad/s]; the horizon the guard left")
    for profile in args.profiles.split(","):
        for seed in range(args.seeds):
            vc = vehicle_config(profile, seed)
            started = time.perf_counter()
            flight = fly_in_fast_time(FlightCore(core_config(profile)), SimVehicle.hovering(vc, (0, 0, -5)),
                                      vc.thrust_at_full)
            ident = identify(flight.recording)
            seconds = time.perf_counter() - started
            true = true_parameters(vc)
            errors = " ".join(f"{k} {100 * (getattr(ident, k).value / true[k] - 1):+5.1f}" for k in KEYS)
            drag = [(ident.rotor_drag.value * v + ident.body_drag.value * v * v)
                    / (true["rotor_drag"] * v + true["body_drag"] * v * v) - 1 for v in (1.0, 2.0)]
            errors += f" drag at 1 and 2 m/s {100 * drag[0]:+5.1f} {100 * drag[1]:+5.1f}"
            settings = derive(ident, gain, core_config(profile).limits.omega_xy_max)
            flights = {}
            for name, cfg in (("identified", core_config(profile, settings)),
                              ("default", core_config(profile))):
                for move, target in MOVES.items():
                    core = FlightCore(cfg)
                    figures = fly_goto(core, SimVehicle.hovering(vc, (0, 0, -5)), target,
                                       thrust_at_full=settings.thrust_at_full if name == "identified" else None)
                    flights[name, move] = (figures, core.guard.horizon)
            default_margin = margins(ident.rate_loop, CoreConfig().latency, CoreConfig().rate_lag,
                                     CoreConfig().horizon, gain)
            print(f"{profile:8s} seed {seed}: {errors} ({seconds:.1f} s)")
            print(f"    settings latency {settings.latency * 1000:.1f} ms, rate_lag {settings.rate_lag * 1000:.1f}, "
                  f"thrust_lag {settings.thrust_lag * 1000:.1f}, horizon {settings.horizon * 1000:.0f}, "
                  f"drag {settings.rotor_drag:.3f} 1/s, {settings.body_drag:.3f} 1/m, "
                  f"omega_xy_max {settings.omega_xy_max:.1f}; "
                  f"GM identified {settings.margins.gain_db:.1f} dB, default {default_margin.gain_db:.1f} dB")
            for (name, move), (f, horizon) in flights.items():
                arrival = f"{f.arrival_ratio:.2f}" if math.isfinite(f.arrival) else "never"
                print(f"    {name:10s} {move:12s} arrival {arrival}  speed {f.rms_speed:.3f}  error {f.max_error:.3f}  "
                      f"rates {f.rms_rates:.2f}  horizon at the end {horizon * 1000:.0f} ms")


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
