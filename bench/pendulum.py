"""Issue 14's flying inverted pendulum, its acceptance figures: ``skylap fly pendulum`` in fast
time (the SITL's latency, lags, noise, gusts and 2 % command loss) and over MAVLink with the real
daemon against ``skylap sitl``.

    python bench/pendulum.py [--seeds 10] [--radii 0.1,0.3,0.5] [--learn-seeds 3] [--orders 1,2,3]
                             [--udp] [--jobs 2]

Prints per run: balanced time, falls, the pendulum's RMS angle from its nominal lean, the
vehicle's mean and RMS error (fast time: on the true state; over MAVLink: the estimates), and
for learning the peak error before and after, per iteration.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

from service.harness import running_sitl


def skylap(*args: str, timeout: float = 900) -> dict:
    out = subprocess.run([sys.executable, "-m", "service.cli", *args, "--json"], capture_output=True, text=True,
                         timeout=timeout)
    if out.returncode not in (0, 1) or not out.stdout.strip():
        raise RuntimeError(f"skylap {' '.join(args)} exited {out.returncode}: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def line(name: str, r: dict) -> str:
    f = r.get("truth") or r.get("estimated") or {}
    fell = f"FELL ({r['fell_why']})" if r["fell"] or r.get("fell_off") else "balanced"
    text = f"{name}: {fell} {r['balanced_s']:.1f} s"
    if f:
        text += (f"; pendulum {f['pendulum_rms_deg']:.2f} deg RMS (max {f['pendulum_max_deg']:.1f}); vehicle mean "
                 f"{1000 * f['error_mean_norm_m']:.1f} mm, RMS {1000 * f['error_rms_m']:.1f} mm, max "
                 f"{1000 * f['error_max_m']:.0f} mm, height max {1000 * f['height_error_max_m']:.1f} mm "
                 f"over {f['window_s']:.0f} s")
    return text


def learning_line(name: str, r: dict) -> str:
    its = r.get("learning", [])
    if not its:
        return f"{name}: no iteration measured ({'fell: ' + str(r['fell_why']) if r['fell'] else 'too short'})"
    first, best, last = its[0], min(its[1:] or its, key=lambda i: i["peak_error_m"]), its[-1]
    return (f"{name}: peak {100 * first['peak_error_m']:.1f} -> {100 * last['peak_error_m']:.1f} cm after "
            f"{last['number']} updates ({first['peak_error_m'] / last['peak_error_m']:.1f}x; best "
            f"{100 * best['peak_error_m']:.1f} cm at {best['number']}, {first['peak_error_m'] / best['peak_error_m']:.1f}x);"
            f" height {100 * first['peak_height_error_m']:.1f} -> {100 * last['peak_height_error_m']:.1f} cm; "
            f"first harmonic |C a1|,|C b1| {100 * first['cos_norm_m']:.1f},{100 * first['sin_norm_m']:.1f} -> "
            f"{100 * last['cos_norm_m']:.1f},{100 * last['sin_norm_m']:.1f} cm")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="standstill balances of 60 s")
    parser.add_argument("--radii", default="0.1,0.3,0.5", help="circles of 30 s")
    parser.add_argument("--learn-seeds", type=int, default=3, help="Paper V learning runs at R 0.3 m")
    parser.add_argument("--orders", default="1,2,3", help="Fourier orders N tried (seed 0)")
    parser.add_argument("--udp", action="store_true", help="also a balance, a circle and a learning run over MAVLink")
    parser.add_argument("--jobs", type=int, default=2, help="fast-time runs at once")
    args = parser.parse_args()
    runs = [(f"balance seed {s}", ("fly", "pendulum", "balance", "--fast-time", "--seed", str(s)))
            for s in range(args.seeds)]
    runs += [("balance seed 0 without integral states",
              ("fly", "pendulum", "balance", "--fast-time", "--no-integral"))] if args.seeds else []
    runs += [(f"circle R {r} m", ("fly", "pendulum", "circle", "--radius", r, "--fast-time"))
             for r in args.radii.split(",") if r]
    learn = [(f"learning R 0.3 m seed {s} N 1", ("fly", "pendulum", "circle", "--radius", "0.3", "--learn",
                                                 "--no-store", "--fast-time", "--seed", str(s)))
             for s in range(args.learn_seeds)]
    learn += [(f"learning R 0.3 m seed 0 N {n}", ("fly", "pendulum", "circle", "--radius", "0.3", "--learn",
                                                  "--no-store", "--fast-time", "--order", n))
              for n in args.orders.split(",") if n not in ("", "1")]
    started = time.monotonic()
    with ThreadPoolExecutor(args.jobs) as pool:
        results = list(pool.map(lambda run: (run[0], skylap(*run[1])), runs + learn))
    for name, r in results:
        print(learning_line(name, r) if "learning" in r else line(name, r))
    balanced = [r for name, r in results if name.startswith("balance seed") and "without" not in name]
    if balanced:
            print(f"fast time: {sum(not (r['fell'] or r['fell_off']) for r in balanced)} of {len(balanced)} standstill "
              f"balances held; worst steady offset {max(1000 * r['truth']['error_mean_norm_m'] for r in balanced):.1f} "
              f"mm ({time.monotonic() - started:.0f} s)")
    if args.udp:
        settings = {"present": True, "place_at": 6.0, "seed": 1}
        for name, extra in (("over MAVLink: balance 60 s", ("balance", "--duration", "60")),
                            ("over MAVLink: circle R 0.3 m, 30 s", ("circle", "--radius", "0.3", "--duration", "36")),
                            ("over MAVLink: learning R 0.3 m", ("circle", "--radius", "0.3", "--learn", "--no-store"))):
            with running_sitl(pendulum=settings) as sitl:
                r = skylap("fly", "pendulum", *extra, "--connect", sitl.connect, "--no-zenoh")
            print(line(name, r))
            if "learning" in r:
                print(learning_line(name, r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
