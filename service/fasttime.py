"""Fast-time harness: the SITL vehicle and a :class:`Controller`, no sockets.

The vehicle is the same :class:`sitl.vehicle.SimVehicle` the UDP endpoint runs, with its link
effects (estimate latency and noise, command latency, packet loss), stepped in 1 ms steps; the
controller (:class:`service.core.FlightCore` or :class:`service.laps.LapRunner`) ticks at
``rate_hz`` on the simulation clock and receives estimates at the vehicle's telemetry rate,
exactly as in the daemon, only many times faster than real time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from protocol.frames import flu_to_frd, ned_to_zup
from sitl.vehicle import SimVehicle

from .control.setpoint import SetpointSettings
from .core import Estimate, Output


class Controller(Protocol):
    """What the daemon's loop and this harness step: one command per tick, pure."""

    def step(self, estimate: Estimate | None, t: float) -> Output: ...


@runtime_checkable
class SightingConsumer(Protocol):
    """A controller that also takes ball sightings (:class:`service.interception.InterceptRunner`)."""

    def sighting(self, received: float, vehicle_time: float, throw: int, pos_ned: np.ndarray) -> None: ...


@runtime_checkable
class PendulumConsumer(Protocol):
    """A controller that takes the pendulum's sightings (:class:`service.pendulum.PendulumRunner`)."""

    def pendulum(self, received: float, vehicle_time: float, offset_ned: np.ndarray) -> None: ...


@dataclass
class TickLog:
    """Per-tick samples: time, true NED position/velocity, command (FLU rates, m/s^2), mode."""

    t: list[float] = field(default_factory=list)
    pos_ned: list[np.ndarray] = field(default_factory=list)
    vel_ned: list[np.ndarray] = field(default_factory=list)
    rates: list[np.ndarray] = field(default_factory=list)
    thrust: list[float] = field(default_factory=list)
    mode: list[str] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {"t": np.array(self.t), "pos_ned": np.array(self.pos_ned),
                "vel_ned": np.array(self.vel_ned), "rates": np.array(self.rates),
                "thrust": np.array(self.thrust), "mode": np.array(self.mode)}


def fly(controller: Controller, vehicle: SimVehicle, duration: float, rate_hz: float = 100.0,
        log: TickLog | None = None,
        on_tick: Callable[[float, Output], bool] | None = None,
        setpoint: SetpointSettings = SetpointSettings(),
        thrust_at_full: float | None = None,
        on_sighting: Callable[[float, float, int, np.ndarray], None] | None = None,
        on_pendulum: Callable[[float, float, np.ndarray], None] | None = None) -> TickLog:
    """Run ``duration`` seconds of simulated flight, sending commands as ``setpoint`` says and
    thrust normalised by ``thrust_at_full`` (the service's belief; None: the vehicle's true
    value); ``on_tick(t, output)`` returning True stops. ``on_sighting(received, taken, throw,
    pos_ned)`` receives the ball's sightings when the vehicle sends them (``estimate_latency``
    after they are taken), as the daemon would; ``on_pendulum(received, taken, offset_ned)``
    the pendulum's."""
    log = log if log is not None else TickLog()
    cfg = vehicle.config
    thrust_at_full = thrust_at_full or cfg.thrust_at_full
    dt = vehicle.plant.config.dt
    tick_every = max(1, round(1.0 / (rate_hz * dt)))
    estimate_every = max(1, round(1.0 / (cfg.telemetry_hz * dt)))
    estimate: Estimate | None = None
    steps = int(round(duration / dt))
    every_step = on_sighting is not None or on_pendulum is not None  # sightings come due at any step
    k = 0
    while k < steps:
        now = vehicle.sim_time
        if on_sighting is not None:
            for sighting in vehicle.due_sightings():
                on_sighting(now, *sighting)
        if on_pendulum is not None:
            for sighting in vehicle.due_pendulum():
                on_pendulum(now, *sighting)
        if k % estimate_every == 0:
            est = vehicle.estimate()
            estimate = Estimate.from_ned(now, est.pos, est.vel, est.quat, est.rates)
        if k % tick_every == 0:
            out = controller.step(estimate, now)
            cmd = out.command
            vehicle.accept_setpoint(flu_to_frd(cmd.rates),
                                    float(np.clip(cmd.thrust / thrust_at_full, 0.0, 1.0)),
                                    setpoint.attitude(out.attitude, cmd.rates))
            s = vehicle.plant.state
            log.t.append(now)
            log.pos_ned.append(s.pos.copy())
            log.vel_ned.append(s.vel.copy())
            log.rates.append(cmd.rates.copy())
            log.thrust.append(cmd.thrust)
            log.mode.append(out.mode.value)
            if on_tick is not None and on_tick(now, out):
                break
        # Up to the next estimate or tick: the vehicle integrates what it can in one call.
        step = 1 if every_step else min(estimate_every - k % estimate_every, tick_every - k % tick_every,
                                        steps - k)
        vehicle.advance(step)
        k += step
    return log


@dataclass(frozen=True)
class GotoFigures:
    """A goto's figures, on the true state: arrival (within 0.1 m and 0.1 m/s) against the
    first plan's duration, and the hold over the last ``hold`` seconds."""

    first_plan: float  #: [s]
    arrival: float  #: [s] from the first tick; nan if it never arrived
    rms_speed: float  #: [m/s]
    max_error: float  #: [m]
    rms_rates: float  #: [rad/s] commanded

    @property
    def arrival_ratio(self) -> float:
        return self.arrival / self.first_plan


def fly_goto(core, vehicle: SimVehicle, target_ned, duration: float = 8.0, hold: float = 3.0,
             **fly_options) -> GotoFigures:
    """Fly ``core`` (a :class:`service.core.FlightCore`) to ``target_ned`` for ``duration``."""
    target_ned = np.asarray(target_ned, dtype=float)
    core.set_target(ned_to_zup(target_ned))
    first: list[float] = []

    def note(t: float, out: Output) -> bool:
        if out.plan is not None and not first:
            first.append(out.plan.duration)
        return False

    log = fly(core, vehicle, duration, on_tick=note, **fly_options).arrays()
    t = log["t"] - log["t"][0]
    error = np.linalg.norm(log["pos_ned"] - target_ned, axis=1)
    speed = np.linalg.norm(log["vel_ned"], axis=1)
    arrived = np.flatnonzero((error < 0.1) & (speed < 0.1))
    late = t > t[-1] - hold
    return GotoFigures(first[0] if first else float("nan"),
                       float(t[arrived[0]]) if len(arrived) else float("nan"),
                       float(np.sqrt(np.mean(speed[late] ** 2))), float(error[late].max()),
                       float(np.sqrt(np.mean(np.linalg.norm(log["rates"][late], axis=1) ** 2))))
