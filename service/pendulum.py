"""The flying inverted pendulum (issue 14; thesis Paper VI Sec. 6, Paper V Sec. 4), as a
:class:`service.fasttime.Controller` like the replanning core.

* WAITING: the core holds the vehicle at its target; the pendulum's sightings
  (:meth:`PendulumRunner.pendulum`) are watched until it has stood within ``engage_offset`` of
  upright for ``engage_after`` seconds (Sec. 6: "small for 0.5 s").
* BALANCING: the standstill LQR (:mod:`service.control.pendulum`) about the hold point, on the
  observer's latency-compensated state.
* CIRCLING (with a radius): after ``circle_after`` seconds of balancing, the circle's LQR in the
  frame rotating about the hold point (Sec. 6.3), optionally with Paper V's learnt input
  (:class:`CircleLearning`).
* FALLEN: the pendulum fell (tilt beyond ``fallen_tilt_deg``, or no sighting for ``lost_after``
  seconds), or the vehicle strayed ``max_error`` from where the nominal motion has it: the core
  takes over and holds where the vehicle is, and the event is logged. The vehicle never chases a
  falling pendulum.

A missing, non-finite or stale estimate gets the core's failsafe in any phase.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from protocol.frames import ned_to_zup

from .control.pendulum import (INPUTS, MU, NU, P, PENDULUM_MEASURED, Q, THRUST, U, V, VEHICLE_MEASURED, W, YAW,
                               Design, Nominal, Observer, ObserverNoise, Weights, attitude, body_rates, euler_zyx,
                               measured_state, rot_z)
from .core import CoreMode, Estimate, FlightCore, Output, RateThrustCommand

log = logging.getLogger("skylap.pendulum")

SIGHTING_TOLERANCE = 0.1  #: a sighting's length may differ from the pendulum's by this fraction


class Phase(StrEnum):
    WAITING = "waiting"
    BALANCING = "balancing"
    CIRCLING = "circling"
    FALLEN = "fallen"


@dataclass(frozen=True)
class PendulumSettings:
    length: float = 0.565  #: L [m], base to the pendulum's centre of mass
    #: [m] of the pendulum's base above the vehicle's centre of mass (the SITL's mount, 5 cm)
    base_offset: float = 0.05
    radius: float = 0.0  #: [m] of the circle flown after ``circle_after``; 0: balance at standstill
    circle_after: float = 2.0  #: [s] of balancing before the circle (Paper VI Fig. 5: 2 s)
    #: [s] over which the radius grows from 0 to ``radius`` (0: at once, as Paper VI switched)
    spiral: float = 3.0
    spiral_step: float = 0.02  #: [m] of radius between the spiral's designs
    engage_offset: float = 0.03  #: [m] of the centre of mass from upright ...
    engage_after: float = 0.5  #: [s] ... for this long engages the balancing
    fallen_tilt_deg: float = 45.0  #: a sighting tilted more than this: fallen
    lost_after: float = 0.15  #: [s] without a sighting while balancing: fallen
    max_error: float = 1.0  #: [m] from the nominal motion: the balancing gives up
    estimate_age: float = 0.015  #: [s] from a measurement to its arrival (estimates and sightings)
    command_delay: float = 0.015  #: [s] from sending a command to its arrival
    #: [s] of the vehicle's response to a command (rate loop, motors), added to the latency in
    #: the observer's compensation
    response_lag: float = 0.02
    rate_hz: float = 100.0  #: of the controller's ticks (the observer's period)
    weights: Weights = Weights()
    observer: ObserverNoise = ObserverNoise()
    integral: bool = True  #: integral states of the position error (Sec. 7's fix)

    def __post_init__(self) -> None:
        self.nominal(self.radius)  # a clear error for a circle the pendulum cannot fly
        values = (self.circle_after, self.spiral, self.spiral_step, self.engage_offset, self.engage_after,
                  self.fallen_tilt_deg, self.lost_after, self.max_error, self.estimate_age, self.command_delay,
                  self.response_lag, self.rate_hz)
        if not all(math.isfinite(v) for v in values) or min(values) < 0 or min(
                self.spiral_step, self.engage_offset, self.lost_after, self.max_error, self.rate_hz) <= 0:
            raise ValueError(f"pendulum settings must be finite and >= 0 (offsets, timeouts, rate > 0): {self}")
        if not 0 < self.fallen_tilt_deg < 90:
            raise ValueError(f"fallen_tilt_deg must be in (0, 90), got {self.fallen_tilt_deg}")

    def nominal(self, radius: float) -> Nominal:
        return Nominal(self.length, radius, base_offset=self.base_offset)

    def radii(self) -> list[float]:
        """The radii designed for: standstill, the spiral's steps, the circle."""
        steps = math.ceil(self.radius / self.spiral_step) if self.spiral > 0 else 1
        return [0.0] + [self.radius * (i + 1) / steps for i in range(steps if self.radius > 0 else 0)]

    @property
    def delay_steps(self) -> int:
        return round((self.estimate_age + self.command_delay + self.response_lag) * self.rate_hz)


