"""The interception mission (issue 13; thesis Paper III Sec. 6): meet a thrown ball mid-flight,
then come to rest, as a :class:`service.fasttime.Controller` like the replanning core.

* WAITING: the core holds the vehicle; ball sightings (:meth:`InterceptRunner.sighting`) feed
  the tracker (:mod:`service.tracking`).
* CHOOSING the interception time (Sec. 6.2): once the ball is tracked and flying, its flight is
  predicted up to where it falls below ``floor``; each predicted point, every ``candidate_step``
  seconds, is tried as an interception inside the geofence (:class:`CandidateSearch`: in real
  time a few each tick within ``choice_budget`` while the core holds, as all of them take 2-8
  ticks' budgets; in fast time all in one tick, :data:`AT_ONCE`); the mean of the feasible
  range of times is t̂, kept from then on. No feasible time: the vehicle keeps holding
  (INFEASIBLE; it never chases).
* INTERCEPTING: every tick, the interception of the latest prediction of the ball at t̂ is
  planned from the projected state (an implicit feedback law, like the core's plans), warm
  started from the last tick's, and flown with the core's look-ahead command.
* RESTING: after t̂ (or when a replan fails within ``commit_time`` of it), the core flies to
  the last plan's rest point. Paper III's result: the
  interception that rests soonest is the time-optimal to-rest maneuver to that point, so the
  core's own plans continue it.
* ABORTED: the ball became unreachable mid-flight: its point at t̂, the last point planned to
  if the prediction is within ``hold_point_within`` of it, and its points up to 100 ms later
  along its flight (one in reach moves t̂ there) are all out of reach. The core stops and holds
  where the vehicle is, logged, and never chases.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np

from protocol.frames import ned_to_zup, zup_to_ned

from .core import Estimate, FlightCore, Output
from .planning.intercept import Interception, InterceptionError, InterceptSettings, SpaceLimits, plan_interception
from .tracking import BallTracker, warm_up

log = logging.getLogger("skylap.intercept")


class Phase(Enum):
    WAITING = "waiting"
    CHOOSING = "choosing"
    INTERCEPTING = "intercepting"
    RESTING = "resting"
    ABORTED = "aborted"
    INFEASIBLE = "infeasible"  #: no feasible interception time at first detection


@dataclass(frozen=True)
class InterceptMissionSettings:
    min_sightings: int = 20  #: [-] before t̂ is chosen (0.1 s at 200 Hz)
    floor: float = 0.5  #: [m] above the ground: the prediction ends there
    candidate_step: float = 0.04  #: [s] between the candidate interception times
    earliest: float = 0.15  #: [s] from now: no candidate sooner
    horizon: float = 3.0  #: [s] of prediction at most
    #: [s] before t̂: a replan that fails later than this continues the last interception (its
    #: to-rest maneuver, flown by the core) instead of stopping
    commit_time: float = 0.25
    #: [m] a predicted point this close to the last one planned to, but out of reach, keeps the
    #: last one (the reachable set shrinks to a point as t̂ nears)
    hold_point_within: float = 0.05
    #: when neither is in reach, the ball's points up to ``later_steps`` x
    #: ``later_step`` seconds later along its flight are tried (t̂ moves to the first in reach)
    later_step: float = 0.01
    later_steps: int = 10
    #: the candidates' search, coarser than the interception's (4^3 grid, then 6^3): feasibility
    #: is what is asked of them, and most candidates are infeasible, the search's dearest case
    choice_search: InterceptSettings = InterceptSettings(steps=4, levels=1, fallback_steps=6)
    #: [s] of candidates tried per tick at most (the last one started is finished), so a real-time
    #: tick keeps its deadline; None: all of them in one tick (fast time, where compute is free)
    choice_budget: float | None = 0.006
    #: [s] the candidates are planned as if from this much later: the vehicle holds while the
    #: choice is spread over ticks (3-4 of them over UDP; 0 with ``choice_budget`` None)
    choice_lead: float = 0.03
    #: [s] after t̂ the flown path is still recorded (for the plot)
    record_after: float = 0.5


#: fast time's: the choice in one tick, as compute takes no simulated time there
AT_ONCE = InterceptMissionSettings(choice_budget=None, choice_lead=0.0)


@dataclass
class InterceptRecord:
    """What one throw's interception did (the fast-time harness adds the truth)."""

    t_hat: float = math.nan
    candidates: int = 0
    first_q_hat_ned: list | None = None  #: the predicted point when t̂ was chosen
    q_hat_shift_m: float = 0.0  #: how far the predicted point moved while intercepting
    choice_s: float = math.nan  #: [s] of compute to choose t̂ (every candidate)
    choice_ticks: int = 0  #: ticks the choice was spread over
    choice_tick_s: float = 0.0  #: [s] of the choice's compute in its dearest tick
    aborted: str | None = None
    # What Paper III Figs. 3 and 4 show (:func:`service.plots.plot_interception`):
    start_ned: list | None = None  #: the vehicle's projected position when choosing began
    predicted_ned: list | None = None  #: the ball's predicted points at the candidate times
    feasible: list[Interception] = field(default_factory=list)  #: the feasible candidates
    chosen: Interception | None = None  #: the one nearest t̂, the first replan's warm start
    replans: list[Interception] = field(default_factory=list)  #: one per intercepting tick
    flown_ned: list = field(default_factory=list)  #: the estimates, from choosing on
    ball_ned: list = field(default_factory=list)  #: the sightings accepted

    @property
    def feasible_candidates(self) -> int:
        return len(self.feasible)

    @property
    def compute_s(self) -> list[float]:
        """[s] of each replanned tick's interception."""
        return [interception.compute_s for interception in self.replans]


