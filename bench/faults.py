"""Issue 18's fault matrix against the real SITL and daemon processes over loopback UDP.

Each row: ``skylap sitl`` in its own process, ``skylap serve --mission 0,0,-3`` (take off, hold
3 m up), the fault (:mod:`service.faults`) injected once the vehicle holds within 0.1 m and
0.1 m/s, and the outcome watched on the ground-station link for 8 s: the worst distance from
the hold point, the lowest height, the worst tilt, the modes, and whether anything touched the
ground. A defined outcome is "held" (within 0.5 m throughout) or "handed back" (the autopilot's
HOLD), never an impact.

    python bench/faults.py [--rows dropout-0.5,sigstop-2]
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from service import faults  # noqa: E402
from service.harness import running_sitl, serving  # noqa: E402

HOLD_NED = (0.0, 0.0, -3.0)
WATCH = 8.0  #: [s] after the fault starts

ROWS = {
    "dropout-0.1": (faults.dropout(0.1), {}),
    "dropout-0.5": (faults.dropout(0.5), {}),
    "dropout-2": (faults.dropout(2.0), {}),
    "flapping": (faults.flapping(), {}),
    "nan": (faults.nan_estimates(1.0), {}),
    "sigstop-0.5": (faults.sigstop(0.5), {}),
    "sigstop-2": (faults.sigstop(2.0), {}),
    "loss-20%": (None, {"packet_loss": 0.2}),
    "flood-100k": (faults.flood(100_000), {}),
}


def run_row(name: str) -> faults.Outcome | None:
    inject, vehicle = ROWS[name]
    with running_sitl(vehicle=vehicle) as sitl, serving(sitl, HOLD_NED) as daemon:
        watch = faults.FlightWatch(sitl, HOLD_NED)
        if not watch.watch(40, until=faults.FlightWatch.holding):
            return None
        watch.reset()
        watch.run(inject or (lambda s, d: iter(())), sitl, daemon, WATCH)
        return watch.outcome()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", default=",".join(ROWS), help="comma-separated: " + ", ".join(ROWS))
    args = parser.parse_args()
    print(f"{'row':<13} {'outcome':<12} {'worst off':>9} {'lowest':>7} {'tilt':>6}  modes after the fault")
    for name in args.rows.split(","):
        r = run_row(name)
        if r is None:
            print(f"{name:<13} never held at 3 m")
            continue
        print(f"{name:<13} {r.kind:<12} {r.worst_off_m:>7.2f} m {r.lowest_m:>5.2f} m "
              f"{r.worst_tilt_deg:>4.0f} deg  {' > '.join(r.modes) or 'OFFBOARD'}", flush=True)


if __name__ == "__main__":
    main()
