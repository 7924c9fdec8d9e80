"""The identification flight: a short, safe excitation from a hover, and its recording.

:class:`Excitation` is a :class:`service.fasttime.Controller`, so the same flight runs in fast
time and in the daemon (``Service.set_controller``). A :class:`service.core.FlightCore` holds the
start point between experiments; each experiment is a short open-loop sequence of body rates and
thrust about the hover thrust that core found:

- ``RATE_DOUBLET`` on roll or pitch: +A for d, -A for 2d, +A for d. It excites the rate loop and
  ends level (the angle integrates to zero).
- ``THRUST_DOUBLET``: hover thrust +D for w, then -D for w. It excites the thrust path and ends at
  about the vertical speed it started with.
- ``TILT_COAST`` along north or west: tilt by ``tilt`` at rate A, hold it (thrust raised to keep
  the altitude), level again, and coast at hover thrust: the speed it built decays by drag.

Between experiments the core flies back to the start (``RECOVER``); the core's own commands there
are recorded too (they are inputs to the same rate loop). The core's limit-cycle guard is held
off until the flight is done: the experiments shake the hold on purpose. The rounds alternate sign and axis, so
the vehicle does not wander. Safety: an experiment is cut short when the vehicle is further than
``box`` from the start; beyond twice that the flight commands the failsafe, and the daemon hands
back. Commands are the body rates and thrust of :class:`service.core.RateThrustCommand`, flown as
*rate* setpoints (an attitude setpoint would put the autopilot's attitude loop between the
command and the rate loop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from ..core import CoreMode, Estimate, Failsafe, FailsafeReason, FlightCore, Output, RateThrustCommand


class Phase(StrEnum):
    SETTLE = "settle"  #: hover at the start to find the hover thrust
    RATE_DOUBLET = "rate doublet"
    THRUST_DOUBLET = "thrust doublet"
    TILT_COAST = "tilt and coast"
    RECOVER = "recover"  #: the core flies back to the start
    DONE = "done"


@dataclass(frozen=True)
class ExcitationSettings:
    settle: float = 3.0  #: [s] hover before the first experiment
    rounds: int = 4
    rate_amplitude: float = 2.0  #: A [rad/s]
    doublet_width: float = 0.08  #: d [s]
    thrust_step: float = 2.0  #: D [m/s^2]
    thrust_width: float = 0.3  #: w [s]
    #: [rad] (25 deg), held ``tilt_hold`` [s]: a coast from about 2.4 m/s that tells the linear
    #: from the quadratic drag. From 15 deg and 1.6 m/s the linear drag was off by up to 22 %;
    #: 30 deg and 0.4 s coasted 0.8 m beyond the box
    tilt: float = 0.44
    tilt_hold: float = 0.25
    coast: float = 0.8  #: [s]
    recover: float = 1.2  #: [s] after each experiment (twice that after a tilt)
    box: float = 2.5  #: [m] an experiment stops further than this from the start

    def __post_init__(self) -> None:
        for name in ("settle", "rate_amplitude", "doublet_width", "thrust_step", "thrust_width",
                     "tilt", "tilt_hold", "coast", "recover", "box"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"identify {name} must be a finite number > 0, got {value}")
        if self.rounds < 1:
            raise ValueError(f"identify rounds must be >= 1, got {self.rounds}")

    def duration(self) -> float:
        """The flight's length without cut-short experiments [s]."""
        s = self
        one = (2 * 4 * s.doublet_width + 2 * s.thrust_width + 2 * s.tilt / s.rate_amplitude
               + s.tilt_hold + s.coast + 5 * s.recover)
        return s.settle + s.rounds * one


