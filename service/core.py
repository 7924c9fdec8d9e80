"""FlightCore: the replanning feedback law as a pure, synchronous ``step(estimate, t)``.

Paper II Sec. 7 uses the generator as an implicit feedback law: every tick it plans from the
current state to the target and applies the plan's first interval. On a vehicle with latency and
actuator lags (this SITL: 30 ms of link latency, 20 ms rate loop, 25 ms motors) applying the
plan's inputs at t = 0+ settles into a limit cycle near the target, so the law here has three parts,
all configurable in :class:`CoreConfig`:

1. **Projection** (the thesis' observer, Paper II Sec. 9): the estimate describes the vehicle
   ``latency`` seconds ago, and a command sent now acts only after the latency and the actuator
   lags. The estimate is carried forward with the commands already sent, over ``latency +
   rate_lag``, to when the command sent now starts to turn the vehicle. Each path's lag is
   modelled as a delay of its own: the attitude path's (the rate loop's response) and the thrust
   path's (the motors'). The equivalent delay of a lag is the first moment of its impulse
   response, the coefficient of s in its denominator: tau_r for a rate loop
   1 / (tau_r tau_m s^2 + tau_r s + 1) however slow its motors, tau_m for the motors' thrust
   (:mod:`service.identify` measures both). The plan starts from the projected state with a0 =
   the thrust in force then (Eq. (35)).
2. **Look-ahead command**: with a0 = the thrust in force the plan's thrust at t = 0+ *is* that
   thrust, so sampling there never corrects anything. The command is built from the next
   ``horizon`` seconds of the plan instead: the thrust at the middle of the horizon over which
   the command's thrust will act (``thrust_lag - rate_lag`` later than its rates) and the body
   rates that turn the thrust axis onto the plan's thrust direction at the horizon. An attitude
   setpoint is built on the attitude projected to the setpoint's arrival.
3. **Terminal controller**: within ``capture_radius`` and ``capture_speed`` of the target, the
   last plan is frozen and a linear controller with integral action tracks it (its acceleration
   as feed-forward, on the projected state), then holds the target where it ends. It releases
   when the error grows past twice those bounds or the target changes. A time-optimal law is
   bang-bang by nature and chatters at rest; the linear law does not, and tracking the frozen plan
   keeps the arrival as fast as the plan.

Heading: body rate wz holds the commanded heading (proportional, limited to omega_z_max).

Failsafes (defined safe behaviour, with the :class:`FailsafeReason` in :attr:`Output.failsafe`): a missing, stale
or non-finite estimate, or a plan that fails the verifier, commands level attitude at hover
thrust (from the last good attitude, or zero rates if none); the shell requests HOLD/LAND when a
failsafe lasts longer than its grace period. Frames are the planning frames: z-up world (NWU) and
FLU body (:mod:`protocol.frames` converts at the boundary).
"""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass, field, replace
from enum import StrEnum

import numpy as np

from protocol.frames import flip_vector, quat_ned_to_rot_zup

from .control.feedback import (TICK_ACC0, TICK_POS, TICK_R, TICK_R_ARRIVAL, TICK_RATES, TICK_THRUST, TICK_VEL,
                               law_tick, plan_command, turn, within_limits)
from .control.guard import GuardSettings, LimitCycleGuard, Verdict
from .control.position import heading_of, heading_rate
from .control.setpoint import SetpointSettings
from .planning.decoupling import InitialStateError, JerkBound, VehicleLimits
from .planning.generator import Generator, InitialState, PlannerSettings, all_finite, warm_up
from .planning.plan import Plan
from .planning.inputs import verify
from .planning.speedlimit import StoppingDistances

log = logging.getLogger("skylap.core")

_E3 = np.array([0.0, 0.0, 1.0])
_EMPTY = np.empty(0)
_NO_PLAN = (np.empty((0, 3)), np.empty((0, 7)), np.empty((0, 7)))  #: :func:`law_tick`'s plan pieces when none
HISTORY_ROWS = 512  #: commands kept for the projection (5 s at 100 Hz; it needs stale_after + 75 ms)


