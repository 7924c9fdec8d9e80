"""Learning a periodic mission lap after lap: the lap protocol of Paper IV Sec. 4.2 as a pure core.

:class:`LapRunner` has the same ``step(estimate, t) -> Output`` as :class:`service.core.FlightCore`,
so the daemon and the fast-time harness run it unchanged. Phases:

1. ``approach``: the replanning core flies to the mission's start and settles there;
2. ``lead-in``: the reference starts, its speed factor ramping smoothly from 0 to lambda so the
   vehicle is not handed a velocity step; the tracking controller (Paper IV Eqs. (5)-(9)) follows
   the set point p*(phase) + u(phase);
3. ``laps``: each learning iteration settles for ``settle_laps`` laps (the correction has just
   changed: a non-periodic excitation, step 3 of Sec. 4.2; the new correction is also blended in
   over ``blend`` seconds rather than stepped, so the set point does not jump), measures the error on the estimates
   over ``measure_laps`` laps (more than one period lowers the coefficient noise, step 1), and
   updates the correction at the lap boundary (Eq. (19)). The first measured
   lap flies the initial correction (zero, or the saved one). Every ``speed_every`` iterations the
   speed factor steps up to ``speed_max`` with the prediction of Eqs. (34)-(35);
4. ``repeatability``: optionally K more laps with frozen corrections, measured (Sec. 4.3);
5. ``hover``: the replanning core stops and holds the vehicle. A lap whose RMS or peak error exceeds
   its bound ends learning here too, with the reason in :attr:`LapRunner.aborted`.
"""

from __future__ import annotations

import copy
import logging
import math
from concurrent.futures import Future
from dataclasses import dataclass, field
from enum import Enum
from typing import Callable

import numpy as np

from protocol.frames import GRAVITY

from .control.position import TrackingGains, command_for, demanded_acceleration, heading_of
from .core import CoreConfig, CoreMode, Estimate, FlightCore, Output, RateThrustCommand
from .learning.fourier import analyse, synthesise
from .learning.ilc import FourierILC
from .learning.timing import Retiming, Warp, warped
from .missions.periodic import Periodic

log = logging.getLogger("skylap.laps")


@dataclass(frozen=True)
class LapSettings:
    laps: int = 10  #: learning iterations (measured laps)
    speed_step: float = 0.0
    speed_every: int = 5
    speed_max: float = 1.0
    settle_laps: int = 1
    measure_laps: int = 2  #: laps averaged per iteration (Sec. 4.2 step 1: less coefficient noise)
    lead_in: float = 3.0  #: [s] of speed ramp from rest
    blend: float = 1.0  #: [s] over which a new correction replaces the old one
    repeatability: int = 0  #: K frozen laps measured after learning
    max_rms: float = 2.5  #: [m] a lap above this stops learning (safe hover)
    max_peak: float = 4.0  #: [m]

    def __post_init__(self) -> None:
        if self.laps < 0 or self.settle_laps < 0 or self.repeatability < 0 or self.speed_every < 1 \
                or self.measure_laps < 1:
            raise ValueError("laps, settle_laps, repeatability >= 0, speed_every and measure_laps "
                             ">= 1 required")
        if not (self.lead_in > 0 and self.max_rms > 0 and self.max_peak > 0 and self.blend >= 0):
            raise ValueError("lead_in, max_rms, max_peak must be > 0 and blend >= 0")


class Phase(Enum):
    """The lap protocol's phases (module docstring)."""

    APPROACH = "approach"
    TRACK = "track"  #: lead-in, laps and repeatability laps
    HOVER = "hover"


class LapRole(Enum):
    """What one lap of the protocol is for."""

    SETTLE = "settle"  #: after a change of correction: not measured
    MEASURE = "measure"  #: measured, more laps of the iteration follow
    UPDATE = "update"  #: the iteration's last measured lap: the update follows
    REPEAT = "repeat"  #: a frozen repeatability lap
    END = "end"


class LapKind(Enum):
    LEARNING = "learning"  #: a measured iteration, followed by an update
    FROZEN = "frozen"  #: a repeatability lap, corrections frozen (Sec. 4.3)


