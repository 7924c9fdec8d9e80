"""Learning the pendulum's circle (thesis Paper V Secs. 3-4): a Fourier series added to the
LQR's inputs, corrected every iteration through the closed loop's coefficient map.

In the rotating frame C the circle's linearisation is time-invariant (Paper VI Sec. 4.2), so
the closed loop x~' = (A - B K) x~ + B v^ (Eqs. (15)-(16), here with the integral states) maps
a correction v^ = (a, mu', nu', alpha') at harmonic k of the lap rate Omega to the errors
y~ = (u~, v~, w~) by J_k (Eq. (24)), the real form of C (j k Omega - A_cl)^-1 B
(:meth:`service.learning.ilc.ClosedLoop.from_state_space`). With 3 outputs and 4 inputs J_k is
wide: its pseudo-inverse is the right inverse of Eq. (28), the minimum-energy correction, and
the error's coefficients shrink by (1 - gamma) per iteration (Eq. (28)).

The integral states already drive the mean error to zero, and make J_0 zero: k = 0 is left to
them and only k = 1..N are learnt. Each iteration averages ``measure_laps`` laps of the
measured errors, updates (Eq. (25)) and waits ``wait_laps`` laps for the loop to settle, as
Paper V Sec. 4.2 does (3 and 2). The phase is C's angle, so the learnt input turns with the
circle wherever it starts.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..control.pendulum import INPUTS, STATES, U, W, Design, closed_loop
from .fourier import analyse
from .ilc import ClosedLoop, FourierILC, StepSize

log = logging.getLogger("skylap.learning")


@dataclass(frozen=True)
class CircleLearningSettings:
    gamma: float = 0.3  #: step size (Paper V: 0.3)
    order: int = 1  #: N, harmonics of the lap rate learnt (Paper V: more than 1 changed little)
    measure_laps: int = 3
    wait_laps: int = 2
    iterations: int = 10

    def __post_init__(self) -> None:
        if not 0 < self.gamma <= 1:
            raise ValueError(f"gamma must be in (0, 1] (Eq. (28)), got {self.gamma}")
        if self.order < 1 or self.measure_laps < 1 or self.wait_laps < 0 or self.iterations < 0:
            raise ValueError("order and measure_laps must be >= 1, wait_laps and iterations >= 0")


@dataclass
class Iteration:
    """One iteration's measured laps: the error's size before its update."""

    number: int  #: 0: before any update
    peak_error_m: float  #: the largest |(u~, v~, w~)| over the laps
    peak_height_error_m: float
    rms_error_m: float
    mean_norm_m: float  #: |C a0|
    cos_norm_m: float  #: |C a1|
    sin_norm_m: float  #: |C b1|

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class CircleLearning:
    """The learner for one circle's design; the runner asks :meth:`input` and feeds :meth:`observe`."""

    design: Design
    settings: CircleLearningSettings = field(default_factory=CircleLearningSettings)
    integral: bool = True
    iterations: list[Iteration] = field(default_factory=list)
    on_iteration: Callable[["Iteration"], None] | None = None  #: called as each iteration ends (to save it)

    def __post_init__(self) -> None:
        nominal = self.design.nominal
        if nominal.radius == 0:
            raise ValueError("learning needs a circle (radius > 0)")
        A, B = closed_loop(nominal, self.design.gain)
        if not self.integral:
            A, B = A[:STATES, :STATES], B[:STATES]
        C = np.zeros((3, A.shape[0]))
        C[:, U:W + 1] = np.eye(3)
        s = self.settings
        self.ilc = FourierILC(ClosedLoop.from_state_space(A, B, C, name="pendulum circle"), s.order, nominal.period,
                              n_inputs=INPUTS, step=StepSize("constant", s.gamma),
                              harmonic_gain=np.r_[0.0 if self.integral else 1.0, np.ones(s.order)])
        self._lap_start: float | None = None  #: when the current measurement or wait began (C's turns)
        self._measuring = False
        self._samples: list[tuple[float, np.ndarray]] = []

    @property
    def done(self) -> bool:
        """Every update made and the laps after the last one measured."""
        return len(self.iterations) > self.settings.iterations

    def input(self, phase_time: float) -> np.ndarray:
        """v^ at the phase ``phase_time`` = C's angle / Omega [s]."""
        return self.ilc.correction(phase_time)[0]

    def observe(self, turns: float, phase_time: float, error: np.ndarray) -> Iteration | None:
        """A measured error (u~, v~, w~) at C's ``turns`` (angle / 2 pi) on the circle; the
        iteration that ended with it, if one did."""
        s = self.settings
        if self.done:
            return None
        if self._lap_start is None:
            self._lap_start = turns  # the first lap: wait before the first measurement
        if not self._measuring:
            if turns - self._lap_start >= s.wait_laps:
                self._measuring, self._lap_start, self._samples = True, turns, []
            return None
        self._samples.append((phase_time, np.asarray(error, dtype=float).copy()))
        if turns - self._lap_start < s.measure_laps:
            return None
        return self._update(turns)

    def _update(self, turns: float) -> Iteration:
        """Measure the laps (the Fourier projection of all their samples is their average's) and,
        unless this was the measurement after the last update, update."""
        period = self.design.nominal.period
        t = np.array([p for p, _ in self._samples]) % period
        y = np.array([e for _, e in self._samples])
        Y = analyse(t, y, period, 1)
        norms = np.linalg.norm(y, axis=1)
        done = Iteration(len(self.iterations), float(norms.max()), float(np.abs(y[:, 2]).max()),
                         float(np.sqrt(np.mean(norms**2))), float(np.linalg.norm(Y[0].real)),
                         float(np.linalg.norm(Y[1].real)), float(np.linalg.norm(-Y[1].imag)))
        self.iterations.append(done)
        if not self.done:
            self.ilc.update(t, y)
        self._measuring, self._lap_start = False, turns
        if self.on_iteration is not None:
            self.on_iteration(done)
        log.info("circle learning iteration %d: peak error %.1f cm (height %.1f cm), |C a0| %.1f, |C a1| %.1f, "
                 "|C b1| %.1f cm", done.number, 100 * done.peak_error_m, 100 * done.peak_height_error_m,
                 100 * done.mean_norm_m, 100 * done.cos_norm_m, 100 * done.sin_norm_m)
        return done

    # -- persistence (service.learning.store) ---------------------------------------------------

    def key(self) -> str:
        n = self.design.nominal
        return (f"pendulum-circle:L={n.length:g}:R={n.radius:g}:d={n.base_offset:g}:order={self.settings.order}"
                f":integral={int(self.integral)}")

    def state(self) -> dict:
        return {"ilc": self.ilc.state(), "iterations": [i.as_dict() for i in self.iterations]}

    def restore(self, state: dict) -> None:
        """Resume from :meth:`state`; ValueError (the store's caller reports it) if it does not fit."""
        try:
            self.ilc.restore(state["ilc"])
            self.iterations = [Iteration(**i) for i in state["iterations"]]
        except (KeyError, TypeError) as exc:
            raise ValueError(f"saved circle learning is malformed: {exc}") from None
        if not all(math.isfinite(v) for i in self.iterations for v in vars(i).values()):
            raise ValueError("saved circle learning has non-finite figures")
