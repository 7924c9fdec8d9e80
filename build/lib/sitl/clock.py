"""Pacing simulated time against the wall clock, with a bounded catch-up after a stall.

Pure: :meth:`RealtimeClock.target` takes the wall time and the simulation time and returns the
simulation time to step to, so the SITL's real-time loop and the tests share one rule.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class RealtimeClock:
    """Simulation time = ``speed`` x wall time since start, minus the time given up in stalls.

    When the simulation falls more than ``max_lag`` behind (the process was descheduled, the
    machine is loaded), it does not race to catch up, which would flood the links with a burst of
    telemetry; it gives up the deficit beyond ``resume_lag`` and carries on at ``speed`` from there.
    """

    speed: float = 1.0
    max_lag: float = 0.1  #: [s of simulation] behind before the clock slips
    resume_lag: float = 0.02  #: [s] still to catch up after a slip
    overruns: int = 0  #: slips so far
    _wall0: float | None = None
    _sim0: float = 0.0

    def target(self, wall: float, sim: float) -> float:
        """The simulation time to step to at wall time ``wall``, the simulation being at ``sim``."""
        if self._wall0 is None:
            self._wall0, self._sim0 = wall, sim
        target = self._sim0 + (wall - self._wall0) * self.speed
        deficit = target - sim
        if deficit > self.max_lag:
            self.overruns += 1
            self._sim0 -= deficit - self.resume_lag
            target = sim + self.resume_lag
        return target