@dataclass(frozen=True)
class Experiment:
    phase: Phase
    axis: int  #: body axis of a rate doublet (0 roll, 1 pitch); world axis of a tilt (0 N, 1 W)
    sign: float

    def command(self, s: ExcitationSettings, tau: float, hover: float,
                attitude: np.ndarray) -> RateThrustCommand | None:
        """The command ``tau`` seconds into the experiment (``attitude`` body FLU -> world
        z-up), or None once it is over."""
        rates = np.zeros(3)
        if self.phase is Phase.RATE_DOUBLET:
            d = s.doublet_width
            if tau >= 4 * d:
                return None
            rates[self.axis] = self.sign * s.rate_amplitude * (1.0 if tau < d or tau >= 3 * d else -1.0)
            return RateThrustCommand(rates, hover)
        if self.phase is Phase.THRUST_DOUBLET:
            if tau >= 2 * s.thrust_width:
                return None
            step = s.thrust_step if tau < s.thrust_width else -s.thrust_step
            return RateThrustCommand(rates, hover + self.sign * step)
        turn = s.tilt / s.rate_amplitude
        # Tilting the thrust towards world +x (north) is a rotation about world +y; towards +y
        # (west), about world -x; in body rates, R^T times that axis.
        world_axis = np.array([0.0, 1.0, 0.0]) if self.axis == 0 else np.array([-1.0, 0.0, 0.0])
        direction = self.sign * (attitude.T @ world_axis)
        if tau < turn:
            return RateThrustCommand(direction * s.rate_amplitude, hover / math.cos(s.tilt * tau / turn))
        if tau < turn + s.tilt_hold:
            return RateThrustCommand(rates, hover / math.cos(s.tilt))
        if tau < 2 * turn + s.tilt_hold:
            return RateThrustCommand(-direction * s.rate_amplitude,
                                     hover / math.cos(s.tilt * (2 * turn + s.tilt_hold - tau) / turn))
        if tau < 2 * turn + s.tilt_hold + s.coast:
            return RateThrustCommand(rates, hover)
        return None


def schedule(s: ExcitationSettings) -> list[Experiment]:
    """The experiments in order; round k has sign (-1)^k and tilts along axis k mod 2."""
    out = []
    for k in range(s.rounds):
        sign = -1.0 if k % 2 else 1.0
        out += [Experiment(Phase.RATE_DOUBLET, 0, sign), Experiment(Phase.RATE_DOUBLET, 1, sign),
                Experiment(Phase.THRUST_DOUBLET, 0, sign), Experiment(Phase.TILT_COAST, k % 2, sign)]
    return out


@dataclass
class Recording:
    """What the flight sent and measured, on the receive-time axis of the estimates.

    ``commands``: (send time, wx, wy, wz FLU [rad/s], thrust [m/s^2] as the service meant it);
    ``u`` that thrust normalised as sent (by the service's ``thrust_at_full``).
    ``samples``: (receive time, position z-up [3], velocity z-up [3], thrust axis z-up [3],
    body rates FLU [3]), one row per new estimate.
    """

    thrust_at_full: float  #: the service's belief, by which ``u`` was normalised
    command_rows: list[tuple] = field(default_factory=list)
    sample_rows: list[tuple] = field(default_factory=list)
    phases: list[tuple[float, str]] = field(default_factory=list)  #: (start time, phase)

    @property
    def commands(self) -> np.ndarray:
        return np.array(self.command_rows, dtype=float).reshape(-1, 5)

    @property
    def samples(self) -> np.ndarray:
        return np.array(self.sample_rows, dtype=float).reshape(-1, 13)

    @property
    def u(self) -> np.ndarray:
        return np.clip(self.commands[:, 4] / self.thrust_at_full, 0.0, 1.0)

    def add_sample(self, est: Estimate) -> None:
        """A new estimate (one with body rates); repeats of the last one are skipped."""
        if self.sample_rows and est.time <= self.sample_rows[-1][0]:
            return
        self.sample_rows.append((est.time, *est.pos, *est.vel, *est.attitude[:, 2], *est.rates))


