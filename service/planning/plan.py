"""A plan of the 3-D generator (Paper II Sec. 5.3) and its compiled samplers.

A :class:`Plan` holds the solver's arrays: per axis the initial state relative to the target and
the seven constant-jerk pieces of Sec. 5.1, in the planning frame (the z-up world turned by the
frame yaw). The samplers and the verifier (:mod:`.inputs`) read the arrays directly; the named
per-axis views are built when first asked for.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from .jit import njit

from .axis import AccelBound, AxisProfile, _sample
from .decoupling import AxisLimits, DecouplingParams, JerkBound, VehicleLimits


@dataclass(frozen=True, eq=False)
class Plan:
    """A feasible plan to rest at ``target`` (z-up world): three axes in the planning frame.

    It holds the solver's arrays, which the compiled samplers and the verifier read directly;
    the named views (:attr:`axes`, :attr:`axis_limits`) are built when first asked for.
    """

    target: np.ndarray
    frame_yaw: float
    initial: np.ndarray  #: (3, 3): per axis (p, v, a) relative to the target, planning frame
    durations: np.ndarray  #: (3, 7): the seven pieces of each axis (:data:`axis.PIECES`)
    piece_jerks: np.ndarray  #: (3, 7)
    bounds: np.ndarray  #: (3, 6): per axis the lower and upper AccelBound (start, steady, ramp)
    jerk_bounds: np.ndarray  #: (3,)
    params: DecouplingParams
    limits: VehicleLimits
    jerk_bound: JerkBound
    compute_s: float = 0.0
    evaluations: int = 0
    #: ``jerk_bounds``' vertical jerk was raised to what this plan's own horizontal peak allows
    #: (``peak``: :mod:`.decoupling`, "the plan's own cap")
    vertical_raised: bool = False

    @cached_property
    def duration(self) -> float:
        """t_f of Eq. (63)."""
        return max(sum(row) for row in self.durations.tolist())

    @property
    def jerks(self) -> tuple[float, float, float]:
        return tuple(self.jerk_bounds.tolist())

    @property
    def pieces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The arrays of the compiled samplers: initial states, durations, jerks."""
        return self.initial, self.durations, self.piece_jerks

    @cached_property
    def axes(self) -> tuple[AxisProfile, AxisProfile, AxisProfile]:
        initial, dur, jrk = self.initial.tolist(), self.durations.tolist(), self.piece_jerks.tolist()
        return tuple(AxisProfile(*initial[i], 1 if jrk[i][0] > 0 else -1 if jrk[i][0] < 0 else 0,
                                 tuple(dur[i]), tuple(jrk[i])) for i in range(3))

    @cached_property
    def axis_limits(self) -> tuple[AxisLimits, AxisLimits, AxisLimits]:
        bounds, jerks = self.bounds.tolist(), self.jerk_bounds.tolist()
        return tuple(AxisLimits(jerks[i], AccelBound(*bounds[i][0:3]), AccelBound(*bounds[i][3:6]))
                     for i in range(3))

    @cached_property
    def speed_bound(self) -> float:
        """An upper bound on the speed ||v(t)|| over the plan [m/s]: the norm of the per-axis
        peaks (a rotation about the vertical keeps the norm, so the planning frame's axes serve)."""
        return float(np.sqrt(np.sum(peak_speeds(*self.pieces) ** 2)))

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Exact (pos, vel, acc, jerk), each (n, 3), in the z-up world frame."""
        out = sample_world(*self.pieces, self.frame_yaw, self.target,
                           np.atleast_1d(np.asarray(t, dtype=float)).ravel())
        return out[0], out[1], out[2], out[3]


@njit(cache=True, nogil=True)
def sample_axes(initial, durations, jerks, t):
    """(p, v, a, j) of the three axes at times ``t`` in the planning frame: (4, n, 3)."""
    out = np.empty((4, t.size, 3))
    for i in range(3):
        out[:, :, i] = _sample(initial[i, 0], initial[i, 1], initial[i, 2], durations[i], jerks[i], t)
    return out


@njit(cache=True, nogil=True)
def sample_world(initial, durations, jerks, frame_yaw, target, t):
    """(p, v, a, j) of a plan at times ``t`` in the z-up world: the planning frame turned by
    ``frame_yaw`` about the vertical, positions about ``target``. (4, n, 3)."""
    out = sample_axes(initial, durations, jerks, t)
    c, s = np.cos(frame_yaw), np.sin(frame_yaw)
    world = np.empty_like(out)
    for k in range(4):
        world[k, :, 0] = c * out[k, :, 0] - s * out[k, :, 1]
        world[k, :, 1] = s * out[k, :, 0] + c * out[k, :, 1]
        world[k, :, 2] = out[k, :, 2]
    world[0] += target
    return world


@njit(cache=True, nogil=True)
def peak_speeds(initial, durations, jerks):
    """max_t |v_i(t)| of each axis: on a constant-jerk piece the velocity is quadratic, so its
    extremes are at the piece's ends or where the acceleration crosses zero. (3,)"""
    peaks = np.zeros(3)
    for i in range(3):
        v, a = initial[i, 1], initial[i, 2]
        peak = abs(v)
        for k in range(durations.shape[1]):
            d, j = durations[i, k], jerks[i, k]
            if j != 0.0 and 0.0 < -a / j < d:
                tau = -a / j
                peak = max(peak, abs(v + a * tau + 0.5 * j * tau * tau))
            v, a = v + a * d + 0.5 * j * d * d, a + j * d
            peak = max(peak, abs(v))
        peaks[i] = peak
    return peaks