class InterceptRunner:
    """Holds at its start, meets the tracked ball at t̂, rests (module docstring)."""

    def __init__(self, core: FlightCore, settings: InterceptMissionSettings | None = None,
                 tracker: BallTracker | None = None, after_throw: int = 0):
        """``after_throw``: sightings of this throw and earlier ones are ignored (a throw already
        flown, whose last sightings arrive after its landing)."""
        self.core, self.settings, self.after_throw = core, settings or InterceptMissionSettings(), after_throw
        self.tracker = tracker or BallTracker()
        self.phase = Phase.WAITING
        self.record = InterceptRecord()
        fence = core.geofence
        self.space = None if fence is None else SpaceLimits(fence.lower, fence.upper)
        self._clock_offset = 0.0  #: controller time - the vehicle's clock, from the sightings
        self._search: CandidateSearch | None = None  #: while CHOOSING
        self._last: Interception | None = None  #: the last tick's interception
        self._rest_point: np.ndarray | None = None  #: of the last interception planned
        warm_up()

    def sighting(self, received: float, vehicle_time: float, throw: int, pos_ned: np.ndarray) -> None:
        """A ball sighting received at ``received`` (controller clock), taken at ``vehicle_time``
        (the vehicle's clock). Like an estimate, it describes ``received - latency`` on the
        core's time axis (:meth:`FlightCore.project`); the smallest such offset of a throw is
        kept, as a late datagram only adds delay."""
        if throw <= self.after_throw:
            return
        new_throw = throw != self.tracker.throw
        if self.tracker.update(vehicle_time, throw, pos_ned):
            offset = received - self.core.config.latency - vehicle_time
            self._clock_offset = offset if new_throw else min(self._clock_offset, offset)
            self.record.ball_ned.append(np.asarray(pos_ned, dtype=float).tolist())

    def summary(self) -> dict:
        """What this throw's interception did, for ``skylap fly intercept --json`` (the
        caller adds the truth)."""
        record = self.record
        return {"phase": self.phase.value, "feasible": math.isfinite(record.t_hat),
                "q_hat_shift_m": record.q_hat_shift_m, "aborted": record.aborted,
                "candidates": record.candidates, "feasible_candidates": record.feasible_candidates,
                "choice_ms": record.choice_s * 1e3, "choice_ticks": record.choice_ticks,
                "choice_tick_ms": record.choice_tick_s * 1e3, "compute_ms": _percentiles(record.compute_s)}

    def step(self, estimate: Estimate | None, t: float) -> Output:
        """One tick. Its Output carries the interceptions behind it, for zenoh ``plan``: the
        candidates and the chosen one in the tick t̂ is chosen, and each tick's replan."""
        if estimate is not None and (self.phase is Phase.CHOOSING
                                     or t <= self.record.t_hat + self.settings.record_after):  # nan: False
            self.record.flown_ned.append(zup_to_ned(estimate.pos).tolist())
        weighed: tuple = ()
        if self.phase is Phase.WAITING and estimate is not None:
            self._begin_choice(estimate, t)
        if self.phase is Phase.CHOOSING:
            weighed = self._choose()
        if self.phase is Phase.INTERCEPTING and estimate is not None:
            out = self._intercept(estimate, t)
            if out is not None:
                return replace(out, interceptions=weighed + (("replan", self._last),))
        out = self.core.step(estimate, t)
        return replace(out, interceptions=weighed) if weighed else out

    # -- parts ----------------------------------------------------------------------------------

    def _prediction(self):
        """Predicted (controller times, z-up points) of the ball above ``floor``, or None before
        it is tracked and once it is below."""
        ball = self.tracker.estimate()
        if ball is None or ball.sightings < self.settings.min_sightings:
            return None
        times, points = ball.predict(self.settings.horizon)
        above = points[:, 2] < -self.settings.floor
        if not above.any():
            return None
        return times[above] + self._clock_offset, ned_to_zup(points[above])

    def _begin_choice(self, estimate: Estimate, t: float) -> None:
        """Start choosing t̂ once the ball is tracked, from the state projected now."""
        prediction = self._prediction()
        if prediction is None:
            return
        state, _, _ = self.core.project(estimate, t)
        self._search = CandidateSearch(self.core.config.limits, self.space, self.settings, state,
                                       t + self.core.config.rate_lag + self.settings.choice_lead, *prediction)
        self.record.start_ned = zup_to_ned(state.pos).tolist()
        self.record.predicted_ned = zup_to_ned(self._search.points).tolist()
        self.phase = Phase.CHOOSING

    def _choose(self) -> tuple:
        """Try this tick's share of the candidates; once all are tried, t̂. Returns the
        candidates weighed and the chosen one, in the tick t̂ is chosen (else nothing)."""
        search, record = self._search, self.record
        budget = self.settings.choice_budget
        spent = search.advance(math.inf if budget is None else budget)
        record.choice_ticks += 1
        record.choice_tick_s = max(record.choice_tick_s, spent)
        if not search.done:
            return ()
        choice = search.choice()
        self._search = None
        record.choice_s, record.feasible, record.candidates = search.compute_s, search.found, len(search.times)
        if choice.interception is None:
            self.phase = Phase.INFEASIBLE
            log.warning("ball %s: no feasible interception among %d candidate times: holding",
                        self.tracker.throw, record.candidates)
            return ()
        record.t_hat, record.chosen = choice.t_hat, choice.interception
        self._last = choice.interception  # the first replan's warm start
        record.first_q_hat_ned = zup_to_ned(choice.q_hat).tolist()
        self.phase = Phase.INTERCEPTING
        log.info("ball %s: intercepting at t̂ = %.2f s after the choice began (%d of %d candidates "
                 "feasible, %d ticks)", self.tracker.throw, choice.t_hat - search.start,
                 record.feasible_candidates, record.candidates, record.choice_ticks)
        return tuple(("candidate", c) for c in search.found) + (("chosen", choice.interception),)

    def _intercept(self, estimate: Estimate, t: float) -> Output | None:
        core, record = self.core, self.record
        start = t + core.config.rate_lag
        state, R, R_arrival = core.project(estimate, t)
        prediction = self._prediction()
        if start >= record.t_hat or prediction is None:
            self._rest("t̂ reached" if start >= record.t_hat else "the ball's track lost or below the floor")
            return None
        interception, unreachable = self._first_in_reach(state, start, prediction)
        if interception is None:
            if record.t_hat - start < self.settings.commit_time and self._rest_point is not None:
                self._rest(f"too late to correct ({unreachable}): the last interception goes on")
                return None
            record.aborted = str(unreachable)
            self.phase = Phase.ABORTED
            log.warning("ball %s became unreachable (%s): stopping to hold", self.tracker.throw, unreachable)
            fence = core.geofence
            core.set_target(state.pos if fence is None else np.clip(state.pos, fence.lower, fence.upper))
            return None
        record.replans.append(interception)
        shift = np.linalg.norm(zup_to_ned(interception.q_hat) - record.first_q_hat_ned)
        record.q_hat_shift_m = max(record.q_hat_shift_m, float(shift))
        self._last = interception
        self._rest_point = interception.plan.target
        return core.fly_plan(interception.plan, R, R_arrival, t)

    def _first_in_reach(self, state, start: float, prediction) -> tuple[Interception | None, InterceptionError | None]:
        """The interception of the first of these in reach: the ball's point at t̂; the last point
        planned to, if the prediction is within ``hold_point_within`` of it; the ball's points up
        to ``later_steps`` x ``later_step`` later along its flight (t̂ moves there). These cover
        a point that has just slipped out of reach (a few cm of prediction change, or of the
        vehicle lagging its plan, near the reachable set's edge). (None, why the first was out
        of reach) when none is."""
        s, t_hat, last = self.settings, self.record.t_hat, self._last
        q = _point_at(*prediction, t_hat)

        def tries():
            yield q, t_hat
            if last is not None and np.linalg.norm(q - last.q_hat) <= s.hold_point_within:
                yield last.q_hat, t_hat
            for delay in np.arange(1, s.later_steps + 1) * s.later_step:
                yield _point_at(*prediction, t_hat + delay), t_hat + delay

        first = None
        for point, when in tries():
            try:  # the full search for the ball's point at t̂ only, the others near the last one
                interception = plan_interception(self.core.config.limits, state.pos, state.vel, state.acc,
                                                 point, when - start, self.space, warm_start=last,
                                                 warm_only=first is not None)
            except InterceptionError as exc:
                first = first or exc
                continue
            if when != t_hat:
                log.info("ball %s: meeting it %.0f ms later, out of reach at t̂", self.tracker.throw,
                         (when - t_hat) * 1e3)
                self.record.t_hat = when
            return interception, None
        return None, first

    def _rest(self, why: str) -> None:
        log.info("ball %s: resting at the last plan's rest point: %s", self.tracker.throw, why)
        self.phase = Phase.RESTING
        if self._rest_point is not None:
            self.core.set_target(self._rest_point)