@dataclass
class PendulumRecord:
    """Per tick while balancing (the rotating frame's errors, what was sent), and the events."""

    t: list[float] = field(default_factory=list)
    phase: list[str] = field(default_factory=list)
    error: list[np.ndarray] = field(default_factory=list)  #: (u~, v~, w~) measured [m]
    pendulum: list[np.ndarray] = field(default_factory=list)  #: (p~, q~) measured [m]
    inputs: list[np.ndarray] = field(default_factory=list)  #: (a, mu', nu', alpha') sent
    learnt: list[np.ndarray] = field(default_factory=list)  #: the learnt part of the inputs
    angle: list[float] = field(default_factory=list)  #: C's angle at the measurement [rad]
    started_at: float = math.nan  #: the first tick
    engaged_at: float = math.nan
    circling_at: float = math.nan
    fell_at: float = math.nan
    fell_why: str = ""

    def arrays(self) -> dict[str, np.ndarray]:
        return {"t": np.array(self.t), "phase": np.array(self.phase), "error": np.array(self.error).reshape(-1, 3),
                "pendulum": np.array(self.pendulum).reshape(-1, 2), "inputs": np.array(self.inputs).reshape(-1, 4),
                "learnt": np.array(self.learnt).reshape(-1, 4), "angle": np.array(self.angle)}