@dataclass
class LapResult:
    """One measured iteration (or frozen lap): its error samples and statistics."""

    kind: LapKind
    iteration: int  #: index among the laps of its kind
    speed: float
    rms_m: float
    peak_m: float
    phase: np.ndarray = field(repr=False, default=None)
    error: np.ndarray = field(repr=False, default=None)  #: (n, 3) z-up
    position: np.ndarray = field(repr=False, default=None)  #: (n, 3) z-up estimates
    #: fractions of the measured samples whose command was at the tracking law's thrust cap
    #: (Eq. (5)'s demand beyond it, or the thrust within 3 % of it) and at its tilt-rate cap
    #: (within 1 %)
    thrust_saturated: float = 0.0
    rate_saturated: float = 0.0
    lap_time_s: float = float("nan")  #: mean duration of its laps
    lap: np.ndarray = field(repr=False, default=None)  #: (n,) which lap each sample is from


class LapRunner:
    """The lap protocol around the tracking controller and a :class:`FourierILC` (module doc)."""

    def __init__(self, mission: Periodic, ilc: FourierILC, settings: LapSettings | None = None,
                 gains: TrackingGains | None = None, core_config: CoreConfig | None = None,
                 on_lap: Callable[[LapResult], None] | None = None, constrained=None,
                 retiming: Retiming | None = None,
                 background: Callable[[Callable[[], object]], Future] | None = None):
        """``constrained``: a :class:`service.learning.constrained.ConstrainedLearning` making
        each update within the input limits (None: Eq. (19) unconstrained). ``retiming`` (with
        ``constrained`` only): slow the reference where even the constrained update leaves the
        command beyond the thrust limit (:mod:`.learning.timing`). ``background``: runs each
        update away from the caller's thread (an executor's ``submit``; the daemon's, whose tick
        an update of 10-22 ms would overrun); the laps fly on with the old correction until it
        lands. None: the update is made in the step that ends the lap (fast time)."""
        if retiming is not None and constrained is None:
            raise ValueError("per-segment time scaling needs the constrained update")
        self.mission = mission.scaled(1.0)  # phase runs in nominal time; the speed is ilc.speed
        self.ilc = ilc
        self.constrained = constrained
        self.retiming = retiming
        self.background = background
        self._pending: tuple[Future, LapResult] | None = None
        self.warp: Warp | None = None  #: None: uniform time (Paper IV)
        self._rate_factor: float | None = None  #: w at the phase flown last (None: evaluate it)
        self.settings = settings or LapSettings()
        self.gains = gains or TrackingGains()
        self.hover = FlightCore(core_config)
        self.on_lap = on_lap
        self.phase = Phase.APPROACH
        self.results: list[LapResult] = []
        self.aborted: str | None = None
        self.heading: float | None = None
        self._phase = 0.0  #: reference phase, nominal seconds
        self._speed_now = 0.0
        self._last_t = 0.0
        self._lead_start = 0.0
        self._settled_since: float | None = None
        self._lap = 0
        self._first_lap_at = 0
        self._iterations_at_speed = 0
        self._samples: list = []
        self._lap_started = 0.0
        self._lap_times: list[float] = []
        self._previous: np.ndarray | None = None  #: the correction being blended out
        self._blend_start = 0.0
        self._last_estimate_time = None
        self._command: RateThrustCommand | None = None
        self._demand = 0.0  #: |Eq. (5)'s acceleration + g| of the last command [m/s^2]
        self.hover.set_target(self.mission.sample([0.0])[0][0])
        if ilc.step.kind == "measured" and self.settings.measure_laps < 2:
            raise ValueError("measured step sizes need at least two measured laps per iteration")

    @property
    def done(self) -> bool:
        """Hovering, with no update still to land."""
        return self.phase is Phase.HOVER and self._pending is None

    def _lap_role(self, lap: int) -> LapRole:
        """What lap number ``lap`` (0-based, counted from the end of the lead-in) is for."""
        s = self.settings
        cycle = s.settle_laps + s.measure_laps
        learning_laps = s.laps * cycle
        if lap < learning_laps:
            if lap % cycle < s.settle_laps:
                return LapRole.SETTLE
            return LapRole.UPDATE if lap % cycle == cycle - 1 else LapRole.MEASURE
        lap -= learning_laps
        if s.repeatability and lap < s.settle_laps + s.repeatability:
            return LapRole.REPEAT if lap >= s.settle_laps else LapRole.SETTLE
        return LapRole.END

    # -- the core step ------------------------------------------------------------------------

    def step(self, estimate: Estimate | None, t: float) -> Output:
        if self._pending is not None:
            self._land_pending()
        if self.phase is not Phase.TRACK or estimate is None or not estimate.finite:
            if self.phase is Phase.TRACK and (estimate is None or not estimate.finite):
                self._stop("estimate lost during laps")
            out = self.hover.step(estimate, t)
            if self.phase is Phase.APPROACH and out.mode is CoreMode.TERMINAL and estimate is not None:
                self._settled_since = self._settled_since if self._settled_since is not None else t
                if t - self._settled_since > 1.0:
                    self._start_laps(estimate, t)
            elif self.phase is Phase.APPROACH:
                self._settled_since = None
            return out
        return self._track(estimate, t)

    def _start_laps(self, estimate: Estimate, t: float) -> None:
        self.phase, self._lead_start, self._last_t = Phase.TRACK, t, t
        self.heading = heading_of(estimate.attitude)
        log.info("start of %s laps at speed %.2f", self.mission.name, self.ilc.speed)

    def _stop(self, reason: str | None) -> None:
        if self.phase is Phase.HOVER:
            return
        self.aborted = reason
        if reason:
            log.error("learning stopped: %s; holding", reason)
        self.phase = Phase.HOVER

    def _track(self, est: Estimate, t: float) -> Output:
        s = self.settings
        dt = max(0.0, t - self._last_t)
        self._last_t = t
        ramp = min(1.0, (t - self._lead_start) / s.lead_in)
        smooth = ramp * ramp * (3 - 2 * ramp)
        self._speed_now = self.ilc.speed * smooth
        lam = self._speed_now
        if self.warp is None:
            self._phase += lam * dt
            ref, vel, acc, _ = self.mission.sample([self._phase])
            set_vel, set_acc = vel[0] * lam, acc[0] * lam * lam
        else:
            if self._rate_factor is None:  # the warp has just changed
                self._rate_factor = float(self.warp.at(self._phase)[0])
            self._phase += lam * dt * self._rate_factor
            ref, vel, acc, jerk = self.mission.sample([self._phase])
            factor = self.warp.at([self._phase])
            set_vel, set_acc, _ = (x[0] for x in warped(factor, lam, vel, acc, jerk))
            self._rate_factor = float(factor[0][0])  #: w here: the next tick's phase rate
        set_pos = ref[0] + self._correction(self._phase) * smooth
        demand = demanded_acceleration(self.gains, est.pos, est.vel, set_pos, set_vel, set_acc)
        self._demand = float(np.linalg.norm(demand + [0.0, 0.0, GRAVITY]))
        rates, thrust = command_for(self.gains, demand, est.attitude, self.heading)
        if ramp < 1.0:
            self._first_lap_at = math.ceil(self._phase / self.mission.nominal_period)
        else:
            self._bookkeeping(est, ref[0])
        command = RateThrustCommand(rates, thrust)
        self._command = command
        self.hover.remember(t, command)  # so the hover core can take over at any time
        return Output(command, CoreMode.TRACK)

    def _correction(self, phase: float) -> np.ndarray:
        """u(phase), with a fresh update blended in rather than stepping the set point."""
        u = self.ilc.correction([phase])[0]
        if self._previous is not None:
            weight = min(1.0, (self._last_t - self._blend_start) / self.settings.blend) \
                if self.settings.blend > 0 else 1.0
            u = weight * u + (1 - weight) * synthesise(self._previous, [phase], self.ilc.period)[0]
            if weight >= 1.0:
                self._previous = None
        return u

    def _bookkeeping(self, est: Estimate, ref: np.ndarray) -> None:
        """Lap boundaries (at the mission's phase 0, counted from the end of the lead-in),
        measurement, updates, speed steps."""
        T = self.mission.nominal_period
        lap = int(self._phase // T) - self._first_lap_at
        if lap < 0:
            self._lap_started = self._last_t
            return
        if lap != self._lap:
            self._lap_times.append(self._last_t - self._lap_started)
            self._lap_started = self._last_t
            self._finish_lap(self._lap_role(self._lap))
            self._lap = lap
            if self._lap_role(lap) is LapRole.END:
                self._stop(None)
        if self.phase is Phase.HOVER:
            self.hover.set_target(est.pos)
            return
        if self._lap_role(lap) in (LapRole.MEASURE, LapRole.UPDATE, LapRole.REPEAT) and est.time != self._last_estimate_time:
            self._last_estimate_time = est.time
            self._samples.append((self._phase % T, est.pos - ref, est.pos.copy(), self._saturation(), lap))

    def _saturation(self) -> tuple[bool, bool]:
        """Whether the last command was at the thrust cap (its demand beyond the cap, or the
        thrust near it) and at the tilt-rate cap."""
        g, cmd = self.gains, self._command
        return (cmd is not None and (self._demand > g.thrust_max or cmd.thrust >= 0.97 * g.thrust_max),
                cmd is not None and math.hypot(cmd.rates[0], cmd.rates[1]) >= 0.99 * g.rate_max)

    def _finish_lap(self, role: LapRole) -> None:
        """At a lap boundary: a repeatability lap or the last measured lap of an iteration
        becomes a :class:`LapResult` (and, for the latter, a learning update)."""
        if role is LapRole.MEASURE:
            return  # keep collecting: the iteration's last measured lap closes it
        laps, self._lap_times = self._lap_times, []
        if role not in (LapRole.UPDATE, LapRole.REPEAT) or not self._samples:
            self._samples = []
            return
        phase = np.array([x[0] for x in self._samples])
        error = np.array([x[1] for x in self._samples])
        norms = np.linalg.norm(error, axis=1)
        kind = LapKind.LEARNING if role is LapRole.UPDATE else LapKind.FROZEN
        saturated = np.array([x[3] for x in self._samples])
        result = LapResult(kind, len([r for r in self.results if r.kind is kind]),
                           self.ilc.speed, float(np.sqrt(np.mean(norms**2))), float(norms.max()),
                           phase, error, np.array([x[2] for x in self._samples]),
                           float(saturated[:, 0].mean()), float(saturated[:, 1].mean()),
                           float(np.mean(laps)) if laps else float("nan"), np.array([x[4] for x in self._samples]))
        self._samples = []
        self.results.append(result)
        deferred = False
        try:
            deferred = self._learn(role, result)
        finally:
            if self.on_lap is not None and not deferred:
                self.on_lap(result)  # after the update, so a saved state includes it

    def _learn(self, role: LapRole, result: LapResult) -> bool:
        """Start an iteration's update; True if it runs in the background (it lands later)."""
        if result.rms_m > self.settings.max_rms or result.peak_m > self.settings.max_peak:
            self._stop(f"lap error RMS {result.rms_m:.2f} m / peak {result.peak_m:.2f} m beyond the "
                       f"bounds {self.settings.max_rms} / {self.settings.max_peak} m")
            return False
        if role is not LapRole.UPDATE:
            return False
        if self.background is None:
            flown = self.ilc.coefficients.copy()
            self._land(self._update(self.ilc, self.warp, result), flown)
            return False
        if self._pending is not None:  # the last update is still running: wait for it
            self._land_pending(wait=True)
        ilc, warp = copy.deepcopy(self.ilc), self.warp
        self._pending = (self.background(lambda: self._update(ilc, warp, result)), result)
        return True

    def _land_pending(self, wait: bool = False) -> None:
        """Apply a background update that has finished (or, with ``wait``, wait for it). One that
        failed learns nothing: the lap flies on with the correction it had."""
        future, result = self._pending
        if not (wait or future.done()):
            return
        self._pending = None
        try:
            update = future.result()
        except Exception:
            log.exception("learning update failed; the correction stays as it was")
            update = None
        if update is not None:
            self._land(update, self.ilc.coefficients.copy())
        if self.on_lap is not None:
            self.on_lap(result)

    def _update(self, ilc: FourierILC, warp: Warp | None, result: LapResult) -> tuple[FourierILC, Warp | None]:
        """One iteration's update of ``ilc`` (and the warp) from a measured lap: pure but for
        ``ilc``, so it can run on a copy away from the loop's thread."""
        phase, error = result.phase, result.error
        if ilc.step.kind == "measured":
            ilc.measure_noise(phase, error, result.lap)
        if self.constrained is None:
            ilc.update(phase, error)
            return ilc, warp
        return ilc, self._constrained_update(ilc, warp, phase, error, result.thrust_saturated)

    def _land(self, update: tuple[FourierILC, Warp | None], flown: np.ndarray) -> None:
        """Fly an update from the next tick, blended in from ``flown``, the correction until now."""
        ilc, warp = update
        if warp is not self.warp:
            self.warp, self._rate_factor = warp, None
        self._previous, self._blend_start = flown, self._last_t
        if ilc is not self.ilc:
            self.ilc.adopt(ilc)
        self._iterations_at_speed += 1
        s = self.settings
        if s.speed_step > 0 and self._iterations_at_speed >= s.speed_every \
                and self.ilc.speed + 1e-9 < s.speed_max:
            new = min(s.speed_max, round(self.ilc.speed + s.speed_step, 6))
            log.info("speed %.2f -> %.2f", self.ilc.speed, new)
            self.ilc.change_speed(new)
            self._iterations_at_speed = 0

    def _constrained_update(self, ilc: FourierILC, warp: Warp | None, phase: np.ndarray, error: np.ndarray,
                            saturated: float) -> Warp | None:
        """Eq. (19)'s step, as the constrained program chooses it (:mod:`.learning.constrained`);
        returns the warp for the next laps."""
        lam, limits = ilc.speed, self.constrained.limits
        grid = np.linspace(0.0, self.mission.nominal_period, limits.samples, endpoint=False)
        _, vel, acc, jerk = self.mission.sample(grid)
        reference = (vel * lam, acc * lam**2, jerk * lam**3) if warp is None \
            else warp.reference(grid, lam, vel, acc, jerk)
        Y = analyse(phase, error, ilc.period, ilc.order)
        ilc.apply(self.constrained.update(ilc, Y, reference, grid, self.gains))
        step = self.constrained.steps[-1]
        log.info("constrained update: peak thrust %.2f m/s^2 and tilt rate %.2f rad/s predicted (unconstrained "
                 "%.2f, %.2f), %d bounds active, %s", step.thrust_max, step.rate_max,
                 step.unconstrained_thrust_max, step.unconstrained_rate_max, step.active, step.status)
        if self.retiming is None or saturated <= self.retiming.trigger:
            return warp
        warp = (warp or Warp(self.mission.nominal_period, limits.samples)).retimed(
            step.acceleration, limits.thrust_max * (1 - limits.margin), self.retiming)
        log.info("retimed: slowest factor %.3f, lap %.3f s at speed %.2f", warp.w.min(), warp.lap_time(lam), lam)
        return warp


@dataclass(frozen=True)
class Repeatability:
    """Paper IV Sec. 4.3's repeatability limit over K frozen laps: the mean of each lap's RMS
    deviation from the mean lap, with its spread and a 95 % confidence interval of the mean
    (Student's t over the K laps; the thesis gives mean and standard deviation over 15)."""

    mean: float
    std: float
    low: float
    high: float
    laps: int


def repeatability_statistics(results: list[LapResult], period: float, grid: int = 200) -> Repeatability:
    """The limit over the frozen laps of ``results``, on a common phase grid. Each lap's
    deviation is from the mean of all K, so its expected square is (K - 1)/K of the lap-to-lap
    noise's: with 5 laps the limit reads about 11 % low, with 15 about 3 %."""
    from scipy.stats import t as student

    laps = [r for r in results if r.kind is LapKind.FROZEN]
    if len(laps) < 2:
        return Repeatability(float("nan"), float("nan"), float("nan"), float("nan"), len(laps))
    phase = np.linspace(0.0, period, grid, endpoint=False)
    tracks = []
    for r in laps:
        order = np.argsort(r.phase)
        tracks.append(np.stack([np.interp(phase, r.phase[order], r.position[order, i], period=period)
                                for i in range(3)], axis=1))
    tracks = np.array(tracks)
    deviation = np.sqrt(np.mean(np.sum((tracks - tracks.mean(axis=0)) ** 2, axis=2), axis=1))
    mean, std = float(deviation.mean()), float(deviation.std(ddof=1))
    half = float(student.ppf(0.975, len(laps) - 1)) * std / math.sqrt(len(laps))
    return Repeatability(mean, std, mean - half, mean + half, len(laps))


def repeatability(results: list[LapResult], period: float, grid: int = 200) -> float:
    """The repeatability limit (:func:`repeatability_statistics`' mean)."""
    return repeatability_statistics(results, period, grid).mean


# -- setting up and persisting a learner ---------------------------------------------------------


@dataclass(frozen=True)
class LearningSetup:
    """What ``skylap fly lap`` builds: mission, closed-loop model and learner settings."""

    mission: str = "figure8"
    speed: float = 0.7
    order: int = 10
    model: str = "full"  #: "simple" (Paper IV Eq. (11)) or "full"
    step: str = "schedule"
    latency: float = 0.045  #: loop latency for the full model [s]: link 30 ms + tick and estimate age
    tau_rate: float = 0.02  #: the autopilot's rate-loop lag [s] (the SITL's rate_tau)
    tau_motor: float = 0.025
    retimed: bool = False  #: per-segment time scaling: its corrections fit only its own timing


def build_learner(setup: LearningSetup, gains: TrackingGains, center) -> tuple[Periodic, FourierILC]:
    from .learning.ilc import StepSize, full_model, simple_model
    from .missions.periodic import MISSIONS

    if setup.mission not in MISSIONS:
        raise ValueError(f"unknown mission {setup.mission!r}; missions: {sorted(MISSIONS)}")
    mission = MISSIONS[setup.mission]().at(center)
    if setup.model == "simple":
        model = simple_model(gains.tau_xy, gains.zeta_xy, gains.tau_z, gains.zeta_z)
    elif setup.model == "full":
        model = full_model(gains.tau_xy, gains.zeta_xy, gains.tau_z, gains.zeta_z, gains.tau_rp,
                           setup.tau_rate, setup.tau_motor, setup.latency)
    else:
        raise ValueError(f"--model must be simple or full, got {setup.model!r}")
    ilc = FourierILC(model, setup.order, mission.nominal_period, step=StepSize.parse(setup.step),
                     speed=setup.speed)
    return mission, ilc


def learning_key(setup: LearningSetup) -> str:
    return f"{setup.mission}|order{setup.order}|{setup.model}" + ("|retimed" if setup.retimed else "")


def resume(store, setup: LearningSetup, ilc: FourierILC, runner: LapRunner | None = None) -> str | None:
    """Load saved coefficients into ``ilc``: at the requested speed if saved, else predicted from
    the latest saved speed (Eqs. (34)-(35)). A retimed entry's warp goes to ``runner``. Returns
    what happened, or None if nothing was saved. A corrupt store, or an entry of the wrong
    structure, raises :class:`~service.learning.store.CorruptStoreError`."""
    def restore(state: dict) -> None:
        ilc.restore(state)
        if runner is not None and state.get("warp") is not None:
            w = np.asarray(state["warp"], dtype=float)
            if w.ndim != 1 or len(w) < 8 or not np.all((w > 0) & (w <= 1)):
                raise ValueError("the saved warp is not a list of factors in (0, 1]")
            runner.warp = Warp(ilc.period, w)

    from .learning.store import CorruptStoreError

    entry = store.get(learning_key(setup))
    if not entry:
        return None
    try:
        speeds = entry.get("speeds", {})
        if not isinstance(speeds, dict):
            raise TypeError(f"'speeds' is a {type(speeds).__name__}, not an object")
        wanted = f"{setup.speed:.4f}"
        if wanted in speeds:
            restore(speeds[wanted])
            return f"resumed at speed {setup.speed:g}, iteration {ilc.iteration}"
        latest = entry.get("latest")
        if latest not in speeds:
            return None
        restore(speeds[latest])
        ilc.change_speed(setup.speed)
    except (AttributeError, KeyError, IndexError, TypeError, ValueError) as exc:
        raise CorruptStoreError(f"{store.path}: entry {learning_key(setup)!r} does not fit this "
                                f"learner ({type(exc).__name__}: {exc})") from None
    return f"predicted from speed {float(latest):g} for speed {setup.speed:g}"


def save(store, setup: LearningSetup, ilc: FourierILC, warp: Warp | None = None) -> None:
    entry = store.get(learning_key(setup)) or {"speeds": {}}
    key = f"{ilc.speed:.4f}"
    entry["speeds"][key] = ilc.state() | ({"warp": warp.w.tolist()} if warp is not None else {})
    entry["latest"] = key
    store.put(learning_key(setup), entry)
