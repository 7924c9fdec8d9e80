"""Issue 18's fault matrix against the real SITL and daemon processes over loopback UDP.

Each row: ``skylap sitl`` in its own process, ``skylap serve --mission 0,0,-3`` (take off, hold
3 m up), the fault (:mod:`service.faults`) injected once the vehicle holds within 0.1 m and
0.1 m/s for 1 s, and the outcome watched on the ground-station link for 8 s: the worst distance from
the hold point, the lowest height, the worst tilt, the modes, and whether anything touched the
ground. A defined outcome is "held" (within 0.5 m throughout) or "handed back" (the autopilot's
HOLD), never an impact.

    python bench/faults.py [--rows dropout-0.5,sigstop-2]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from contextlib import ExitStack, contextmanager

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from service import faults  # noqa: E402
from service.harness import free_tcp_port, running_sitl, serving  # noqa: E402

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
    "flood-1M": (faults.flood(1_000_000), {}),
    "sitl-restart": (faults.sitl_restart(), {}),  # the new vehicle starts on the ground
    "zenoh-router-loss": ("router", {}),
}

ROUTER = ("import time, zenoh\n"
          "zenoh.open(zenoh.Config.from_json5('{mode: \"router\", listen: {endpoints: [\"tcp/127.0.0.1:%d\"]}, "
          "scouting: {multicast: {enabled: false}, gossip: {enabled: false}}}'))\n"
          "time.sleep(1e9)\n")


@contextmanager
def zenoh_router():
    """A zenoh router in its own process, and its endpoint."""
    port = free_tcp_port()
    router = subprocess.Popen([sys.executable, "-c", ROUTER % port], stdout=subprocess.DEVNULL)
    try:
        time.sleep(1.0)
        yield router, f"tcp/127.0.0.1:{port}"
    finally:
        router.kill()
        router.wait()


def run_row(name: str) -> tuple[faults.Outcome | None, bool]:
    """The outcome (None: never held) and whether the daemon was still running at the end."""
    inject, vehicle = ROWS[name]
    with ExitStack() as stack:
        sitl = stack.enter_context(running_sitl(vehicle=vehicle))
        connect = None
        if inject == "router":
            router, connect = stack.enter_context(zenoh_router())
            inject = faults.process_killed(router)
        daemon = stack.enter_context(serving(sitl, HOLD_NED, zenoh_connect=connect))
        watch = faults.FlightWatch(sitl, HOLD_NED)
        if not watch.watch(40, until=faults.FlightWatch.holding):
            return None, daemon.poll() is None
        watch.reset()
        watch.run(inject or (lambda s, d: iter(())), sitl, daemon, WATCH)
        return watch.outcome(), daemon.poll() is None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", default=",".join(ROWS), help="comma-separated: " + ", ".join(ROWS))
    args = parser.parse_args()
    print(f"{'row':<18} {'outcome':<12} {'worst off':>9} {'lowest':>7} {'tilt':>6}  armed  daemon  "
          "modes after the fault")
    for name in args.rows.split(","):
        r, alive = run_row(name)
        if r is None:
            print(f"{name:<18} never held at 3 m")
            continue
        kind = r.kind if name != "sitl-restart" else "left disarmed" if not r.armed_at_end else "RE-ARMED"
        print(f"{name:<18} {kind:<12} {r.worst_off_m:>7.2f} m {r.lowest_m:>5.2f} m "
              f"{r.worst_tilt_deg:>4.0f} deg  {'yes' if r.armed_at_end else 'no':<5}  "
              f"{'alive' if alive else 'DEAD':<6}  {' > '.join(r.modes) or 'OFFBOARD'}", flush=True)


if __name__ == "__main__":
    main()