class PendulumRunner:
    """Holds, engages the balancing when the pendulum stands still, circles (module docstring)."""

    def __init__(self, core: FlightCore, settings: PendulumSettings | None = None, learning=None):
        """``learning``: a :class:`service.learning.circle.CircleLearning` adding its input on the circle."""
        self.core, self.settings, self.learning = core, settings or PendulumSettings(), learning
        self.phase = Phase.WAITING
        self.record = PendulumRecord()
        self._sighting: tuple[float, np.ndarray] | None = None  #: (received, offset x, y z-up), latest
        self._sighting_used = -math.inf
        self.rejected_sightings = 0
        self._still_since: float | None = None
        self._estimate_used = -math.inf
        self.centre = np.zeros(3)  #: of the circle (the hold point), z-up
        self._yaw = 0.0
        s = self.settings
        #: every equilibrium's controller, made now: a design takes milliseconds, a tick has few
        self.designs = [Design.of(s.nominal(radius), 1.0 / s.rate_hz, s.weights, s.integral) for radius in s.radii()]
        self._design = 0  #: the index of the one in use
        self._observer = Observer(self.designs[0], 1.0 / s.rate_hz, s.delay_steps, s.observer)
        self._integral = np.zeros(3)
        self.frame_start = 0.0  #: C's angle is Omega (t - this)

    # -- inputs ---------------------------------------------------------------------------------

    def pendulum(self, received: float, taken: float, offset_ned: np.ndarray) -> None:
        """A sighting of the pendulum's centre of mass relative to its base (NED), received at
        ``received`` (controller clock), taken at ``taken`` (the vehicle's clock)."""
        offset = np.asarray(offset_ned, dtype=float)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)) \
                or abs(np.linalg.norm(offset) - self.settings.length) > SIGHTING_TOLERANCE * self.settings.length:
            self.rejected_sightings += 1
            if self.rejected_sightings in (1, 10, 100, 1000):
                log.warning("pendulum sighting ignored (%d so far): not 3 finite numbers %.2f m long "
                            "(the pendulum's length +-%.0f %%)", self.rejected_sightings, self.settings.length,
                            100 * SIGHTING_TOLERANCE)
            return
        self._sighting = (received, ned_to_zup(offset)[:2])

    @property
    def nominal(self) -> Nominal:
        return self.designs[self._design].nominal

    # -- the law --------------------------------------------------------------------------------

    def step(self, estimate: Estimate | None, t: float) -> Output:
        cfg = self.core.config
        if math.isnan(self.record.started_at):
            self.record.started_at = t
        if estimate is None or not estimate.finite or t - estimate.time > cfg.stale_after \
                or self.phase in (Phase.WAITING, Phase.FALLEN):
            if self.phase is Phase.WAITING and estimate is not None and estimate.finite:
                self._watch(estimate, t)
            return self.core.step(estimate, t)
        return self._balance(estimate, t)

    def _watch(self, estimate: Estimate, t: float) -> None:
        s = self.settings
        if self._sighting is None or t - self._sighting[0] > s.lost_after \
                or np.linalg.norm(self._sighting[1]) > s.engage_offset:
            self._still_since = None
            return
        if self._still_since is None:
            self._still_since = t
        elif t - self._still_since >= s.engage_after:
            self._engage(estimate, t)

    def _engage(self, estimate: Estimate, t: float) -> None:
        s = self.settings
        self.centre = self.core.target.copy() if self.core.target is not None else estimate.pos.copy()
        self._yaw = euler_zyx(estimate.attitude)[0]  # the yaw measured_state reports
        self._observer.reset(self._deviation(self._measure(estimate, self._sighting[1])))
        self.phase, self.record.engaged_at = Phase.BALANCING, t
        log.info("pendulum still for %.1f s: balancing engaged", s.engage_after)

    def _measure(self, estimate: Estimate, offset: np.ndarray) -> np.ndarray:
        taken = estimate.time - self.settings.estimate_age
        nominal = self.nominal
        return measured_state(estimate.pos, estimate.vel, estimate.attitude, offset, self.centre,
                              nominal.rate * (taken - self.frame_start), nominal.rate, nominal.base_offset)

    def _deviation(self, x: np.ndarray) -> np.ndarray:
        d = x - self.nominal.state(self._yaw)
        d[YAW] = math.remainder(d[YAW], 2 * math.pi)
        return d

    def _balance(self, estimate: Estimate, t: float) -> Output:
        s, observer = self.settings, self._observer
        if self._sighting is None or t - self._sighting[0] > s.lost_after:
            return self._hold_here(estimate, t, f"no pendulum sighting for {s.lost_after:g} s")
        received, offset = self._sighting
        if math.degrees(math.asin(min(1.0, np.linalg.norm(offset) / s.length))) > s.fallen_tilt_deg:
            return self._hold_here(estimate, t, f"pendulum tilted beyond {s.fallen_tilt_deg:g} deg")
        self._follow_spiral(t)
        nominal, gain = self.nominal, self.designs[self._design].gain
        deviation = self._deviation(self._measure(estimate, offset))
        new_estimate = estimate.time > self._estimate_used
        observer.update(deviation[VEHICLE_MEASURED] if new_estimate else None,
                        deviation[PENDULUM_MEASURED] if received > self._sighting_used else None)
        self._estimate_used, self._sighting_used = estimate.time, received
        predicted = observer.predicted()
        if np.linalg.norm(predicted[[U, V, W]]) > s.max_error:
            return self._hold_here(estimate, t, f"vehicle {np.linalg.norm(predicted[[U, V, W]]):.2f} m "
                                                f"from the nominal motion")
        if s.integral:
            self._integral += predicted[[U, V, W]] / s.rate_hz
        # C's angle when the measurements were taken, and when the command sent now acts
        angle = nominal.rate * (estimate.time - s.estimate_age - self.frame_start)
        acting_angle = angle + nominal.rate * s.delay_steps / s.rate_hz
        learning = self.learning is not None and self._design == len(self.designs) - 1  # on the circle itself
        learnt = self.learning.input(acting_angle / nominal.rate) if learning else np.zeros(INPUTS)
        sent = -gain @ np.r_[predicted, self._integral] + learnt
        inputs = nominal.inputs() + sent
        acting = nominal.state(self._yaw) + predicted
        rates = body_rates(inputs, attitude(acting[YAW], acting[MU], acting[NU], acting_angle), acting_angle,
                           nominal.rate)
        cmd = self.core.limited(RateThrustCommand(rates, float(inputs[THRUST])))
        inputs[THRUST] = cmd.thrust
        sent[THRUST] = cmd.thrust - nominal.thrust0
        observer.advance(sent)
        self._note(t, deviation, inputs, learnt, angle)
        if learning and new_estimate:
            self.learning.observe(angle / (2 * math.pi), angle / nominal.rate, deviation[[U, V, W]])
        self.core.remember(t, cmd)  # so the core can take over at any time
        return Output(cmd, CoreMode.TRACK, attitude=estimate.attitude)

    def _follow_spiral(self, t: float) -> None:
        """After ``circle_after`` of balancing, step through the designs out to the circle, C's
        angle continuous across each change (it is 0 when the circle begins)."""
        s = self.settings
        since = t - self.record.engaged_at - s.circle_after
        if s.radius == 0 or since < 0:
            return
        steps = len(self.designs) - 1
        wanted = steps if s.spiral == 0 else min(steps, 1 + int(since / s.spiral * steps))
        if wanted == self._design:
            return
        old, new = self.nominal, self.designs[wanted].nominal
        if self._design == 0:
            self.frame_start = t
            self.phase, self.record.circling_at = Phase.CIRCLING, t
            log.info("circling: R %.2f m, Omega %.3f rad/s (lap %.3f s), reached in %.1f s", s.radius,
                     self.designs[-1].nominal.rate, self.designs[-1].nominal.period, s.spiral)
        else:
            self.frame_start = t - old.rate * (t - self.frame_start) / new.rate
        self._observer.use(self.designs[wanted], self._yaw)
        self._design = wanted

    def _hold_here(self, estimate: Estimate, t: float, why: str) -> Output:
        self.core.set_target(estimate.pos)
        self.phase, self.record.fell_at, self.record.fell_why = Phase.FALLEN, t, why
        log.warning("pendulum balancing ended: %s; holding at %s", why, np.round(estimate.pos, 2).tolist())
        return self.core.step(estimate, t)

    def _note(self, t: float, deviation: np.ndarray, inputs: np.ndarray, learnt: np.ndarray, angle: float) -> None:
        r = self.record
        r.t.append(t)
        r.phase.append(self.phase.value)
        r.error.append(deviation[[U, V, W]].copy())
        r.pendulum.append(deviation[[P, Q]].copy())
        r.inputs.append(inputs.copy())
        r.learnt.append(learnt.copy())
        r.angle.append(angle)


