"""Per-segment time scaling (issue 16): where even the constrained update leaves the lap's
command beyond the thrust limit, the reference slows down there, and only there.

Paper IV Sec. 3.4 scales a whole maneuver's time by lambda. Here the reference is flown at a
phase phi(t) with dphi/dt = lambda w(phi), where w is a smooth periodic factor in [floor, 1] on
the lap's nominal phase (w = 1 everywhere is Paper IV's uniform scaling). By the chain rule, with
r', r'', r''' the derivatives in nominal phase,

    v = lambda w r',   a = lambda^2 (w^2 r'' + w w' r'),
    j = lambda^3 w (w^2 r''' + 3 w w' r'' + (w'^2 + w w'') r'),

and the lap takes T(w) = int_0^T dphi / (lambda w(phi)).

Retiming (:meth:`Warp.retimed`), after each constrained update, from the command it predicts
along the lap: the command's acceleration a scales roughly as w^2, so where
|a + g e_z| exceeds the limit, the factor s solving |s a + g e_z| = thrust_max (1 - margin)
gives the slowing sqrt(s) there. Each update moves w by at most ``step`` (a fraction) down, or
``recover`` up where the command has room, so the learner follows the change. The result is
spread by a periodic minimum filter and a smoothing window of the same half-width, which keeps
it at or below what each point needs (the window's weights sum to one over values that are each
at most the point's own), and keeps w' small: the slowing's own deceleration along the path
also costs thrust.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from protocol.frames import GRAVITY


@dataclass(frozen=True)
class Retiming:
    """How the lap's timing may give (module docstring)."""

    floor: float = 0.6  #: the slowest factor w anywhere on the lap
    step: float = 0.02  #: the most w falls at a point per update (a fraction)
    recover: float = 0.0  #: the most w grows per update where the command has room
    spread: float = 0.1  #: fraction of the lap either side over which a slowing is spread
    trigger: float = 0.01  #: retime after a lap that was at the thrust cap more than this share of it

    def __post_init__(self) -> None:
        if not (0 < self.floor <= 1 and 0 < self.step < 1 and 0 <= self.recover < 1 and 0 < self.spread < 0.5
                and 0 <= self.trigger < 1):
            raise ValueError(f"retiming needs floor in (0, 1], step in (0, 1), recover in [0, 1) and "
                             f"spread in (0, 0.5) and trigger in [0, 1), got {self}")


class Warp:
    """w(phi) on ``samples`` points of the nominal lap [0, period), evaluated with its phase
    derivatives by trigonometric interpolation (so w, w' and w'' are one smooth function's)."""

    def __init__(self, period: float, w: np.ndarray | int = 200):
        self.period = period
        self.w = np.ones(w) if isinstance(w, int) else np.asarray(w, dtype=float)
        n = len(self.w)
        coefficients = np.fft.rfft(self.w) / n
        coefficients[1:(n + 1) // 2] *= 2  # w = Re sum_k c_k exp(j k W phi), one-sided
        self._coefficients = coefficients
        self._frequency = 2j * np.pi * np.arange(len(coefficients)) / period

    def at(self, phase) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """w, w' [1/s] and w'' [1/s^2] at nominal phase(s) [s]."""
        rotation = np.exp(np.multiply.outer(np.asarray(phase, dtype=float), self._frequency)) * self._coefficients
        return tuple(np.real(rotation @ self._frequency**order) for order in (0, 1, 2))

    def lap_time(self, speed: float) -> float:
        """[s] one lap at speed factor ``speed``."""
        return float(np.mean(1.0 / self.w) * self.period / speed)

    def reference(self, phase, speed: float, vel, acc, jerk) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference's velocity, acceleration and jerk in time (module docstring) from its
        derivatives in nominal phase (each (n, 3)) at ``phase`` (n,)."""
        return warped(self.at(phase), speed, vel, acc, jerk)

    def retimed(self, acceleration: np.ndarray, thrust_max: float, settings: Retiming) -> "Warp":
        """The warp for the next iteration, from the command's acceleration (n, 3) z-up
        predicted at this warp's points, against the limit ``thrust_max`` (margin included)."""
        if not thrust_max > GRAVITY:
            raise ValueError(f"a thrust limit of {thrust_max} m/s^2 leaves no room above hover")
        a = np.asarray(acceleration, dtype=float)
        squared, vertical = np.sum(a * a, axis=1), a[:, 2] * GRAVITY
        # |s a + g e_z| = thrust_max: |a|^2 s^2 + 2 g a_z s + g^2 - thrust_max^2 = 0, the root s > 0
        s = (-vertical + np.sqrt(vertical**2 + squared * (thrust_max**2 - GRAVITY**2))) / np.maximum(squared, 1e-12)
        factor = np.clip(np.sqrt(s), 1.0 - settings.step, 1.0 + settings.recover)
        wanted = np.clip(self.w * factor, settings.floor, 1.0)
        half = max(1, int(round(settings.spread * len(wanted))))
        lowest = np.lib.stride_tricks.sliding_window_view(np.pad(wanted, half, mode="wrap"),
                                                          2 * half + 1).min(axis=1)
        kernel = np.hanning(2 * half + 3)[1:-1]
        kernel /= kernel.sum()
        return Warp(self.period, np.convolve(np.pad(lowest, half, mode="wrap"), kernel, mode="valid"))


def warped(factor, speed: float, vel, acc, jerk) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The chain rule of the module docstring, from w, w' and w'' (:meth:`Warp.at`, each (n,))."""
    w, dw, d2w = (x[:, None] for x in factor)
    return (speed * w * vel, speed**2 * (w * w * acc + w * dw * vel),
            speed**3 * w * (w * w * jerk + 3 * w * dw * acc + (dw * dw + w * d2w) * vel))
