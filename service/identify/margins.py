"""The attitude loop's stability margins on an identified model, and the settings derived from it.

One tilt axis, linearised about the hold (small angles, the outer position loop slow beside it):

- the core commands w_c = (theta_ref - theta_p) / h, h the look-ahead horizon
  (:func:`service.control.feedback.look_ahead_command`);
- theta_p, its projection, is the measured angle plus the commands of the last latency + rate_lag
  seconds: theta_p = theta_m + (1 - e^{-s(L + l)}) / s w_c (L the configured latency, l the
  configured rate_lag);
- the vehicle: theta = G(s) / s w_sp, G the identified rate loop (:class:`.fit.RateLoop`), and
  theta_m its measurement after the loop delay T;
- with rate setpoints w_sp is w_c after the command latency. With attitude setpoints the
  autopilot's P attitude loop (gain K, MC_*_P) turns the setpoint into w_sp = w_c + K (theta_b -
  theta): theta_b, the attitude the setpoint is built on, is projected to the setpoint's
  arrival, theta_b = theta_m + e^{-s l} (1 - e^{-sL}) / s w_c.

Breaking the loop at w_c gives the return ratio L(s) below, from which the gain margin (the
factor on L at its -180 deg crossing), the phase margin and the modulus margin (the least
distance of L(jw) from -1) follow. These are small-signal margins: they do not see saturation.
With the configured lags at the sum of the rate loop's and the motors' time constants (77 ms) the
``micro`` airframe has 27 dB of gain margin and yet limit-cycles at 5 rad/s after a large
manoeuvre saturates it, which is what the limit-cycle guard is for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .fit import Identification, RateLoop

FREQUENCIES = np.logspace(-1, 3.5, 20000)  #: [rad/s]
HORIZONS = np.round(np.arange(0.08, 0.2401, 0.01), 3)  #: candidates, from the default up to the guard's maximum
MIN_GAIN_MARGIN_DB = 6.0
MIN_MODULUS_MARGIN = 0.5
TURN_PER_DELAY = 0.4  #: [rad] (:func:`planned_rate_limit`)


@dataclass(frozen=True)
class Margins:
    gain_db: float  #: inf when the phase never reaches -180 deg
    phase_deg: float  #: inf when |L| never reaches 1
    modulus: float  #: min |1 + L(jw)|

    def holds(self) -> bool:
        return self.gain_db >= MIN_GAIN_MARGIN_DB and self.modulus >= MIN_MODULUS_MARGIN

    def __str__(self) -> str:
        return (f"gain margin {self.gain_db:.1f} dB, phase margin {self.phase_deg:.0f} deg, "
                f"modulus margin {self.modulus:.2f}")


def return_ratio(w: np.ndarray, loop: RateLoop, latency: float, rate_lag: float, horizon: float,
                 attitude_gain: float = 0.0) -> np.ndarray:
    """L(jw) of the module docstring; ``attitude_gain`` 0 for rate setpoints."""
    s = 1j * w
    wn, zeta, delay = loop.natural_freq, loop.damping, loop.delay
    G = wn * wn / (s * s + 2 * zeta * wn * s + wn * wn)
    projected = (1 - np.exp(-s * (latency + rate_lag))) / s
    base = np.exp(-s * rate_lag) * (1 - np.exp(-s * latency)) / s
    K = attitude_gain
    theta = (G / s) * (1 + K * base) / (1 + (K * G / s) * (1 - np.exp(-s * delay)))
    return (np.exp(-s * delay) * theta + projected) / horizon


def margins(loop: RateLoop, latency: float, rate_lag: float, horizon: float,
            attitude_gain: float = 0.0) -> Margins:
    L = return_ratio(FREQUENCIES, loop, latency, rate_lag, horizon, attitude_gain)
    magnitude = np.abs(L)
    # The -180 deg crossings: L crosses the negative real axis.
    crossings = np.flatnonzero((np.diff(np.sign(L.imag)) != 0) & (L.real[:-1] < 0))
    gain_db = min((-20 * math.log10(magnitude[i]) for i in crossings), default=math.inf)
    unity = np.flatnonzero(np.diff(np.sign(magnitude - 1)) != 0)
    phase_deg = min((math.degrees(np.angle(L[i])) % 360 - 180 for i in unity), default=math.inf)
    return Margins(gain_db, phase_deg, float(np.min(np.abs(1 + L))))


@dataclass(frozen=True)
class Settings:
    """What the identification sets: the ``[core]`` and ``[service]`` keys, and the margins
    they give on the identified model."""

    latency: float
    rate_lag: float
    thrust_lag: float
    horizon: float
    thrust_at_full: float
    rotor_drag: float
    body_drag: float
    omega_xy_max: float  #: [rad/s] the planner's body-rate limit (``[limits]``)
    margins: Margins

    def tables(self) -> dict[str, dict]:
        return {"service": {"thrust_at_full": round(float(self.thrust_at_full), 3)},
                "core": {"latency": round(float(self.latency), 4), "rate_lag": round(float(self.rate_lag), 4),
                         "thrust_lag": round(float(self.thrust_lag), 4), "horizon": float(self.horizon),
                         "rotor_drag": round(float(self.rotor_drag), 4), "body_drag": round(float(self.body_drag), 4)},
                "limits": {"omega_xy_max": round(float(self.omega_xy_max), 2)}}


def shortest_horizon(latency: float, rate_lag: float) -> float:
    """The shortest horizon that keeps 45 deg of phase margin were the projection to compensate
    none of the delay D = latency + rate_lag: the look-ahead closes the attitude loop as an
    integrator 1 / (h s) through e^{-sD}, whose phase margin is 90 deg - D / h rad, so h >= 4 D / pi.

    The projection is a Smith predictor, exact on the margins' model, so :func:`margins` credits
    it fully; on a vehicle the model misses, a loop faster than its delay is what breaks. On the
    ``heavy`` profile (D = 91 ms) the 80 ms horizon has 33 dB by :func:`margins`, yet a 4 m climb
    took 2.7x its first plan and held at 0.10 m/s RMS (and before the generator's tie-break of
    equal durations, a 2 m climb wobbled at 5 rad/s RMS and never arrived); 120 ms (this bound,
    116 ms, rounded up) arrived at 0.93-0.94x from both."""
    return 4 * (latency + rate_lag) / math.pi


def planned_rate_limit(latency: float, rate_lag: float) -> float:
    """The body rate [rad/s] to plan with: the vehicle turns through at most ``TURN_PER_DELAY``
    at the planned rate before the loop, D = latency + rate_lag later, can act on what it did.

    The plans' jerk bound is proportional to their rate limit (Paper II, Eq. (30)), and a
    time-optimal plan brakes at that jerk to its very end. On ``heavy`` (D = 91 ms) with 8 rad/s
    the braking tilt outlasted the stop by 50-100 ms: the vehicle reversed at 0.1 m/s and swung
    through the target, 0.050-0.065 m/s RMS over the 3 s after the arrival; with this bound,
    4.4 rad/s, 0.032-0.045 and an arrival at 1.05-1.06x the (longer) first plan instead of
    1.09-1.12x. 0.4 rad is 8 rad/s over the default airframe's 50 ms, where the defaults hold."""
    return TURN_PER_DELAY / (latency + rate_lag)


def derive(ident: Identification, attitude_gain: float = 0.0, omega_xy_max: float = math.inf) -> Settings:
    """The law's settings for the identified vehicle: the measured delay as ``latency``, each
    path's equivalent delay as its lag, and the shortest horizon from the default and from
    :func:`shortest_horizon` up whose margins hold (``MIN_GAIN_MARGIN_DB``,
    ``MIN_MODULUS_MARGIN``); the longest if none does. The measured drag is what the projection
    accounts for. The planner's rate limit is the configured ``omega_xy_max``, lowered to
    :func:`planned_rate_limit` if that is less."""
    loop = ident.rate_loop
    latency, rate_lag = ident.delay.value, loop.time_constant
    floor = min(shortest_horizon(latency, rate_lag), HORIZONS[-1])
    for horizon in HORIZONS[HORIZONS >= floor - 1e-9]:
        found = margins(loop, latency, rate_lag, float(horizon), attitude_gain)
        if found.holds():
            break
    return Settings(latency, rate_lag, ident.motor_tau.value, float(horizon),
                    ident.thrust_at_full.value, ident.rotor_drag.value, ident.body_drag.value,
                    min(omega_xy_max, planned_rate_limit(latency, rate_lag)), found)
