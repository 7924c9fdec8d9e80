"""Issue 9's goto scenario, as a user would run it: ``skylap sitl`` in its own process, a ground
station draining its GCS port in this one, and ``skylap fly goto 0,0,-3 10,0,-3`` as a third
process. Prints, per run and as medians, the last leg's arrival against its first plan (issue 9
asks at most 1.15x), the loop's jitter and compute p99, missed deadlines and the messages the
ground station received. No pass/fail: shared machines are noisy.

    python bench/goto.py --runs 3 --load 1
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from service.harness import running_sitl  # noqa: E402

WAYPOINTS = ("0,0,-3", "10,0,-3")


def drain(gcs, stop: threading.Event, received: list[int]) -> None:
    """Read the ground-station port as QGroundControl would, counting the messages."""
    while not stop.is_set():
        if gcs.recv_match(blocking=True, timeout=0.2) is not None:
            received[0] += 1


def flight(seed: int, timeout: float) -> dict:
    with running_sitl(vehicle={"seed": seed}) as sitl, tempfile.TemporaryDirectory() as logs:
        stop, received = threading.Event(), [0]
        listener = threading.Thread(target=drain, args=(sitl.gcs, stop, received), daemon=True)
        listener.start()
        try:
            done = subprocess.run(
                [sys.executable, "-m", "service.cli", "fly", "goto", *WAYPOINTS, "--json", "--no-zenoh",
                 "--connect", f"udpin:127.0.0.1:{sitl.ports['offboard_remote_port']}", "--log-dir", logs],
                capture_output=True, text=True, timeout=timeout)
        finally:
            stop.set()
            listener.join()
    if done.returncode != 0:
        raise RuntimeError(f"skylap fly goto exited with {done.returncode}: {done.stderr[-2000:]}")
    out = json.loads(done.stdout)
    leg = out["last_leg"]
    return {"reached": out["reached"], "arrival_ratio": leg["flight_time_s"] / leg["first_plan_duration_s"],
            "period_jitter_p99_ms": out["loop"]["period_jitter_p99_ms"],
            "compute_p99_ms": out["loop"]["compute_p99_ms"], "missed_deadlines": out["loop"]["missed_deadlines"],
            "ticks": out["loop"]["ticks"], "gcs_messages": received[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--load", type=int, default=0, help="busy processes beside the flight")
    parser.add_argument("--timeout", type=float, default=120.0, help="per flight [s]")
    args = parser.parse_args()
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.load)]
    results = []
    try:
        for seed in range(1, args.runs + 1):
            r = flight(seed, args.timeout)
            results.append(r)
            print(f"seed {seed}: reached {r['reached']}, last leg {r['arrival_ratio']:.3f}x its first plan, "
                  f"jitter p99 {r['period_jitter_p99_ms']:.2f} ms, compute p99 {r['compute_p99_ms']:.2f} ms, "
                  f"missed {r['missed_deadlines']} of {r['ticks']}, ground station {r['gcs_messages']} messages",
                  flush=True)
    finally:
        for proc in busy:
            proc.kill()
    print(f"{args.runs} run(s), load {args.load}: reached {sum(r['reached'] for r in results)}/{args.runs}, "
          f"arrival median {np.median([r['arrival_ratio'] for r in results]):.3f}x (target <= 1.15), worst "
          f"{max(r['arrival_ratio'] for r in results):.3f}x")


if __name__ == "__main__":
    main()
