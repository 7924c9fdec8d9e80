"""Soak (issue 18): memory, CPU and deadlines must stay flat over a long flight.

``fast``: FlightCore and the SITL vehicle in fast time for ``--hours`` of simulated flight (a new
random target inside the SITL geofence every 8 s), RSS and the compute time of the ticks per
segment. ``realtime``: ``skylap serve`` against ``skylap sitl`` for ``--minutes``, both
processes' RSS and CPU per minute and the daemon's deadlines per minute from its CSV log.

    python bench/soak.py fast --hours 1
    python bench/soak.py realtime --minutes 10
"""

from __future__ import annotations

import argparse
import csv
import glob
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from protocol.frames import ned_to_zup  # noqa: E402
from service.core import FlightCore  # noqa: E402
from service.faults import FlightWatch  # noqa: E402
from service.fasttime import fly  # noqa: E402
from service.harness import running_sitl, serving  # noqa: E402
from sitl.vehicle import SimVehicle, VehicleConfig  # noqa: E402

SEGMENTS = 6


def rss_mb(pid: int | str = "self") -> float:
    with open(f"/proc/{pid}/status") as fh:
        return next(int(line.split()[1]) / 1024 for line in fh if line.startswith("VmRSS:"))


def cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class TimedCore:
    """The core, timing each step (a :class:`service.fasttime.Controller`)."""

    def __init__(self, core: FlightCore):
        self.core, self.computes = core, []

    def step(self, estimate, t):
        started = time.perf_counter()
        out = self.core.step(estimate, t)
        self.computes.append(time.perf_counter() - started)
        return out


def fast(hours: float) -> None:
    rng = np.random.default_rng(0)
    vehicle = SimVehicle.hovering(VehicleConfig(), (0.0, 0.0, -5.0))
    core = FlightCore()
    segment = hours * 3600 / SEGMENTS
    print(f"fast time: {hours:g} h simulated in {SEGMENTS} segments; a new target every 8 s")
    for k in range(SEGMENTS):
        timed, flown, started = TimedCore(core), 0.0, time.perf_counter()
        while flown < segment:
            core.set_target(ned_to_zup([rng.uniform(-60, 60), rng.uniform(-60, 60), rng.uniform(-30, -3)]))
            fly(timed, vehicle, 8.0)
            flown += 8.0
        c = np.array(timed.computes) * 1000
        print(f"  segment {k + 1}: RSS {rss_mb():.1f} MB, tick compute p50 {np.median(c):.3f} ms, "
              f"p99 {np.percentile(c, 99):.3f} ms, {flown / (time.perf_counter() - started):.1f}x real time",
              flush=True)


def realtime(minutes: float) -> None:
    hold = (0.0, 0.0, -3.0)
    with running_sitl() as sitl, tempfile.TemporaryDirectory() as logs, \
            serving(sitl, hold, "--log-dir", logs) as daemon:
        watch = FlightWatch(sitl, hold)
        if not watch.watch(60, until=FlightWatch.holding):
            print("never held 3 m up")
            return
        table = glob.glob(os.path.join(logs, "*.csv"))[0]
        print(f"real time: {minutes:g} min holding 3 m up; per minute:")
        last = {p: cpu_s(p) for p in (daemon.pid, sitl.process.pid)}
        for k in range(int(minutes)):
            watch.reset()
            watch.watch(60.0)
            cpu = {p: cpu_s(p) for p in last}
            with open(table) as fh:
                t = np.array([float(r["t"]) for r in csv.DictReader(fh)])
            recent = np.diff(t[t >= t[-1] - 60.0]) * 1000
            daemon_cpu = (cpu[daemon.pid] - last[daemon.pid]) / 60 * 100
            sitl_cpu = (cpu[sitl.process.pid] - last[sitl.process.pid]) / 60 * 100
            log_mb = sum(os.path.getsize(p) for p in glob.glob(os.path.join(logs, "*"))) / 1e6
            print(f"  minute {k + 1}: daemon RSS {rss_mb(daemon.pid):.1f} MB, CPU {daemon_cpu:.0f} %; "
                  f"SITL RSS {rss_mb(sitl.process.pid):.1f} MB, CPU {sitl_cpu:.0f} %; tick period p99 "
                  f"{np.percentile(recent, 99):.1f} ms, late (> 15 ms) {int(np.sum(recent > 15))}; "
                  f"worst {watch.worst_off:.3f} m off, logs {log_mb:.1f} MB", flush=True)
            last = cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("fast", "realtime"))
    parser.add_argument("--hours", type=float, default=1.0)
    parser.add_argument("--minutes", type=float, default=10.0)
    args = parser.parse_args()
    fast(args.hours) if args.mode == "fast" else realtime(args.minutes)


if __name__ == "__main__":
    main()
