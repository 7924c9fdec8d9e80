"""``skylap plan`` start-up (issue 15: under 0.5 s warm): medians of repeated runs with the
ahead-of-time kernels, with numba's JIT (``SKYLAP_AOT=0``), and of ``python -c "import numpy"``
as the floor, measured in the same run."""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

PLAN = [sys.executable, "-m", "service.cli", "plan", "--to", "10,0,-5"]


def median_seconds(command: list[str], runs: int, env: dict | None = None) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL, env={**os.environ, **(env or {})})
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=11)
    args = parser.parse_args()
    subprocess.run([sys.executable, "-m", "service.planning.aot", "--if-missing"], check=True,
                   stdout=subprocess.DEVNULL)
    median_seconds(PLAN, 1, {"SKYLAP_AOT": "0"})  # numba's on-disk cache, warm
    floor = median_seconds([sys.executable, "-c", "import numpy"], args.runs)
    aot = median_seconds(PLAN, args.runs)
    jit = median_seconds(PLAN, args.runs, {"SKYLAP_AOT": "0"})
    print(f"skylap plan, median of {args.runs}: ahead of time {aot:.3f} s, numba JIT {jit:.3f} s "
          f"({jit / aot:.1f}x), python + numpy alone {floor:.3f} s; target < 0.5 s warm: "
          f"{'met' if aot < 0.5 else 'missed'}")


if __name__ == "__main__":
    main()