@dataclass(frozen=True)
class Estimate:
    """A state estimate, z-up world / FLU body, stamped with the local receive time [s]."""

    time: float
    pos: np.ndarray
    vel: np.ndarray
    attitude: np.ndarray  #: rotation body FLU -> world z-up
    rates: np.ndarray | None = None  #: measured body rates FLU [rad/s], when the autopilot sends them

    @classmethod
    def from_ned(cls, time: float, pos_ned, vel_ned, quat_ned_frd, rates_frd=None) -> "Estimate":
        """From MAVLink's frames: local NED position/velocity, quaternion body FRD -> NED, body
        rates FRD."""
        rates = None if rates_frd is None else flip_vector(rates_frd)
        return cls(time, flip_vector(pos_ned), flip_vector(vel_ned), quat_ned_to_rot_zup(quat_ned_frd), rates)

    @functools.cached_property
    def finite(self) -> bool:
        """Position, velocity and attitude all finite; found once per estimate, which the ticks
        until the next one reuse."""
        return all_finite(self.pos, self.vel, self.attitude)


@dataclass(frozen=True)
class RateThrustCommand:
    """Body rates FLU [rad/s] and mass-normalised collective thrust [m/s^2]."""

    rates: np.ndarray
    thrust: float


@dataclass(frozen=True)
class Geofence:
    """An axis-aligned box in the z-up world frame; targets outside it are rejected."""

    lower: np.ndarray
    upper: np.ndarray

    def contains(self, point: np.ndarray) -> bool:
        return bool(np.all(point >= self.lower) and np.all(point <= self.upper))


class GeofenceError(ValueError):
    """A target outside the geofence."""


@dataclass(frozen=True)
class CoreConfig:
    """The feedback law's settings; the defaults fly the built-in SITL (see the module docstring)."""

    limits: VehicleLimits = field(default_factory=lambda: VehicleLimits(
        a_min=1.5, a_max=18.0, omega_xy_max=8.0, omega_z_max=3.0))  #: margins below the airframe's
    #: ``split`` (issue 11): proven like ``tight``, and faster wherever a move has a vertical part
    planner: PlannerSettings = field(default_factory=lambda: PlannerSettings(jerk_bound=JerkBound.SPLIT))
    #: anytime optimisation budget per tick: wall-clock seconds and/or plan evaluations (None: no
    #: limit of that kind). A budget in evaluations alone makes fast-time flights reproducible.
    plan_deadline: float | None = 0.001
    plan_evaluations: int | None = 60
    latency: float = 0.03  #: estimate age + command delay [s]
    rate_lag: float = 0.045  #: the attitude path's lag, modelled as a delay [s] (the rate loop's)
    thrust_lag: float = 0.045  #: the thrust path's lag, modelled as a delay [s] (the motors')
    horizon: float = 0.08  #: look-ahead over which a command is built [s]
    #: the drag the projection and the plan's initial acceleration account for (``control.
    #: feedback._drag_into``; the plans themselves are drag-free): rotor drag [1/s] across
    #: the thrust axis, body drag [1/m]. 0: the thesis' model; ``skylap identify`` measures both
    rotor_drag: float = 0.0
    body_drag: float = 0.0
    projection_step: float = 0.005  #: integration step of the projection [s]
    capture_radius: float = 0.15  #: terminal controller engages within this [m] ...
    capture_speed: float = 0.2  #: ... and this [m/s]
    terminal_natural_freq: float = 4.0  #: [rad/s]
    terminal_damping: float = 0.9
    terminal_integral: float = 4.0  #: integral gain [1/s^3]
    integral_limit: float = 1.0  #: |integral term| bound [m/s^2]
    attitude_gain: float = 8.0  #: thrust-axis alignment gain [1/s]
    heading_gain: float = 2.0  #: [1/s]
    stale_after: float = 0.2  #: an estimate older than this [s] triggers the failsafe
    verify_plans: bool = True  #: run the rigorous verifier on every plan
    guard: GuardSettings = field(default_factory=GuardSettings)  #: limit-cycle guard (control.guard)
    #: [m/s] speed limit (:mod:`service.planning.speedlimit`); None: the plans' own speeds
    max_speed: float | None = 15.0

    def __post_init__(self) -> None:
        if self.plan_deadline is not None and not (math.isfinite(self.plan_deadline) and self.plan_deadline > 0):
            raise ValueError(f"plan_deadline must be a finite number > 0 or absent, got {self.plan_deadline}")
        if self.plan_evaluations is not None and not self.plan_evaluations >= 1:
            raise ValueError(f"plan_evaluations must be >= 1 or absent, got {self.plan_evaluations}")
        for name in ("horizon", "projection_step", "capture_radius",
                     "capture_speed", "terminal_natural_freq", "terminal_damping",
                     "attitude_gain", "heading_gain", "stale_after"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value}")
        if self.max_speed is not None and not (math.isfinite(self.max_speed) and self.max_speed > 0):
            raise ValueError(f"max_speed must be a finite number > 0 or absent, got {self.max_speed}")
        for name in ("latency", "rate_lag", "thrust_lag", "rotor_drag", "body_drag", "terminal_integral",
                     "integral_limit"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value}")


