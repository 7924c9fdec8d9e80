"""10^6 hostile datagrams into the SITL and into the daemon (issue 18's fuzz acceptance).

For each target a separate process (``--send``) sends the datagrams as fast as one socket goes,
while this one watches: RSS of the target process before and after (from /proc), and the largest
gap in the stream the target must keep up: the SITL's ATTITUDE_QUATERNION on the ground-station
link (50 Hz), and the daemon's ticks in its own CSV log (100 Hz). Targets: RSS growth under
5 MB, no gap over 50 ms.

    python bench/fuzz.py [--count 1000000]
"""

from __future__ import annotations

import argparse
import csv
import glob
import os
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from service import faults  # noqa: E402
from service.harness import running_sitl, serving  # noqa: E402

HOLD_NED = (0.0, 0.0, -3.0)


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for {pid}")


def sender(port: int, count: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, os.path.abspath(__file__), "--send", str(port),
                             "--count", str(count)])


def send(port: int, count: int) -> None:
    class Target:  # what faults.flood reads
        connect = f"udpin:127.0.0.1:{port}"
    for _ in faults.flood(count, seed=1)(Target, None):
        pass


def attitude_gaps(sitl, busy: subprocess.Popen) -> float:
    """Largest gap [ms] between ATTITUDE_QUATERNION messages while ``busy`` runs."""
    last, worst = None, 0.0
    while busy.poll() is None:
        msg = sitl.gcs.recv_match(type="ATTITUDE_QUATERNION", blocking=True, timeout=0.5)
        now = time.monotonic()
        if msg is not None:
            if last is not None:
                worst = max(worst, now - last)
            last = now
    return worst * 1000


def fuzz_sitl(count: int) -> None:
    with running_sitl() as sitl:
        time.sleep(2.0)
        before = rss_mb(sitl.process.pid)
        started = time.monotonic()
        busy = sender(sitl.ports["offboard_local_port"], count)
        gap = attitude_gaps(sitl, busy)
        elapsed = time.monotonic() - started
        alive = sitl.process.poll() is None
        after = rss_mb(sitl.process.pid) if alive else float("nan")
    print(f"SITL:   {count:,} datagrams in {elapsed:.1f} s, alive {alive}, RSS {before:.1f} -> "
          f"{after:.1f} MB (+{after - before:.1f}; target < 5), worst attitude gap {gap:.0f} ms "
          f"(target <= 50; the client reads on a shared machine)", flush=True)


def fuzz_daemon(count: int) -> None:
    with running_sitl() as sitl, tempfile.TemporaryDirectory() as logs, \
            serving(sitl, HOLD_NED, "--log-dir", logs) as daemon:
        watch = faults.FlightWatch(sitl, HOLD_NED)
        if not watch.watch(60, until=faults.FlightWatch.holding):
            print("daemon: never held 3 m up")
            return
        time.sleep(2.0)
        before = rss_mb(daemon.pid)
        watch.reset()
        started = time.monotonic()
        busy = sender(int(sitl.connect.rsplit(":", 1)[1]), count)
        while busy.poll() is None:
            watch.watch(0.5)
        elapsed = time.monotonic() - started
        watch.watch(1.0)
        alive = daemon.poll() is None
        after = rss_mb(daemon.pid) if alive else float("nan")
        outcome = watch.outcome()
        table = glob.glob(os.path.join(logs, "*.csv"))[0]
        with open(table) as fh:
            t = [float(r["t"]) for r in csv.DictReader(fh)]
        flood_ticks = [b - a for a, b in zip(t, t[1:]) if a >= t[-1] - elapsed - 1.0]
        gap = max(flood_ticks) * 1000 if flood_ticks else float("nan")
    print(f"daemon: {count:,} datagrams in {elapsed:.1f} s, alive {alive}, RSS {before:.1f} -> "
          f"{after:.1f} MB (+{after - before:.1f}; target < 5), worst tick gap {gap:.0f} ms "
          f"(target <= 50), vehicle {outcome.kind}, worst {outcome.worst_off_m:.2f} m off", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=1_000_000)
    parser.add_argument("--send", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.send is not None:
        send(args.send, args.count)
        return
    fuzz_sitl(args.count)
    fuzz_daemon(args.count)


if __name__ == "__main__":
    main()
