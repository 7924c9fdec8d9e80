"""The models fitted to an identification flight (:class:`.excitation.Recording`), by least
squares with 95 % confidence intervals.

Everything is on the estimates' receive-time axis. A command sent at s reaches the vehicle after
the command latency; the estimate received at r describes the vehicle the estimate latency
earlier. On that axis the vehicle responds to a command after their sum, the loop ``delay``,
which is the core's ``latency``.

1. **Rate loop**, roll and pitch together: measured rate = e^{-sT} wn^2 / (s^2 + 2 zeta wn s +
   wn^2) times the commanded rate. An autopilot's P rate loop through first-order motors is
   exactly this, with tau_r = 2 zeta / wn (its time constant) and tau_m = 1 / (2 zeta wn) (the
   motors'). Its equivalent delay, the first moment of the impulse response, is 2 zeta / wn: the
   core's ``rate_lag``.
2. **Translation**: d/dt v = f b3 - g e3 - k_r v_rel,perp - c_b |v_rel| v_rel, v_rel = v - wind,
   with f = thrust_at_full times the normalised thrust sent, through a first-order motor lag
   tau_m after the same delay; b3 the measured thrust axis; k_r the linear (rotor) drag on the
   air-relative velocity across the rotor axis, c_b the quadratic (body) drag per mass, the wind
   horizontal and constant. Fitted on velocity: the model integrated over 0.5 s windows from the
   window's own (least-squares) initial velocity, so neither noise differentiation nor drift
   enters. tau_m is the core's ``thrust_lag``, g / thrust_at_full the hover thrust.

The confidence intervals come from the Jacobian at the optimum and the residuals, cluster-robust
over 0.5 s stretches: the residuals are correlated in time (gusts, the rate loop's own
response), and the plain least-squares covariance, which takes them as independent, gave the
linear drag 0.23 ± 0.02 /s where the truth was 0.30.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm
from scipy.optimize import least_squares
from scipy.signal import lfilter

from protocol.frames import GRAVITY
from .excitation import Recording

WINDOW = 0.5  #: [s] of the velocity fit's windows (shorter: less of each gust enters)
RATE_STEP = 0.001  #: [s] simulation step of the rate model
TRANSLATION_STEP = 0.002  #: [s] of the translation model


@dataclass(frozen=True)
class Fitted:
    value: float
    ci95: float  #: half-width of the 95 % confidence interval

    def __str__(self) -> str:
        return f"{self.value:.4g} ± {self.ci95:.2g}"


@dataclass(frozen=True)
class RateLoop:
    """w / w_cmd = e^{-s delay} wn^2 / (s^2 + 2 zeta wn s + wn^2)."""

    delay: float  #: [s]
    natural_freq: float  #: wn [rad/s]
    damping: float  #: zeta

    @property
    def time_constant(self) -> float:
        """tau_r = 2 zeta / wn [s], also the equivalent delay of the loop's lag (``rate_lag``)."""
        return 2 * self.damping / self.natural_freq

    @property
    def motor_tau(self) -> float:
        """tau_m = 1 / (2 zeta wn) [s], the motor lag the rate loop's second pole implies."""
        return 1 / (2 * self.damping * self.natural_freq)


@dataclass(frozen=True)
class Identification:
    """What :func:`identify` found; each ``Fitted`` with its 95 % interval."""

    delay: Fitted  #: [s] the loop latency (the core's ``latency``)
    natural_freq: Fitted  #: [rad/s]
    damping: Fitted
    thrust_at_full: Fitted  #: [m/s^2] mass-normalised thrust at normalised thrust 1
    motor_tau: Fitted  #: [s] the thrust path's lag (the core's ``thrust_lag``)
    rotor_drag: Fitted  #: k_r [1/s]
    body_drag: Fitted  #: c_b [1/m]
    wind: tuple[float, float]  #: [m/s] z-up world x, y
    rate_residual_rms: float  #: [rad/s]
    velocity_residual_rms: float  #: [m/s]
    samples: int
    duration: float  #: [s] of recording
    #: the models' predictions at the samples, for the plot: roll and pitch rates (one row per
    #: sample), and the velocities of the samples the translation fit used (its last rows)
    predicted_rates: np.ndarray | None = field(repr=False, compare=False, default=None)
    predicted_velocity: np.ndarray | None = field(repr=False, compare=False, default=None)

    @property
    def rate_loop(self) -> RateLoop:
        return RateLoop(self.delay.value, self.natural_freq.value, self.damping.value)

    @property
    def hover_thrust(self) -> float:
        """The normalised thrust that hovers (level, still air)."""
        return GRAVITY / self.thrust_at_full.value