class CoreMode(StrEnum):
    """What produced a tick's command."""

    PLAN = "plan"  #: the replanning law (look-ahead on this tick's plan)
    TERMINAL = "terminal"  #: the terminal controller tracking the frozen plan
    TRACK = "track"  #: a tracking controller on a periodic reference (:mod:`service.laps`)
    FAILSAFE = "failsafe"  #: level attitude at hover thrust


class FailsafeReason(StrEnum):
    NO_ESTIMATE = "no estimate"
    NONFINITE = "non-finite estimate"
    STALE = "estimate stale"
    NO_TARGET = "no target"
    REPLAN_FAILED = "replanning failed"
    UNVERIFIED = "plan failed verification"
    LIMIT_CYCLE = "limit cycle in the hold"
    OUT_OF_BOX = "left the identification box"  #: :mod:`service.identify`


@dataclass(frozen=True)
class Failsafe:
    reason: FailsafeReason
    detail: str = ""

    def __str__(self) -> str:
        return f"{self.reason.value} ({self.detail})" if self.detail else self.reason.value


@dataclass(frozen=True)
class Output:
    """One tick: the command and what produced it."""

    command: RateThrustCommand
    mode: CoreMode
    plan: Plan | None = None  #: the plan made this tick (mode PLAN)
    failsafe: Failsafe | None = None  #: why, in mode FAILSAFE
    #: the attitude (body FLU -> world z-up) the rates start from, for an attitude setpoint
    #: (:mod:`service.control.setpoint`); None before any estimate
    attitude: np.ndarray | None = None
    #: the interceptions behind this tick (:mod:`service.interception`) as (role, Interception):
    #: ("replan", the one ``plan`` flies, last), and in the tick t̂ is chosen, before it, every
    #: "candidate" and the "chosen" one; published on zenoh ``plan``
    interceptions: tuple = ()


