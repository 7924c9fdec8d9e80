"""The 2-D quadrotor of Paper I Sec. 2, non-dimensionalised as in Sec. 2.2.

The vehicle moves in a vertical plane: x horizontal, z up, pitch theta (positive tilts the thrust
towards +x). Inputs are the collective thrust and the pitch rate, Eqs. (1)-(5). In the
non-dimensional time t^ = omega t and lengths x^ = omega^2 x / g (Eqs. (6)-(8)) gravity is 1,
the rate bound is 1, and only the two thrust bounds remain (Eq. (12)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

@dataclass(frozen=True)
class Vehicle2D:
    """Paper I's parameters: mass-normalised thrust bounds [m/s^2], pitch-rate bound [rad/s].

    The defaults are Table 1's.
    """

    a_min: float = 1.0
    a_max: float = 20.0
    omega_max: float = 10.0
    g: float = 9.81

    def __post_init__(self) -> None:
        for name in ("a_min", "a_max", "omega_max", "g"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a positive number, got {value}")
        if self.a_min >= self.a_max:
            raise ValueError(f"a_min ({self.a_min}) must be below a_max ({self.a_max})")
        if self.a_max <= self.g:
            raise ValueError(f"a_max ({self.a_max}) must exceed g ({self.g}): the vehicle cannot hover")

    @property
    def thrust_bounds(self) -> tuple[float, float]:
        """u_T's bounds, Eq. (12): thrust over m g."""
        return self.a_min / self.g, self.a_max / self.g

    @property
    def time_unit(self) -> float:
        """Seconds per non-dimensional time unit, Eq. (6)."""
        return 1.0 / self.omega_max

    @property
    def length_unit(self) -> float:
        """Metres per non-dimensional length unit, Eqs. (7)-(8)."""
        return self.g / self.omega_max ** 2

    def to_nondim(self, state_si: np.ndarray) -> np.ndarray:
        """(x, xd, z, zd, theta) in m, m/s, rad to Eq. (9)'s non-dimensional state."""
        L, tu = self.length_unit, self.time_unit
        return np.asarray(state_si, float) / np.array([L, L / tu, L, L / tu, 1.0])

    def to_si(self, state: np.ndarray) -> np.ndarray:
        """The inverse of :meth:`to_nondim`, for one state or an array of them (last axis 5)."""
        L, tu = self.length_unit, self.time_unit
        return np.asarray(state, float) * np.array([L, L / tu, L, L / tu, 1.0])


@dataclass(frozen=True)
class Boundary:
    """A maneuver's end points in SI units: (x, xd, z, zd, theta) each, z up."""

    start: tuple[float, float, float, float, float]
    end: tuple[float, float, float, float, float]

    def __post_init__(self) -> None:
        for name in ("start", "end"):
            value = np.asarray(getattr(self, name), float)
            if value.shape != (5,):
                raise ValueError(f"{name} must be (x, xd, z, zd, theta), got {getattr(self, name)!r}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")

    @classmethod
    def rest_to_rest(cls, x: float, z: float) -> "Boundary":
        """From rest at the origin to rest at (x, z), level at both ends (Eqs. (33)-(35))."""
        return cls((0.0, 0.0, 0.0, 0.0, 0.0), (x, 0.0, z, 0.0, 0.0))

    def with_flips(self, flips: int) -> "Boundary":
        """The same end points, with ``flips`` more full turns of pitch at the end."""
        end = list(self.end)
        end[4] += 2 * math.pi * flips
        return Boundary(self.start, tuple(end))


def vertical_rest_to_rest_time(vehicle: Vehicle2D, z: float) -> float:
    """The closed-form minimum time of a vertical rest-to-rest move without a flip [s].

    Full thrust, then the least, with theta = 0 throughout: T = sqrt(2 z (a1 + a2) / (a1 a2)),
    a1 = a_max - g accelerating and a2 = g - a_min decelerating (upwards; swapped downwards).
    """
    a_up, a_down = vehicle.a_max - vehicle.g, vehicle.g - vehicle.a_min
    return math.sqrt(2 * abs(z) * (a_up + a_down) / (a_up * a_down))