def _intervals(result, clusters: np.ndarray, extra_dof: int = 0) -> np.ndarray:
    """95 % half-widths from the Jacobian at the optimum, with the cluster-robust (sandwich)
    covariance: ``clusters`` labels each residual with its stretch of time (a 0.5 s window), so
    residuals correlated within a stretch, as a gust makes them, count as one piece of evidence
    there, not as many. ``extra_dof``: parameters eliminated inside the residual, such as the
    windows' initial velocities."""
    J, r = result.jac, result.fun
    bread = np.linalg.pinv(J.T @ J)
    scores = np.zeros((int(clusters.max()) + 1, J.shape[1]))
    np.add.at(scores, clusters, J * r[:, None])
    groups = len(np.unique(clusters))
    n, k = len(r), J.shape[1] + extra_dof
    # The small-sample factor of the cluster-robust estimator (G/(G-1)) (n-1)/(n-k).
    correction = groups / max(groups - 1, 1) * (n - 1) / max(n - k, 1)
    cov = bread @ (scores.T @ scores) @ bread * correction
    return 1.96 * np.sqrt(np.maximum(np.diag(cov), 0.0))


def _held(times: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Zero-order hold of ``values`` (rows at ``times``) on ``grid`` (the first row before)."""
    index = np.clip(np.searchsorted(times, grid, side="right") - 1, 0, len(times) - 1)
    return values[index]


def _second_order(u: np.ndarray, wn: float, zeta: float, dt: float) -> np.ndarray:
    """Response from rest of wn^2 / (s^2 + 2 zeta wn s + wn^2) to ``u`` held over each step
    (exact discretisation), columnwise."""
    A = np.array([[0.0, 1.0], [-wn * wn, -2 * zeta * wn]])
    M = expm(np.block([[A, np.array([[0.0], [wn * wn]])], [np.zeros((1, 3))]]) * dt)
    Ad, Bd = M[:2, :2], M[:2, 2]
    # y[k+1] = c (zI - Ad)^-1 Bd u[k] with c = (1, 0), as a difference equation.
    den = np.array([1.0, -np.trace(Ad), np.linalg.det(Ad)])
    num = np.array([0.0, Bd[0], Ad[0, 1] * Bd[1] - Ad[1, 1] * Bd[0]])
    return lfilter(num, den, u, axis=0)


def _first_order(u: np.ndarray, tau: float, dt: float) -> np.ndarray:
    """First-order lag ``tau`` of ``u`` held over each step, starting at u[0] (steady)."""
    a = math.exp(-dt / tau)
    y, _ = lfilter([0.0, 1 - a], [1.0, -a], u, zi=[a * u[0]])
    return y


def fit_rate_loop(rec: Recording) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """(delay, wn, zeta), their 95 % half-widths, the residual RMS, and the model's prediction
    of the measured roll and pitch rates."""
    cmd, smp = rec.commands, rec.samples
    grid = np.arange(cmd[0, 0], smp[-1, 0] + RATE_STEP, RATE_STEP)
    commanded = _held(cmd[:, 0], cmd[:, 1:3], grid)
    measured_t, measured = smp[:, 0], smp[:, 10:12]
    use = measured_t > cmd[0, 0] + 0.2

    def predict(x):
        delay, wn, zeta = x
        y = _second_order(commanded, wn, zeta, RATE_STEP)
        return np.column_stack([np.interp(measured_t - delay, grid, y[:, i]) for i in range(2)])

    def residual(x):
        return (predict(x)[use] - measured[use]).ravel()

    best = None
    for delay in (0.01, 0.04, 0.08):
        for wn in (15.0, 40.0, 100.0):
            result = least_squares(residual, [delay, wn, 0.6], bounds=([0.0, 2.0, 0.05], [0.25, 400.0, 3.0]),
                                   x_scale=[0.01, 10.0, 0.1])
            if best is None or result.cost < best.cost:
                best = result
    rms = float(np.sqrt(np.mean(best.fun ** 2)))
    blocks = np.floor((measured_t[use] - measured_t[use][0]) / WINDOW).astype(int)
    return best.x, _intervals(best, np.repeat(blocks, 2)), rms, predict(best.x)


def fit_translation(rec: Recording, delay: float, g: float = GRAVITY):
    """(thrust_at_full, tau_m, k_r, c_b, wind x, wind y), their 95 % half-widths, the residual RMS
    [m/s], and the model's velocity (each window from its fitted start) at the samples."""
    cmd, smp = rec.commands, rec.samples
    t_s = smp[:, 0]
    grid = np.arange(cmd[0, 0], t_s[-1] + TRANSLATION_STEP, TRANSLATION_STEP)
    u = _held(cmd[:, 0], rec.u, grid)
    axis = np.column_stack([np.interp(grid, t_s, smp[:, 7 + i]) for i in range(3)])
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    vel = np.column_stack([np.interp(grid, t_s, smp[:, 4 + i]) for i in range(3)])
    use = t_s > cmd[0, 0] + delay + 0.2
    window = np.floor((t_s[use] - t_s[use][0]) / WINDOW).astype(int)
    windows = int(window.max()) + 1
    counts = np.bincount(window, minlength=windows)[:, None]
    measured = smp[use, 4:7]

    def model_velocity(x):
        thrust_at_full, tau, k, c, wx, wy = x
        f = thrust_at_full * np.interp(grid - delay, grid, _first_order(u, tau, TRANSLATION_STEP))
        rel = vel - np.array([wx, wy, 0.0])
        along = np.sum(rel * axis, axis=1, keepdims=True)
        acc = f[:, None] * axis - k * (rel - along * axis) - c * np.linalg.norm(rel, axis=1, keepdims=True) * rel
        acc[:, 2] -= g
        integral = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (acc[1:] + acc[:-1]) * TRANSLATION_STEP, axis=0)])
        at_samples = np.column_stack([np.interp(t_s[use], grid, integral[:, i]) for i in range(3)])
        offset = np.zeros((windows, 3))  # each window's initial velocity, by least squares
        np.add.at(offset, window, measured - at_samples)
        return at_samples + (offset / np.maximum(counts, 1))[window]

    def residual(x):
        return (model_velocity(x) - measured).ravel()

    hovering = np.mean(rec.u[: max(1, len(rec.u) // 20)])
    x0 = [g / max(hovering, 1e-3), 0.05, 0.2, 0.02, 0.0, 0.0]
    result = least_squares(residual, x0, bounds=([1.0, 0.002, 0.0, 0.0, -20.0, -20.0],
                                                 [500.0, 0.5, 5.0, 5.0, 20.0, 20.0]),
                           x_scale=[1.0, 0.01, 0.05, 0.01, 0.1, 0.1])
    rms = float(np.sqrt(np.mean(result.fun ** 2)))
    return result.x, _intervals(result, np.repeat(window, 3), extra_dof=3 * windows), rms, model_velocity(result.x)


def identify(rec: Recording) -> Identification:
    """Both fits (module docstring) on one recording."""
    if len(rec.sample_rows) < 100 or len(rec.command_rows) < 100:
        raise ValueError(f"too short a recording to identify: {len(rec.sample_rows)} estimates, "
                         f"{len(rec.command_rows)} commands")
    (delay, wn, zeta), rate_ci, rate_rms, rates = fit_rate_loop(rec)
    x, ci, vel_rms, velocity = fit_translation(rec, delay)
    smp = rec.samples
    return Identification(
        delay=Fitted(delay, rate_ci[0]), natural_freq=Fitted(wn, rate_ci[1]), damping=Fitted(zeta, rate_ci[2]),
        thrust_at_full=Fitted(x[0], ci[0]), motor_tau=Fitted(x[1], ci[1]), rotor_drag=Fitted(x[2], ci[2]),
        body_drag=Fitted(x[3], ci[3]), wind=(float(x[4]), float(x[5])), rate_residual_rms=rate_rms,
        velocity_residual_rms=vel_rms, samples=len(smp), duration=float(smp[-1, 0] - smp[0, 0]),
        predicted_rates=rates, predicted_velocity=velocity)
