"""Issue 15's fleet: N SITL vehicles and N daemons on this machine, one zenoh fabric through
``skylap hub``, each daemon flying a mission (take off, climb to 3 m over its own spot, hold).
For each N: the daemons' missed deadlines and tick jitter, read from their zenoh status, and
whether ``skylap monitor --vehicle all`` showed all N.

    python bench/fleet.py [--sizes 1,2,4,6,8] [--flight 20]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import subprocess
import sys
import threading
import time

from protocol import monitor
from service.harness import free_tcp_port, running_sitl, serving


def fly_fleet(size: int, flight: float) -> dict:
    import zenoh

    hub_port = free_tcp_port()
    hub_endpoint = f"tcp/127.0.0.1:{hub_port}"
    hub = subprocess.Popen([sys.executable, "-m", "service.cli", "hub", "--listen", hub_endpoint],
                           stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    status: dict[str, monitor.Status] = {}
    lock = threading.Lock()
    try:
        time.sleep(1.0)
        session = zenoh.open(monitor.session_config(hub=hub_endpoint))

        def on_status(sample):
            message = monitor.Status.from_json(bytes(sample.payload.to_bytes()))
            with lock:
                status[str(sample.key_expr).split("/")[1]] = message

        sub = session.declare_subscriber(monitor.key(monitor.ANY_VEHICLE, "status"), on_status)
        with contextlib.ExitStack() as stack:
            sitls = [stack.enter_context(running_sitl(vehicle={"instance": i})) for i in range(size)]
            for i, sitl in enumerate(sitls):
                stack.enter_context(serving(sitl, (2.0 * i, 0.0, -3.0), zenoh_hub=hub_endpoint))
            time.sleep(flight)
            shown = subprocess.run([sys.executable, "-m", "service.cli", "monitor", "--vehicle", "all",
                                    "--zenoh-hub", hub_endpoint, "--duration", "3"],
                                   capture_output=True, text=True, timeout=30).stdout
            with lock:
                loops = {v: s.loop for v, s in status.items()}
                flying = sum(1 for s in status.values() if s.core_mode in ("plan", "terminal"))
        sub.undeclare()
        session.close()
    finally:
        hub.terminate()
        hub.wait(timeout=10)
    counts = [int(line.split()[2]) for line in shown.splitlines() if "vehicle(s)" in line]
    return {"vehicles": size, "reporting": len(loops), "flying": flying,
            "monitor_showed": max(counts, default=0),
            "missed_deadlines": sum(loop.get("missed_deadlines", 0) for loop in loops.values()),
            "ticks": sum(loop.get("ticks", 0) for loop in loops.values()),
            "worst_jitter_p99_ms": max((loop.get("period_jitter_p99_ms", float("nan")) for loop in loops.values()),
                                       default=float("nan")),
            "worst_compute_p99_ms": max((loop.get("compute_p99_ms", float("nan")) for loop in loops.values()),
                                        default=float("nan"))}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sizes", default="1,2,4,6,8")
    parser.add_argument("--flight", type=float, default=20.0)
    args = parser.parse_args()
    for size in (int(s) for s in args.sizes.split(",")):
        result = fly_fleet(size, args.flight)
        print(json.dumps(result), flush=True)
        if result["reporting"] < size:  # the fleet did not come up: larger ones will not either
            break


if __name__ == "__main__":
    main()