class Excitation:
    """The identification flight (module docstring). ``done`` once the schedule is flown;
    ``aborted`` says why it stopped early, if it did."""

    def __init__(self, core: FlightCore, thrust_at_full: float,
                 settings: ExcitationSettings | None = None):
        self.core, self.settings = core, settings or ExcitationSettings()
        self.recording = Recording(thrust_at_full)
        self._todo = schedule(self.settings)
        self._phase, self._experiment = Phase.SETTLE, None
        self._phase_start: float | None = None
        self._start: np.ndarray | None = None
        self._hover_thrust: list[float] = []  #: the core's thrust over the settle's last second
        self.hover = math.nan  #: [m/s^2] the thrust experiments are flown about
        self._tilted = False  #: the last experiment was a tilt (a longer recovery follows)
        self.done = False
        self.aborted: str | None = None

    @property
    def phase(self) -> Phase:
        return self._phase

    def _enter(self, phase: Phase, t: float, experiment: Experiment | None = None) -> None:
        self._phase, self._experiment, self._phase_start = phase, experiment, t
        self.recording.phases.append((t, phase.value))

    def step(self, estimate: Estimate | None, t: float) -> Output:
        s = self.settings
        if self._phase_start is None:
            self._enter(Phase.SETTLE, t)
        if estimate is not None and estimate.finite:
            if self._start is None:
                self._start = estimate.pos.copy()
                self.core.set_target(self._start)
            if estimate.rates is None and not self.done:
                self.aborted = ("the autopilot sends no body rates (ATTITUDE_QUATERNION or ODOMETRY "
                                "rollspeed/pitchspeed/yawspeed): the rate loop cannot be identified")
                self.done = True
            if not self.done:
                self.recording.add_sample(estimate)
            off = float(np.linalg.norm(estimate.pos - self._start))
            if off > 2 * s.box:
                self.aborted = f"{off:.1f} m from the start, beyond twice the {s.box} m box"
                self.done = True
                return self._record(t, self.core.failsafe_output(Failsafe(FailsafeReason.OUT_OF_BOX,
                                                                          self.aborted)))
            if self._experiment is not None and off > s.box:
                self._tilted = self._experiment.phase is Phase.TILT_COAST
                self._enter(Phase.RECOVER, t)
        out = self._open_loop(estimate, t)
        if not self.done:
            self.core.guard.restart()  # the experiments, not a limit cycle, are shaking the hold
        if out is None:
            out = self.core.step(estimate, t)
            if self._phase is Phase.SETTLE and t - self._phase_start > s.settle - 1.0:
                self._hover_thrust.append(out.command.thrust)
        return self._record(t, out)

    def _open_loop(self, estimate: Estimate | None, t: float) -> Output | None:
        """This tick's experiment command (and the core told of it), or None: the core flies."""
        s, tau = self.settings, t - self._phase_start
        if self._phase is Phase.SETTLE and tau >= s.settle:
            self.hover = float(np.mean(self._hover_thrust)) if self._hover_thrust else self.core.config.limits.g
            self._next(t)
        elif self._phase is Phase.RECOVER and tau >= s.recover * (2 if self._tilted else 1):
            self._next(t)
        if self._experiment is None or estimate is None or not estimate.finite:
            return None
        cmd = self._experiment.command(s, t - self._phase_start, self.hover, estimate.attitude)
        if cmd is None:
            self._tilted = self._experiment.phase is Phase.TILT_COAST
            self._enter(Phase.RECOVER, t)
            return None
        self.core.remember(t, cmd)
        return Output(cmd, CoreMode.TRACK)

    def _next(self, t: float) -> None:
        if not self._todo:
            self._enter(Phase.DONE, t)
            self.done = True
            return
        experiment = self._todo.pop(0)
        self._tilted = False
        self._enter(experiment.phase, t, experiment)

    def _record(self, t: float, out: Output) -> Output:
        cmd = out.command
        self.recording.command_rows.append((t, *cmd.rates, cmd.thrust))
        return out


def fly_in_fast_time(core: FlightCore, vehicle, thrust_at_full: float,
                     settings: ExcitationSettings | None = None) -> Excitation:
    """The flight against a :class:`sitl.vehicle.SimVehicle` in fast time (rate setpoints,
    thrust normalised by the service's belief ``thrust_at_full``)."""
    from ..control.setpoint import SetpointKind, SetpointSettings
    from ..fasttime import fly

    excitation = Excitation(core, thrust_at_full, settings)
    fly(excitation, vehicle, excitation.settings.duration() + 30.0,
        setpoint=SetpointSettings(SetpointKind.RATES), thrust_at_full=thrust_at_full,
        on_tick=lambda t, out: excitation.done)
    return excitation