# -- figures ---------------------------------------------------------------------------------------


def frame_error(runner: PendulumRunner, pos: np.ndarray, t: float) -> np.ndarray:
    """(u~, v~, w~): a position (z-up) at time ``t`` against the nominal motion, in C."""
    nominal = runner.nominal
    return rot_z(-nominal.rate * (t - runner.frame_start)) @ (np.asarray(pos, dtype=float) - runner.centre) \
        - np.array([nominal.radius, 0.0, 0.0])


def figures(t: np.ndarray, error: np.ndarray, lean: np.ndarray, length: float) -> dict:
    """Balance figures over samples at times ``t``: position errors (n, 3) in C [m], and the
    pendulum's deviation from its nominal lean (n, 2) [m]."""
    norms = np.linalg.norm(error, axis=1)
    angles = np.degrees(np.arcsin(np.clip(np.linalg.norm(lean, axis=1) / length, 0, 1)))
    return {"window_s": float(t[-1] - t[0]) if len(t) else 0.0,
            "pendulum_rms_deg": float(np.sqrt(np.mean(angles**2))),
            "pendulum_max_deg": float(angles.max()),
            "error_mean_m": error.mean(axis=0).round(5).tolist(),
            "error_mean_norm_m": float(np.linalg.norm(error.mean(axis=0))),
            "error_rms_m": float(np.sqrt(np.mean(norms**2))),
            "error_max_m": float(norms.max()),
            "height_error_max_m": float(np.abs(error[:, 2]).max())}


