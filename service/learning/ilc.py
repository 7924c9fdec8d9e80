"""Frequency-domain iterative learning control (Paper IV Sec. 3; Paper V Sec. 3).

The correction u (a set-point shift, Paper IV; or an input added to the controls, Paper V) is a
truncated Fourier series (:mod:`.fourier`). After each measured lap, the error coefficients
Y_k update it through the pseudo-inverse of the closed-loop response (Eq. (19)):

    U_k <- U_k - mu_k^i G^+(k W) Y_k,   k = 0..N,  W = lambda * 2 pi / T.

G comes from any LTI closed-loop model (:class:`ClosedLoop`): transfer functions, or a state
space (Paper V: x' = A_cl x + B v, y = C x, whose J_k of Eq. (24) is the real form of
C (j k W - A_cl)^-1 B). Step sizes: constant, the schedule of Eq. (38), or the minimum mean
square error sequence of Eq. (32). Speed changes transfer the learnt series by the zeroth-,
then first-order prediction of Eqs. (34)-(35) and reset the iteration counter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .fourier import analyse, synthesise


# -- closed-loop models -------------------------------------------------------------------------


@dataclass(frozen=True)
class ClosedLoop:
    """An LTI closed loop from the correction (m inputs) to the error outputs (p outputs):
    ``response(omega)`` is G(j omega), a (p, m) complex matrix."""

    response: Callable[[float], np.ndarray]
    name: str = "model"

    @classmethod
    def from_transfer_functions(cls, tfs: Sequence[Sequence[tuple | None]], delays=None,
                                name: str = "transfer functions") -> "ClosedLoop":
        """``tfs[i][j] = (num, den)`` polynomial coefficients (highest power first) or None for
        zero; ``delays[i][j]`` seconds of pure delay (exp(-s d)), default none."""
        p, m = len(tfs), len(tfs[0])
        delay = np.zeros((p, m)) if delays is None else np.asarray(delays, dtype=float)

        def response(omega: float) -> np.ndarray:
            s = 1j * omega
            G = np.zeros((p, m), dtype=complex)
            for i in range(p):
                for j in range(m):
                    if tfs[i][j] is not None:
                        num, den = tfs[i][j]
                        G[i, j] = np.polyval(num, s) / np.polyval(den, s) * np.exp(-s * delay[i, j])
            return G

        return cls(response, name)

    @classmethod
    def from_state_space(cls, A, B, C, D=None, name: str = "state space") -> "ClosedLoop":
        """G(j w) = C (j w I - A)^-1 B + D (Paper V, Eqs. (15)-(24))."""
        A, B, C = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (A, B, C))
        D = np.zeros((C.shape[0], B.shape[1])) if D is None else np.atleast_2d(D)
        eye = np.eye(A.shape[0])

        def response(omega: float) -> np.ndarray:
            return C @ np.linalg.solve(1j * omega * eye - A, B) + D

        return cls(response, name)


def second_order(tau: float, zeta: float) -> tuple:
    """Eq. (11) as a transfer function: (1/tau^2) / (s^2 + 2 zeta/tau s + 1/tau^2)."""
    k = 1.0 / tau**2
    return ([k], [1.0, 2 * zeta / tau, k])


def simple_model(tau_xy: float, zeta_xy: float, tau_z: float, zeta_z: float) -> ClosedLoop:
    """Paper IV Eq. (11): three decoupled second-order position loops."""
    tfs = [[second_order(tau_xy, zeta_xy), None, None], [None, second_order(tau_xy, zeta_xy), None],
           [None, None, second_order(tau_z, zeta_z)]]
    return ClosedLoop.from_transfer_functions(tfs, name="simple (Eq. (11))")


def full_model(tau_xy: float, zeta_xy: float, tau_z: float, zeta_z: float, tau_rp: float,
               tau_rate: float, tau_motor: float, latency: float) -> ClosedLoop:
    """Eq. (11) with what it leaves out (Paper IV Sec. 2.3): per horizontal axis the commanded
    acceleration reaches the vehicle through the attitude loop (8)-(9), whose rate command is
    followed with the rate-loop lag, 1 / (tau_rp tau_rate s^2 + tau_rp s + 1), and vertically
    through the motor lag; both after the loop latency. With k = 1/tau^2, c = 2 zeta/tau and that
    actuator response A(s): p / p_set = A k / (s^2 + A (k + c s))."""
    def axis(tau, zeta, actuator):
        k, c = 1.0 / tau**2, 2 * zeta / tau

        def g(s):
            a = actuator(s) * np.exp(-s * latency)
            return a * k / (s * s + a * (k + c * s))
        return g

    xy = axis(tau_xy, zeta_xy, lambda s: 1.0 / (tau_rp * tau_rate * s * s + tau_rp * s + 1.0))
    z = axis(tau_z, zeta_z, lambda s: 1.0 / (tau_motor * s + 1.0))

    def response(omega: float) -> np.ndarray:
        s = 1j * omega
        return np.diag([xy(s), xy(s), z(s)])

    return ClosedLoop(response, "full (attitude loop, rate lag, latency)")


def pseudo_inverse(model: ClosedLoop, omega: float) -> np.ndarray:
    """G^+(j omega): Moore-Penrose pseudo-inverse (the inverse when G is square)."""
    return np.linalg.pinv(model.response(omega))


# -- step sizes -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class StepSize:
    """mu_k^i. ``kind``: "constant" (``value``), "schedule" (min(1, 3/(i+1)), Eq. (38)),
    "mmse" (Eq. (32), from the noise statistics of Eq. (27): variances of the coefficients of the
    initial disturbance d0, its lap-to-lap change gamma, and the non-repeatable noise n), or
    "measured": Eq. (32) per harmonic from what the flight shows. Var[N_k] from the spread
    between the laps each iteration averages (pooled over iterations); Var[D0_k] + Var[N_k]
    from the first measured |Y_k|^2; and Var[Gamma_k^i], the disturbance's change after update
    i that Sec. 3.3 leaves as a design choice ("large initially ..., smaller as the algorithm
    converges"), as ``value`` times the error change the model predicted for that update,
    |G_k dU_k^i|^2: a correction that moves the vehicle more changes the unmodelled part of the
    disturbance more. Eq. (32) assumes G exact; where it is not (the high harmonics, whose
    phase the model gets least right), a step near 1 diverges, and a large correction there
    keeps Var[Gamma] and so mu high. Measured steps are therefore never above the schedule
    (38): Eq. (32) makes them smaller where the noise dominates."""

    kind: str = "schedule"
    value: float = 0.6
    var_d0: float = 1.0
    var_gamma: float = 1e-4
    var_n: float = 1e-4

    def __post_init__(self) -> None:
        if self.kind not in ("constant", "schedule", "mmse", "measured"):
            raise ValueError(f"step size must be constant, schedule, mmse or measured, got {self.kind!r}")
        if self.kind == "constant" and not 0.0 < self.value <= 1.0:
            raise ValueError(f"a constant step must be in (0, 1] (Eq. (30)), got {self.value}")
        if min(self.var_d0, self.var_gamma, self.var_n) < 0:
            raise ValueError("noise variances must be >= 0")
        if self.kind == "measured" and not self.value > 0:
            raise ValueError(f"measured steps need a model-change fraction > 0, got {self.value}")

    @classmethod
    def parse(cls, text: str) -> "StepSize":
        """``schedule``, ``constant:0.6``, ``mmse``, ``mmse:VAR_D0,VAR_GAMMA,VAR_N`` [m^2], or
        ``measured`` / ``measured:FRACTION`` (Var[Gamma^i] / |G dU^i|^2, default 0.1)."""
        kind, _, value = text.partition(":")
        try:
            if kind == "constant":
                return cls("constant", float(value))
            if kind == "measured":
                return cls("measured", float(value) if value else 0.1)
            if kind == "mmse" and value:
                var_d0, var_gamma, var_n = (float(v) for v in value.split(","))
                return cls("mmse", var_d0=var_d0, var_gamma=var_gamma, var_n=var_n)
        except ValueError:
            raise ValueError(f"--step {text!r}: expected constant:MU, mmse:VAR_D0,VAR_GAMMA,VAR_N or "
                             f"measured:FRACTION") from None
        return cls(kind)

    def sequence(self, iterations: int) -> np.ndarray:
        """mu^0..mu^(iterations-1) (the same for every k; per-harmonic scaling is separate).
        Measured steps have no sequence before the flight: :meth:`FourierILC.step_sizes`."""
        if self.kind == "measured":
            raise ValueError("measured step sizes come from the flight (FourierILC.step_sizes)")
        if self.kind == "constant":
            return np.full(iterations, self.value)
        if self.kind == "schedule":
            return np.minimum(1.0, 3.0 / (np.arange(iterations) + 1.0))
        return mmse_steps(self.var_d0, self.var_gamma, self.var_n, iterations)[0]


def mmse_steps(var_d0: float, var_gamma, var_n: float, iterations: int):
    """Eq. (32) with Var[Y] propagated by Eq. (27): returns (mu (iterations,), Var[Y^i]).
    ``var_gamma``: one variance, or one per iteration (the disturbance's change after each).

    Var[Y^0] = Var[D^0] + Var[N]; mu^i = (Var[Y^i] - Var[N]) / Var[Y^i];
    Var[Y^(i+1)] = (1 - mu)^2 (Var[Y^i] - Var[N]) + Var[Gamma^i] + mu^2 Var[N] + Var[N].
    """
    var_gamma = np.broadcast_to(np.asarray(var_gamma, dtype=float), (iterations,))
    var_y = np.empty(iterations + 1)
    mu = np.empty(iterations)
    var_y[0] = var_d0 + var_n
    for i in range(iterations):
        mu[i] = (var_y[i] - var_n) / var_y[i] if var_y[i] > 0 else 0.0
        var_y[i + 1] = (1 - mu[i]) ** 2 * (var_y[i] - var_n) + var_gamma[i] + mu[i] ** 2 * var_n + var_n
    return mu, var_y


# -- the learner ----------------------------------------------------------------------------------


@dataclass
class FourierILC:
    """The iteration-domain law (19) for one mission. Time is the mission's nominal phase (period
    ``period`` at lambda = 1); at speed lambda harmonic k is at k lambda 2 pi / period."""

    model: ClosedLoop
    order: int
    period: float
    n_inputs: int = 3
    step: StepSize = field(default_factory=StepSize)
    harmonic_gain: np.ndarray | None = None  #: optional per-harmonic factor on mu (N + 1,)
    speed: float = 1.0
    iteration: int = 0
    coefficients: np.ndarray | None = None  #: U, (N + 1, n_inputs) complex
    history: list = field(default_factory=list)  #: [(speed, U)] learnt at previous speeds

    def __post_init__(self) -> None:
        self._noise_estimates: list[np.ndarray] = []  #: Var[N_k] of one lap's coefficients, per iteration
        self._laps_averaged = 1
        self._first_power: np.ndarray | None = None  #: |Y_k|^2 at iteration 0, for measured steps
        self._changes: list[list[float]] = []  #: |G_k dU_k|^2 of each update since the recursion began
        if self.order < 0:
            raise ValueError(f"order must be >= 0, got {self.order}")
        if self.coefficients is None:
            self.coefficients = np.zeros((self.order + 1, self.n_inputs), dtype=complex)
        if self.harmonic_gain is None:
            self.harmonic_gain = np.ones(self.order + 1)

    def omega(self, k: int, speed: float | None = None) -> float:
        return k * (self.speed if speed is None else speed) * 2 * math.pi / self.period

    def correction(self, phase) -> np.ndarray:
        """u at nominal phase(s), (n, n_inputs)."""
        return synthesise(self.coefficients, phase, self.period)

    def step_size(self) -> float:
        """This iteration's mu (for measured steps: their mean over the harmonics, for display)."""
        if self.step.kind == "measured":
            return float(np.mean(self.step_sizes())) if self._first_power is not None else 1.0
        return float(self.step.sequence(self.iteration + 1)[self.iteration])

    def step_sizes(self, Y: np.ndarray | None = None) -> np.ndarray:
        """mu_k for this iteration (N + 1,), times the per-harmonic factors. ``Y``: the error
        coefficients about to be learnt from; at iteration 0 measured steps take Var[D0_k] +
        Var[N_k] from them. Measured steps are Eq. (32)'s sequence rerun with the noise as now
        measured, so an early, rough estimate of it does not stay in the recursion."""
        if self.step.kind != "measured":
            return self.step_size() * self.harmonic_gain
        if self._noise is None:
            raise ValueError("measured step sizes need measure_noise() on the iteration's laps first")
        if Y is not None and (self._first_power is None or self.iteration == 0):
            self._first_power, self._changes = np.sum(np.abs(Y) ** 2, axis=1), []  # (re)start: new speed or resumed
        if self._first_power is None:
            raise ValueError("measured steps need the first error coefficients")
        var_n = self._noise / self._laps_averaged
        changes = np.array(self._changes).reshape(-1, self.order + 1)
        mu = [mmse_steps(max(power - noise, 0.0), np.r_[self.step.value * changes[:, k], 0.0], noise,
                         len(changes) + 1)[0][-1]
              for k, (power, noise) in enumerate(zip(self._first_power, var_n))]
        schedule = StepSize("schedule").sequence(len(changes) + 1)[-1]
        return np.minimum(mu, schedule) * self.harmonic_gain

    def measure_noise(self, phase: np.ndarray, error: np.ndarray, lap: np.ndarray) -> None:
        """Var[N_k] of one lap's coefficients from the laps of one iteration (at least two; same
        correction, so they differ by noise alone), pooled with the earlier iterations'."""
        laps = np.unique(lap)
        if len(laps) < 2:
            raise ValueError("measuring the noise needs at least two laps per iteration")
        Y = np.array([analyse(phase[lap == i], error[lap == i], self.period, self.order) for i in laps])
        spread = np.sum(np.abs(Y - Y.mean(axis=0)) ** 2, axis=(0, 2)) / (len(laps) - 1)
        self._noise_estimates.append(spread)
        self._laps_averaged = len(laps)

    @property
    def _noise(self) -> np.ndarray | None:
        """Var[N_k] of one lap's coefficients, pooled over the iterations measured."""
        return np.mean(self._noise_estimates, axis=0) if self._noise_estimates else None

    def update(self, phase: np.ndarray, error: np.ndarray) -> np.ndarray:
        """One learning iteration from a lap's errors (n, p) at nominal phases (n,); returns Y.
        Measured steps need :meth:`measure_noise` on the same laps first."""
        Y = analyse(phase, error, self.period, self.order)
        mu = self.step_sizes(Y)
        self.apply(np.array([-mu[k] * (pseudo_inverse(self.model, self.omega(k)) @ Y[k])
                             for k in range(self.order + 1)]))
        return Y

    def apply(self, delta: np.ndarray) -> None:
        """An iteration's change of the coefficients (chosen here or by the constrained update)."""
        self.coefficients = self.coefficients + delta
        self.coefficients[0] = self.coefficients[0].real  # a constant shift is real
        if self.step.kind == "measured":
            self._changes.append([np.sum(np.abs(self.model.response(self.omega(k)) @ delta[k]) ** 2)
                                  for k in range(self.order + 1)])
        self.iteration += 1

    def adopt(self, other: "FourierILC") -> None:
        """Take the whole state of ``other``, a copy of this learner updated elsewhere (off the
        loop's thread), so that every holder of this object sees the update."""
        vars(self).update(vars(other))

    def change_speed(self, speed: float) -> None:
        """Predict U at the new speed (Eqs. (34)-(35); zeroth order with one past speed) and
        reset the iteration counter (Paper IV Sec. 4.3)."""
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be > 0, got {speed}")
        if speed == self.speed:
            return
        past = [(lam, U) for lam, U in self.history if lam != self.speed]
        new = np.zeros_like(self.coefficients)
        for k in range(self.order + 1):
            H2 = self.model.response(self.omega(k)) @ self.coefficients[k]
            H3 = H2
            if past:
                lam1, U1 = past[-1]
                rho = (speed - self.speed) / (self.speed - lam1)
                H1 = self.model.response(self.omega(k, lam1)) @ U1[k]
                H3 = H2 + rho * (H2 - H1)
            new[k] = pseudo_inverse(self.model, self.omega(k, speed)) @ H3
        new[0] = new[0].real
        self.history.append((self.speed, self.coefficients.copy()))
        self.speed, self.coefficients, self.iteration = speed, new, 0

    # -- persistence ------------------------------------------------------------------------

    def state(self) -> dict:
        def pack(U):
            return {"re": U.real.tolist(), "im": U.imag.tolist()}

        return {"order": self.order, "period": self.period, "speed": self.speed,
                "iteration": self.iteration, "coefficients": pack(self.coefficients),
                "history": [{"speed": lam, "coefficients": pack(U)} for lam, U in self.history]}

    def restore(self, state: dict) -> None:
        """Resume from :meth:`state` output; raises ValueError if it does not fit this learner."""
        def unpack(d):
            U = np.asarray(d["re"], dtype=float) + 1j * np.asarray(d["im"], dtype=float)
            if U.shape != self.coefficients.shape or not np.all(np.isfinite(U)):
                raise ValueError(f"coefficients of shape {U.shape} do not fit order {self.order} "
                                 f"with {self.n_inputs} inputs, or are not finite")
            return U

        if state["order"] != self.order or not math.isclose(state["period"], self.period, rel_tol=1e-9):
            raise ValueError(f"saved order {state['order']} / period {state['period']} differ from "
                             f"order {self.order} / period {self.period}")
        self.coefficients = unpack(state["coefficients"])
        self.history = [(float(h["speed"]), unpack(h["coefficients"])) for h in state["history"]]
        self.speed, self.iteration = float(state["speed"]), int(state["iteration"])
