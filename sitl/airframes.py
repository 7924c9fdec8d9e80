"""Airframe profiles for the SITL (issue 17): vehicles unlike the default one, to fly the
service against dynamics it was not tuned on.

- ``default``: 0.5 kg, thrust-to-weight 2.04, 20 ms first-order rate loop, 25 ms motors,
  15 + 15 ms link latency (the vehicle the feedback law's defaults were tuned on);
- ``micro``: 30 g, thrust-to-weight 1.95, 72 ms motors. The P rate loop through that motor lag
  is second order and underdamped: w / w_cmd = 1 / (tau_r tau_m s^2 + tau_r s + 1), damping
  0.5 sqrt(tau_r / tau_m) = 0.26 (about 42 % overshoot to a rate step);
- ``heavy``: 1.5 kg, thrust-to-weight 2.5, 40 ms rate loop, 40 ms motors, 25 + 25 ms latency.

A profile replaces the plant's airframe, rate and motor time constants, the link latencies and
``thrust_at_full`` (the mass-normalised thrust at normalised thrust 1, which the daemon must be
given: its ``thrust_at_full`` and ``[limits]`` ``a_max`` / ``a_min``, printed by
``skylap sitl --airframe``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from .ratecontrol import Airframe
from .vehicle import VehicleConfig


@dataclass(frozen=True)
class AirframeProfile:
    airframe: Airframe
    rate_tau: float  #: [s]
    motor_tau: float  #: [s]
    estimate_latency: float  #: [s]
    command_latency: float  #: [s]

    def apply(self, config: VehicleConfig) -> VehicleConfig:
        plant = dataclasses.replace(config.plant, airframe=self.airframe, rate_tau=self.rate_tau,
                                    motor_tau=self.motor_tau)
        return dataclasses.replace(config, plant=plant, estimate_latency=self.estimate_latency,
                                   command_latency=self.command_latency,
                                   thrust_at_full=self.airframe.a_max)

    def thrust_to_weight(self, g: float) -> float:
        return self.airframe.a_max / g

    def planner_thrust(self) -> tuple[float, float]:
        """(a_min, a_max) [m/s^2] to plan with: the margins the default config keeps on the
        default airframe (1.5x its a_min, at least 0.5 m/s^2, and 0.9x its a_max)."""
        return max(1.5 * self.airframe.a_min, 0.5), 0.9 * self.airframe.a_max


PROFILES = {
    "default": AirframeProfile(Airframe(), 0.02, 0.025, 0.015, 0.015),
    "micro": AirframeProfile(Airframe(mass=0.03, arm=0.046, inertia=(1.4e-5, 1.4e-5, 2.2e-5),
                                      rotor_thrust_max=0.1435, rotor_thrust_min=0.004,
                                      torque_coeff=0.006),
                             rate_tau=0.02, motor_tau=0.072, estimate_latency=0.015,
                             command_latency=0.015),
    "heavy": AirframeProfile(Airframe(mass=1.5, arm=0.25, inertia=(0.03, 0.03, 0.05),
                                      rotor_thrust_max=9.2, rotor_thrust_min=0.4, torque_coeff=0.02),
                             rate_tau=0.04, motor_tau=0.04, estimate_latency=0.025,
                             command_latency=0.025),
}


def true_parameters(config: VehicleConfig) -> dict[str, float]:
    """What an identification of this vehicle should find (``service.identify.fit``'s names):
    the loop delay, the rate loop 1 / (tau_r tau_m s^2 + tau_r s + 1) as wn and zeta, the
    thrust at full, the motor lag and the drag."""
    plant = config.plant
    tau_r, tau_m = plant.rate_tau, plant.motor_tau
    return {"delay": config.estimate_latency + config.command_latency,
            "natural_freq": 1 / (tau_r * tau_m) ** 0.5, "damping": 0.5 * (tau_r / tau_m) ** 0.5,
            "thrust_at_full": config.thrust_at_full, "motor_tau": tau_m,
            "rotor_drag": plant.rotor_drag, "body_drag": plant.body_drag / plant.airframe.mass}