def summary(runner: PendulumRunner, end: float) -> dict:
    """What the runner saw (its estimates): the phase, when it engaged and circled (from its first
    tick), why it stopped."""
    r = runner.record
    nominal = runner.designs[-1].nominal

    def since_start(t: float) -> float | None:
        return t - r.started_at if math.isfinite(t) else None

    out = {"phase": runner.phase.value, "radius_m": nominal.radius, "rate_rad_s": nominal.rate,
           "lap_s": nominal.period if nominal.radius > 0 else None,
           "engaged_at_s": since_start(r.engaged_at), "circling_at_s": since_start(r.circling_at),
           "balanced_s": (min(end, r.fell_at) if math.isfinite(r.fell_at) else end) - r.engaged_at
           if math.isfinite(r.engaged_at) else 0.0,
           "fell": runner.phase is Phase.FALLEN, "fell_why": r.fell_why or None}
    if runner.learning is not None:
        out["learning"] = [i.as_dict() for i in runner.learning.iterations]
    return out


def steady_since(runner: PendulumRunner, settle: float) -> float:
    """When the figures start: ``settle`` seconds after the balancing engaged (standstill) or
    after the circle was reached (one lap later)."""
    s, r = runner.settings, runner.record
    if s.radius == 0:
        return r.engaged_at + settle
    return r.engaged_at + s.circle_after + s.spiral + max(settle, runner.designs[-1].nominal.period)


def fly_fast_time(runner: PendulumRunner, vehicle, duration: float, settle: float = 2.0) -> dict:
    """Fast time: ``duration`` seconds of the runner against the SITL ``vehicle`` (with a
    pendulum), and the figures on the true state: the vehicle against the nominal motion, the
    pendulum's centre of mass (from the vehicle's, as the controller's model has it) against its
    nominal lean, from :func:`steady_since` on."""
    from protocol.frames import quat_to_rot, rot_ned_to_zup

    from .fasttime import fly

    pendulum, offset = vehicle.pendulum, runner.settings.base_offset
    samples: list[tuple[float, np.ndarray, np.ndarray]] = []

    def on_tick(t: float, out: Output) -> bool:
        if runner.phase in (Phase.BALANCING, Phase.CIRCLING):
            state = vehicle.plant.state
            R_zup = rot_ned_to_zup(quat_to_rot(state.quat))
            lean_world = ned_to_zup(np.r_[pendulum.offset, 0.0]) + offset * R_zup[:, 2]
            lean = (rot_z(-runner.nominal.rate * (t - runner.frame_start)) @ lean_world)[:2]
            lean -= runner.nominal.state()[[P, Q]]
            samples.append((t, frame_error(runner, ned_to_zup(state.pos), t), lean))
        return False

    fly(runner, vehicle, duration, rate_hz=runner.settings.rate_hz, on_tick=on_tick, on_pendulum=runner.pendulum)
    result = summary(runner, vehicle.sim_time)
    result["fell_off"] = bool(pendulum.fallen)
    since, end = steady_since(runner, settle), runner.record.fell_at
    steady = [sample for sample in samples if since <= sample[0] and not sample[0] >= end]
    if steady:
        t, error, lean = (np.array(column) for column in zip(*steady))
        result["truth"] = figures(t, error, lean, runner.settings.length)
    return result