class FlightCore:
    """The feedback law. Inputs: estimates, the time, targets; output: one command per tick.

    No I/O and no clock of its own: the daemon passes monotonic time, the fast-time harness the
    simulation time, and both get the same behaviour.
    """

    def __init__(self, config: CoreConfig | None = None, geofence: Geofence | None = None):
        self.config = config or CoreConfig()
        self.geofence = geofence
        self.use_planner(self.config.planner)
        _warm_up()  # compile or load every kernel now, never inside a tick's deadline
        self.target: np.ndarray | None = None
        self.heading: float | None = None
        self.mission: list[np.ndarray] = []
        self.switch_radius = 1.0
        self._history = np.empty((HISTORY_ROWS, 5))  #: sent commands (t, wx, wy, wz, thrust), ascending
        self._sent = 0  #: rows of ``_history`` in use
        self._plan: Plan | None = None
        self._plan_start = 0.0  #: the time ``t + rate_lag`` of the tick that made ``_plan``
        self._terminal = False
        self._integral = np.zeros(3)
        self._terminal_gains = np.array([self.config.terminal_natural_freq, self.config.terminal_damping,
                                         self.config.terminal_integral, self.config.integral_limit])
        self._drag = np.array([self.config.rotor_drag, self.config.body_drag])
        limits = self.config.limits
        self._rate_limits = np.array([limits.omega_xy_max, limits.omega_xy_max, limits.omega_z_max])
        self._thrust_limits = np.array([limits.a_min, limits.a_max])
        self._capture = np.array([self.config.capture_radius, self.config.capture_speed])
        self._last_time: float | None = None
        self._last_attitude: np.ndarray | None = None
        self.guard = LimitCycleGuard(self.config.guard, self.config.horizon)

    def use_planner(self, planner: PlannerSettings) -> None:
        """Plan with ``planner`` from the next tick on, from scratch (the daemon's ``[planner]
        jerk_bound = "auto"`` once the autopilot has named its mixer)."""
        self.config = replace(self.config, planner=planner)
        self.generator = Generator(self.config.limits, planner)
        self.speed_limit = None if self.config.max_speed is None else _stopping_distances(
            self.config.limits, planner, self.config.max_speed)
        self._plan = None

    # -- targets ------------------------------------------------------------------------------

    def set_target(self, target, heading: float | None = None) -> None:
        """Fly to ``target`` (z-up world) and hold there; the next tick replans to it."""
        self.set_mission([target], heading=heading)

    def set_mission(self, waypoints, switch_radius: float = 1.0, heading: float | None = None) -> None:
        """Fly ``waypoints`` in turn, switching to the next within ``switch_radius`` [m]."""
        points = [np.asarray(w, dtype=float) for w in waypoints]
        if not points:
            raise ValueError("a mission needs at least one waypoint")
        for p in points:
            if p.shape != (3,) or not np.all(np.isfinite(p)):
                raise ValueError(f"a target must be 3 finite numbers, got {p}")
            if self.geofence is not None and not self.geofence.contains(p):
                raise GeofenceError(f"target {p.round(3).tolist()} (z-up) is outside the geofence "
                                    f"{self.geofence.lower.tolist()}..{self.geofence.upper.tolist()}")
        if not (math.isfinite(switch_radius) and switch_radius > 0):
            raise ValueError(f"switch radius must be > 0, got {switch_radius}")
        if heading is not None and not math.isfinite(heading):
            raise ValueError(f"heading must be finite, got {heading}")
        self.mission, self.switch_radius = points[1:], switch_radius
        self._retarget(points[0])
        if heading is not None:
            self.heading = heading

    @property
    def waypoints_left(self) -> int:
        return len(self.mission)

    def _retarget(self, target: np.ndarray) -> None:
        self.target = target
        self._terminal = False
        self._integral = np.zeros(3)
        self._plan = None

    # -- the law ------------------------------------------------------------------------------

    def hover_command(self) -> RateThrustCommand:
        """Level attitude at hover thrust, from the last good attitude (zero rates if none)."""
        rates = np.zeros(3)
        if self._last_attitude is not None:
            rates = self._align(self._last_attitude, _E3)
            rates[2] = 0.0
        return RateThrustCommand(rates, self.config.limits.g)

    def step(self, estimate: Estimate | None, t: float) -> Output:
        """One tick at time ``t``: the command to send now."""
        cfg = self.config
        failsafe = None
        if estimate is None:
            failsafe = Failsafe(FailsafeReason.NO_ESTIMATE)
        elif not estimate.finite:
            failsafe = Failsafe(FailsafeReason.NONFINITE)
        elif t - estimate.time > cfg.stale_after:
            failsafe = Failsafe(FailsafeReason.STALE, f"{t - estimate.time:.3f} s old")
        elif self.target is None:
            failsafe = Failsafe(FailsafeReason.NO_TARGET)
        if failsafe is not None:
            return self._record(t, self.failsafe_output(failsafe))
        self._last_attitude = estimate.attitude
        if self.heading is None:
            self.heading = heading_of(estimate.attitude)
        self._advance_mission(estimate.pos)
        dt = 0.0 if self._last_time is None else min(t - self._last_time, 0.1)
        self._last_time = t
        self._terminal, tick = self._law_tick(estimate, t, dt, capture=True)
        R_arrival = tick[TICK_R_ARRIVAL].reshape(3, 3)
        if self._terminal:  # commands come within the limits from the kernels
            out = Output(RateThrustCommand(tick[TICK_RATES], float(tick[TICK_THRUST])), CoreMode.TERMINAL,
                         attitude=R_arrival)
        else:
            try:
                plan = self._replan(InitialState(tick[TICK_POS], tick[TICK_VEL], tick[TICK_ACC0]), t)
            except (InitialStateError, ValueError) as exc:
                log.warning("replanning failed: %s", exc)
                return self._record(t, self.failsafe_output(Failsafe(FailsafeReason.REPLAN_FAILED, str(exc))))
            if plan is None:
                return self._record(t, self.failsafe_output(Failsafe(FailsafeReason.UNVERIFIED)))
            out = Output(self._plan_command(plan, tick[TICK_R].reshape(3, 3)), CoreMode.PLAN, plan=plan,
                         attitude=R_arrival)
        guarded = self._guarded(t, estimate, out)
        if guarded is not out:
            return self._record(t, guarded)
        self.remember(t, out.command)
        return out

    def _guarded(self, t: float, estimate: Estimate, out: Output) -> Output:
        """The output, unless the limit-cycle guard gives up (then the failsafe's)."""
        verdict = self.guard.update(t, math.dist(estimate.pos, self.target), estimate.vel,
                                    out.command.rates)
        if verdict is Verdict.SOFTENED:
            log.warning("limit cycle in the hold (RMS commanded rates %.1f rad/s): look-ahead "
                        "horizon lengthened to %.0f ms", self.guard.rms, self.guard.horizon * 1000)
        elif verdict is Verdict.GAVE_UP:
            return self.failsafe_output(Failsafe(FailsafeReason.LIMIT_CYCLE,
                                                 f"{self.guard.rms:.1f} rad/s RMS at the longest horizon"))
        return out

    def fly_plan(self, plan: Plan, R: np.ndarray, R_arrival: np.ndarray, t: float) -> Output:
        """This tick's output flying ``plan``, made by another planner (the interception) from
        :meth:`project`'s state, attitude ``R`` and arrival attitude: the core's look-ahead
        command, recorded for the projection like its own."""
        self._last_time = t
        out = Output(self._plan_command(plan, R), CoreMode.PLAN, plan=plan, attitude=R_arrival)
        self.remember(t, out.command)
        return out

    def failsafe_output(self, failsafe: Failsafe) -> Output:
        return Output(self.hover_command(), CoreMode.FAILSAFE, failsafe=failsafe,
                      attitude=self._last_attitude)

    # -- parts ----------------------------------------------------------------------------------

    def _record(self, t: float, out: Output) -> Output:
        cmd = self.limited(out.command)
        self.remember(t, cmd)
        return replace(out, command=cmd)

    def limited(self, cmd: RateThrustCommand) -> RateThrustCommand:
        """The command within the configured body-rate and thrust limits."""
        rates, thrust = within_limits(np.ascontiguousarray(cmd.rates, dtype=float), float(cmd.thrust),
                                      self._rate_limits, self._thrust_limits)
        return RateThrustCommand(rates, thrust)

    def remember(self, t: float, cmd: RateThrustCommand) -> None:
        """Add a command sent at ``t`` to the history the projection integrates (also for
        commands another controller sent, so a hand-over to this core starts informed)."""
        if self._sent == HISTORY_ROWS:  # keep what the projection can reach back to
            cfg = self.config
            oldest = t - cfg.stale_after - cfg.latency - max(cfg.rate_lag, cfg.thrust_lag)
            keep = max(1, int(np.searchsorted(self._history[:, 0], oldest)) - 1)
            self._history[:HISTORY_ROWS - keep] = self._history[keep:]
            self._sent -= keep
        self._history[self._sent] = (t, *cmd.rates, cmd.thrust)
        self._sent += 1

    def project(self, est: Estimate, t: float) -> tuple[InitialState, np.ndarray, np.ndarray]:
        """Carry the estimate from (receive time - latency) to (t + rate_lag) with the sent
        commands: the initial state of this tick's plan, its attitude, and the attitude at ``t``,
        when a setpoint sent now arrives.

        On a time axis shifted by the command delay, a command sent at s arrives at s, its rates
        act from s + rate_lag and its thrust from s + thrust_lag, until the next one's; the
        estimate describes time ``est.time - latency``. Before the first command the vehicle is
        taken to be at rest; a0 is the thrust in force, less gravity and the drag (Eq. (35)).
        """
        _, tick = self._law_tick(est, t, 0.0, capture=False)
        return (InitialState(tick[TICK_POS], tick[TICK_VEL], tick[TICK_ACC0]), tick[TICK_R].reshape(3, 3),
                tick[TICK_R_ARRIVAL].reshape(3, 3))

    def _law_tick(self, est: Estimate, t: float, dt: float, capture: bool) -> tuple[bool, np.ndarray]:
        """:func:`~service.control.feedback.law_tick` at ``t``: the projection, and with
        ``capture`` the terminal controller's switch and command, on the frozen plan."""
        cfg, plan = self.config, self._plan
        if plan is None:
            (initial, durations, jerks), frame_yaw, plan_target, duration = _NO_PLAN, 0.0, _EMPTY, 0.0
        else:
            (initial, durations, jerks), frame_yaw, plan_target, duration = \
                plan.pieces, plan.frame_yaw, plan.target, plan.duration
        return law_tick(
            np.asarray(est.pos, dtype=float), np.asarray(est.vel, dtype=float),
            np.ascontiguousarray(est.attitude, dtype=float), est.time - cfg.latency, t + cfg.rate_lag, t,
            self._history[:self._sent], cfg.rate_lag, cfg.thrust_lag, cfg.projection_step, cfg.limits.g,
            self._drag, _EMPTY if self.target is None else self.target, self._capture if capture else _EMPTY,
            self._terminal, initial, durations, jerks, frame_yaw, plan_target, duration,
            t + cfg.rate_lag - self._plan_start, dt, self._integral, self._terminal_gains, self.guard.horizon,
            self._thrust_at(), cfg.heading_gain, 0.0 if self.heading is None else self.heading,
            self._rate_limits, self._thrust_limits)

    def _advance_mission(self, measured: np.ndarray) -> None:
        """Switch on the measured position, so the radius means what a user expects."""
        if self.mission and math.dist(measured, self.target) < self.switch_radius:
            log.info("waypoint %s reached within %.2f m: next", self.target.round(2).tolist(),
                     self.switch_radius)
            self._retarget(self.mission.pop(0))

    def _replan(self, state: InitialState, t: float) -> Plan | None:
        """The plan to the target; to the speed limit's look-ahead point instead when that plan
        could be faster than the limit (its :attr:`Plan.speed_bound`). A move the limit does not
        bind is flown, and measured, as the generator plans it."""
        plan = self._plan_to(state, self.target)
        if self.speed_limit is not None and plan.speed_bound > self.config.max_speed:
            goal = self.speed_limit.look_ahead_point(state.pos, self.target)
            if not np.array_equal(goal, self.target):
                plan = self._plan_to(state, goal)
        if self.config.verify_plans:
            ours = plan if plan.limits is self.config.limits else replace(plan, limits=self.config.limits)
            verdict = verify(ours)  # against *our* limits
            if not verdict.feasible:
                log.error("plan failed verification: %s", "; ".join(verdict.reasons))
                return None
        self._plan, self._plan_start = plan, t + self.config.rate_lag
        return plan

    def _plan_to(self, state: InitialState, goal: np.ndarray) -> Plan:
        try:
            return self.generator.plan(state, goal, deadline_s=self.config.plan_deadline,
                                       warm_start=self._plan, max_evaluations=self.config.plan_evaluations)
        except InitialStateError:
            # The projected thrust is outside what a plan may start from (e.g. tilted beyond the
            # zdd_min range): start from the closest admissible acceleration, rest.
            state = InitialState(state.pos, state.vel, np.zeros(3))
            return self.generator.plan(state, goal, deadline_s=self.config.plan_deadline,
                                       max_evaluations=self.config.plan_evaluations)

    def _align(self, R: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """Body rates turning the thrust axis onto ``direction`` at ``attitude_gain``."""
        return R.T @ turn(R[:, 2], direction) * self.config.attitude_gain

    def _thrust_at(self) -> float:
        """Plan time [s] at which the thrust of a command sent now is sampled: the middle of
        the horizon over which it acts, ``thrust_lag - rate_lag`` after the plan's start."""
        cfg = self.config
        return max(cfg.thrust_lag - cfg.rate_lag, 0.0) + self.guard.horizon / 2

    def _plan_command(self, plan: Plan, R: np.ndarray) -> RateThrustCommand:
        """Thrust at :meth:`_thrust_at`; body rates turning the thrust axis onto the thrust
        direction at the horizon's end within the horizon; wz holds the heading. Within the
        limits."""
        cfg = self.config
        rates, thrust = plan_command(*plan.pieces, plan.frame_yaw, plan.target, self._thrust_at(), R,
                                     cfg.limits.g, self.guard.horizon, cfg.heading_gain, self.heading,
                                     self._rate_limits, self._thrust_limits)
        return RateThrustCommand(rates, thrust)


def prepare(config: CoreConfig) -> None:
    """Measure now what a core of ``config`` plans with (its stopping distances: 40 ms with
    ``peak``, 1.1 s with ``verified``), so that :meth:`FlightCore.use_planner` does not stall the
    daemon's loop when it switches to it."""
    if config.max_speed is not None:
        _stopping_distances(config.limits, config.planner, config.max_speed)


@functools.lru_cache(maxsize=8)
def _stopping_distances(limits: VehicleLimits, planner: PlannerSettings,
                        max_speed: float) -> StoppingDistances:
    """Measured once per vehicle and limit (half a second), shared by every core."""
    return StoppingDistances.measure(Generator(limits, planner), max_speed)


_warmed_up = False


def _warm_up() -> None:
    """Run every compiled path of the law once (projection, planning, verification, look-ahead,
    terminal): numba compiles a kernel on its first call (seconds on a fresh checkout, a stall the
    link and the autopilot would see), or loads it from its on-disk cache."""
    global _warmed_up
    if _warmed_up:
        return
    _warmed_up = True
    warm_up()
    core = FlightCore()
    core.set_target(np.array([1.0, 0.0, 5.0]))
    at_rest = Estimate(0.0, np.array([0.0, 0.0, 5.0]), np.zeros(3), np.eye(3))
    for k in range(3):
        core.step(replace(at_rest, time=0.01 * k), 0.01 * k)  # plan mode
    core.step(Estimate(0.03, np.array([1.0, 0.0, 5.0]), np.zeros(3), np.eye(3)), 0.03)  # terminal
    core.step(None, 0.04)  # a failsafe, whose command is limited from Python
    heading_rate(1.0, 0.0, np.eye(3))  # called from Python by the tracking controller
    SetpointSettings().attitude(np.eye(3), np.zeros(3))  # what the shells send each command as