@dataclass(frozen=True)
class Choice:
    """The interception time chosen (Sec. 6.2), and the candidate interception nearest it."""

    t_hat: float  #: nan when no candidate is feasible
    q_hat: np.ndarray | None
    interception: Interception | None


class CandidateSearch:
    """Sec. 6.2's choice of t̂, a few candidates at a time: the predicted points (``times`` on the
    core's axis, z-up ``points``) every ``candidate_step`` from ``earliest`` on, each tried as an
    interception from ``state`` at ``start``, warm started from its neighbour (a similar
    problem), until the first infeasible one after a feasible one: the feasible times are one
    range, as the thesis finds them ("a range of possible interception times is found, the mean
    of which is chosen"); t̂ is its mean."""

    def __init__(self, limits, space, settings: InterceptMissionSettings, state, start: float,
                 times: np.ndarray, points: np.ndarray):
        self.limits, self.space, self.settings, self.state, self.start = limits, space, settings, state, start
        self.times = np.arange(start + settings.earliest, times[-1], settings.candidate_step)
        self.points = np.array([_point_at(times, points, when) for when in self.times]).reshape(-1, 3)
        self._prediction = times, points
        self._next = 0
        self._previous: Interception | None = None
        self.feasible_times: list[float] = []
        self.found: list[Interception] = []
        self.compute_s = 0.0

    @property
    def done(self) -> bool:
        return self._next >= len(self.times)

    def advance(self, budget_s: float) -> float:
        """Try candidates until ``budget_s`` is spent (at least one); the seconds spent."""
        began = time.perf_counter()
        while not self.done:
            when, q = self.times[self._next], self.points[self._next]
            self._next += 1
            s = self.state
            try:
                self._previous = plan_interception(self.limits, s.pos, s.vel, s.acc, q, when - self.start,
                                                   self.space, self.settings.choice_search,
                                                   warm_start=self._previous)
            except InterceptionError:
                self._previous = None
                if self.feasible_times:  # the end of the range: the later ones are not tried
                    self._next = len(self.times)
            else:
                self.feasible_times.append(float(when))
                self.found.append(self._previous)
            if time.perf_counter() - began >= budget_s:
                break
        spent = time.perf_counter() - began
        self.compute_s += spent
        return spent

    def choice(self) -> Choice:
        """t̂, once every candidate is tried."""
        feasible = self.feasible_times
        if not feasible:
            return Choice(math.nan, None, None)
        t_hat = float(np.mean(feasible))
        nearest = self.found[int(np.argmin(np.abs(np.subtract(feasible, t_hat))))]
        return Choice(t_hat, _point_at(*self._prediction, t_hat), nearest)


