"""Real-time loop figures: the daemon flies the SITL (a separate process) and prints the tick
period jitter, estimate-to-command latency and compute time, p50 and p99, and their ratio to
the targets (p99 jitter < 2 ms, p99 compute < 3 ms). No pass/fail: shared machines are noisy."""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from service.daemon import Service, ServiceConfig  # noqa: E402
from service.fly import FlySettings, fly_waypoints  # noqa: E402
from sitl.vehicle import loopback_ports  # noqa: E402


async def run(rate_hz: float, hold: float) -> dict:
    ports = loopback_ports()
    with tempfile.TemporaryDirectory() as tmp:
        config = os.path.join(tmp, "sitl.toml")
        with open(config, "w") as fh:
            fh.write("[vehicle]\n" + "".join(f"{k} = {v}\n" for k, v in ports.items()))
        sitl = subprocess.Popen([sys.executable, "-m", "service.cli", "sitl", "--config", config],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            service = Service(ServiceConfig(connect=f"udpin:127.0.0.1:{ports['offboard_remote_port']}",
                                            rate_hz=rate_hz, zenoh=False, log_dir=None))
            await service.start()
            try:
                await service.wait_vehicle(timeout=20)
                print(f"flying the SITL at {rate_hz:.0f} Hz: take-off, 10 m north + 3 m up, hold",
                      file=sys.stderr)
                await fly_waypoints(service, [(0, 0, -5)], FlySettings(hold=1.0, land=False))
                flight = await fly_waypoints(service, [(10, 0, -8)], FlySettings(hold=hold, land=False))
            finally:
                loop = await service.stop()
        finally:
            sitl.terminate()
            sitl.wait()
    return {"loop": loop, "flight": {k: flight.get(k) for k in (
        "reached", "flight_time_s", "first_plan_duration_s", "final_pos_error_m")}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rate", type=float, default=100.0)
    parser.add_argument("--hold", type=float, default=10.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    result = asyncio.run(run(args.rate, args.hold))
    if args.json:
        print(json.dumps(result))
        return
    loop = result["loop"]
    print(f"ticks {loop['ticks']}, missed deadlines {loop['missed_deadlines']}")
    for name, target in (("period_jitter", 2.0), ("latency", None), ("compute", 3.0)):
        p50, p99 = loop[f"{name}_p50_ms"], loop[f"{name}_p99_ms"]
        ratio = f"  p99/target {p99 / target:.2f}" if target else ""
        print(f"{name:14s} p50 {p50:7.3f} ms  p99 {p99:7.3f} ms{ratio}")
    f = result["flight"]
    print(f"flight: reached {f['reached']}, {f['flight_time_s']:.2f} s vs first plan "
          f"{f['first_plan_duration_s']:.2f} s (ratio {f['flight_time_s'] / f['first_plan_duration_s']:.3f})")


if __name__ == "__main__":
    main()
