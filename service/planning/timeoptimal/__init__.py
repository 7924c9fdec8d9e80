"""Time-optimal maneuvers of the 2-D quadrotor, certified by the minimum principle (Paper I).

:func:`solve` needs no user guess: for each candidate number of flips it runs the direct method
(:mod:`.direct`), reads the switching structure off it, extracts the costates by least squares
and refines the boundary value problem of the minimum principle (:mod:`.pmp`); the fastest
certified maneuver is kept. A maneuver whose certificate fails is returned with
``certified = False`` and its residuals, never as an optimum.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from . import pmp
from .direct import DirectSolution, SolverUnavailable, solve_direct
from .model import Boundary, Vehicle2D, vertical_rest_to_rest_time

REPAIRS = 4  #: rounds of structure repair after the first refinement

__all__ = ["Boundary", "Maneuver", "SolverUnavailable", "Vehicle2D", "solve", "vertical_rest_to_rest_time"]


@dataclass(frozen=True)
class Arc:
    """One rate arc in seconds."""

    kind: str  #: "+1", "-1", "singular" or "steady" (singular at constant pitch)
    start: float
    end: float


@dataclass(frozen=True)
class Maneuver:
    """A minimum-time maneuver (or the best candidate, when none is certified)."""

    vehicle: Vehicle2D
    boundary: Boundary
    flips: int  #: full turns added to the end pitch
    duration: float  #: [s]
    certified: bool
    certificate: pmp.Certificate
    switching: pmp.Switching  #: non-dimensional
    costates: np.ndarray  #: c of Eq. (17), non-dimensional
    phi_r0: float  #: Phi_R(0)
    direct_duration: float  #: [s] the direct method's, on its grid
    compute_s: float
    #: (flips, duration [s], certified) of every start tried; certified None: its direct
    #: solution (the duration given) was slower than a certified maneuver, so it was not refined
    candidates: tuple

    @property
    def arcs(self) -> list[Arc]:
        names = {pmp.RateArc.POSITIVE: "+1", pmp.RateArc.NEGATIVE: "-1", pmp.RateArc.SINGULAR: "singular",
                 pmp.RateArc.STEADY: "steady"}
        tu = self.vehicle.time_unit
        edges = self.switching.arc_edges * tu
        return [Arc(names[a], float(s), float(e)) for a, s, e in zip(self.switching.arcs, edges[:-1], edges[1:])
                if e > s]

    @property
    def thrust_switches(self) -> list[float]:
        """[s]"""
        return [float(t) * self.vehicle.time_unit for t in self.switching.thrust_switches]

    @property
    def thrust_starts_high(self) -> bool:
        return self.switching.thrust_high_first

    def samples(self, dt: float | None = None) -> dict:
        """The maneuver in SI units every ``dt`` seconds (at least twice per piece between
        switches; 40 points per piece without ``dt``): time, state, inputs, switching functions,
        Hamiltonian."""
        v = self.vehicle
        s = pmp.sample(self.switching, self.costates, v.to_nondim(self.boundary.start), v,
                       dt=None if dt is None else dt / v.time_unit)
        si = v.to_si(s.states)
        return {"t": s.t * v.time_unit, "x": si[:, 0], "xd": si[:, 1], "z": si[:, 2], "zd": si[:, 3],
                "theta": si[:, 4], "rate": s.rate * v.omega_max, "thrust": s.thrust * v.g,
                "phi_r": s.phi_r, "phi_t": s.phi_t, "hamiltonian": s.hamiltonian}

    def summary(self) -> dict:
        """The JSON of ``skylap optimal``."""
        return {"duration": self.duration, "certified": self.certified, "flips": self.flips,
                "residuals": self.certificate.as_dict(), "failed_checks": self.certificate.failures,
                "tolerances": dict(pmp.Certificate.TOLERANCE),
                "rate_arcs": [{"kind": a.kind, "start": a.start, "end": a.end} for a in self.arcs],
                "thrust_starts": "max" if self.thrust_starts_high else "min",
                "thrust_switches": self.thrust_switches,
                "costates": {"c": [float(x) for x in self.costates], "phi_r0": self.phi_r0},
                "direct_duration": self.direct_duration, "compute_s": self.compute_s,
                "candidates": [{"flips": f, "duration": d, "certified": c} for f, d, c in self.candidates]}


def _mirror_symmetric(boundary: Boundary) -> bool:
    """x -> -x maps the problem onto itself, so +N and -N flips are mirror images."""
    (x0, xd0, _, _, th0), (x1, xd1, _, _, th1) = boundary.start, boundary.end
    return x0 == x1 and xd0 == 0 and xd1 == 0 and th0 == 0 and th1 == 0


def _refined(vehicle: Vehicle2D, boundary: Boundary, flips: int, direct: DirectSolution) -> Maneuver:
    """Steps 2-4 on one direct solution, with rounds of structure repair until certified."""
    start = vehicle.to_nondim(boundary.start)
    end = vehicle.to_nondim(boundary.end)

    def attempt(structure: pmp.Switching, c: np.ndarray) -> tuple[pmp.Certificate, pmp.Switching, np.ndarray]:
        switching, costates = pmp.refine(structure, c, start, end, vehicle)
        return pmp.certify(switching, costates, start, end, vehicle), switching, costates

    switching = pmp.read_structure(direct, vehicle)
    c, _ = pmp.extract_costates(switching.arcs, pmp.grid_view(direct, switching, vehicle))
    certificate, switching, c = attempt(switching, c)
    for _ in range(REPAIRS):
        tried = [] if certificate.certified else [attempt(s, c) for s in pmp.repairs(switching, c, start, vehicle)]
        if not tried:
            break
        certificate, switching, c = min(tried, key=lambda entry: (not entry[0].certified, entry[0].total))
    while True:  # drop dispensable arcs: from a certified maneuver, or towards one
        simpler = (attempt(s, c) for s in pmp.simplifications(switching))
        if certificate.certified:
            found = next((entry for entry in simpler if entry[0].certified), None)
        else:  # the read structure can hold arcs of no length (near a merge of two arcs)
            found = min(simpler, key=lambda entry: (not entry[0].certified, entry[0].total), default=None)
            if found is not None and not found[0].certified and found[0].total >= certificate.total:
                found = None
        if found is None:
            break
        certificate, switching, c = found
    phi0 = pmp.phi_r_start(switching.arcs, pmp.propagate(switching, c, start, vehicle).view, c)
    return Maneuver(vehicle, boundary, flips, switching.duration * vehicle.time_unit, certificate.certified,
                    certificate, switching, c, float(phi0), direct.duration * vehicle.time_unit, 0.0, ())


SLOWER = 1.01  #: a start whose direct solution is this much slower than a certified one is not refined


def solve(vehicle: Vehicle2D, boundary: Boundary, flips: int | None = None) -> Maneuver:
    """The minimum-time maneuver between ``boundary``'s states.

    Without ``flips`` the direct method starts from 0, +1 and -1 extra turns of the end pitch
    (only +1 of the two when the problem is mirror-symmetric); they are refined fastest first,
    and a start whose direct solution is slower than a certified maneuver by more than 1 % is
    not refined. With ``flips`` only that one is tried.
    """
    began = time.perf_counter()
    if flips is None:
        tried = (0, 1) if _mirror_symmetric(boundary) else (0, 1, -1)
    else:
        tried = (flips,)
    starts = sorted(((n, solve_direct(vehicle, vehicle.to_nondim(boundary.start),
                                      vehicle.to_nondim(boundary.with_flips(n).end))) for n in tried),
                    key=lambda entry: entry[1].duration)
    results, candidates = [], []
    for n, direct in starts:
        best = min((m.duration for m in results if m.certified), default=math.inf)
        if direct.duration * vehicle.time_unit > SLOWER * best:
            candidates.append((n, direct.duration * vehicle.time_unit, None))
            continue
        results.append(_refined(vehicle, boundary.with_flips(n), n, direct))
        candidates.append((n, results[-1].duration, results[-1].certified))
    certified = [m for m in results if m.certified]
    best = min(certified or results, key=lambda m: m.duration)
    return replace(best, compute_s=time.perf_counter() - began, candidates=tuple(candidates))


def sweep(vehicle: Vehicle2D, direction: str, to_max: float, step: float, progress=None) -> list[Maneuver]:
    """Rest-to-rest maneuvers of ``step``, 2 ``step``, ... up to ``to_max`` metres, straight up
    (``vertical``) or across (``horizontal``): Paper I Figs. 2 and 5."""
    if direction not in ("vertical", "horizontal"):
        raise ValueError(f"sweep direction must be vertical or horizontal, got {direction!r}")
    if not (math.isfinite(step) and math.isfinite(to_max) and 0 < step <= to_max):
        raise ValueError(f"need 0 < step <= to_max, got step {step}, to_max {to_max}")
    distances = step * np.arange(1, int(math.floor(to_max / step + 1e-9)) + 1)
    out = []
    for i, d in enumerate(distances):
        x, z = (0.0, float(d)) if direction == "vertical" else (float(d), 0.0)
        out.append(solve(vehicle, Boundary.rest_to_rest(x, z)))
        if progress is not None:
            progress(i + 1, len(distances), out[-1])
    return out


def signature(maneuver: Maneuver) -> str:
    """The switching structure in words: flips, rate arcs, thrust levels."""
    levels = ["max" if maneuver.thrust_starts_high else "min"]
    for _ in maneuver.thrust_switches:
        levels.append("min" if levels[-1] == "max" else "max")
    return f"flips {maneuver.flips:+d}; rate {'/'.join(a.kind for a in maneuver.arcs)}; thrust {'/'.join(levels)}"


def structure_changes(maneuvers: list[Maneuver]) -> list[tuple[float, str, str]]:
    """Where a sweep's structure changes: (first distance of the new structure [m], before, after)."""
    out = []
    for previous, current in zip(maneuvers[:-1], maneuvers[1:]):
        before, after = signature(previous), signature(current)
        if before != after:
            end = np.asarray(current.boundary.end)
            out.append((float(math.hypot(end[0], end[2])), before, after))
    return out