def _point_at(times: np.ndarray, points: np.ndarray, when: float) -> np.ndarray:
    """The predicted point at ``when`` (linear between the prediction's samples)."""
    return np.array([np.interp(when, times, points[:, k]) for k in range(3)])


def fly_throws(runner_for, vehicle, throws: int) -> list[dict]:
    """Fast time: for each of the vehicle's ``throws`` thrown balls, a fresh runner from
    ``runner_for()`` waits for it, intercepts it and rests; the record of each with the truth
    (the vehicle's and the ball's true positions at t̂, the ball's closest approach)."""
    from .fasttime import fly

    results = []
    interval = vehicle.config.ball.interval
    for number in range(1, throws + 1):
        runner = runner_for()
        truth: dict = {}
        before: list = []  #: the last tick's (t, vehicle - ball) true offset

        def on_tick(t: float, out: Output) -> bool:
            """The miss at t̂ itself, between the ticks around it (the ball moves ~7 cm a tick).
            t̂ is on the core's time axis, shifted by the command delay: on the vehicle's clock
            the meeting is ``command_latency`` later."""
            record, ball = runner.record, vehicle.ball.current
            if ball is None or "miss_m" in truth:
                return False
            offset = vehicle.plant.state.pos - ball.pos
            meeting = record.t_hat + vehicle.config.command_latency
            if math.isfinite(meeting) and t >= meeting and before:
                t0, offset0 = before
                w = (meeting - t0) / (t - t0)
                truth["miss_m"] = float(np.linalg.norm((1 - w) * offset0 + w * offset))
            before[:] = [t, offset]
            return False

        release = vehicle.config.ball.first_throw + (number - 1) * interval
        fly(runner, vehicle, release + interval - vehicle.sim_time, on_tick=on_tick,
            on_sighting=runner.sighting)
        results.append({"throw": number, **runner.summary(),
                        "t_hat_after_release_s": runner.record.t_hat - release,
                        "miss_m": truth.get("miss_m", math.nan),
                        "closest_m": vehicle.ball.throws[number - 1].closest_m})
    return results


def _percentiles(seconds: list[float]) -> dict:
    """Median, p99 and max of per-tick compute times, in ms (nan without any)."""
    if not seconds:
        return {"median": math.nan, "p99": math.nan, "max": math.nan}
    ms = np.asarray(seconds) * 1e3
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)), "max": float(ms.max())}
