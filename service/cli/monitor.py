"""``skylap monitor``: vehicles' status, plans, learning and target answers, live from zenoh
(one vehicle, or every vehicle on the fabric, one line each)."""

from __future__ import annotations

import sys
import threading
import time

from protocol import monitor

from .common import positive

STALE_AFTER = 3.0  #: [s] without a status message before the line says so (status is 1 Hz)


def add_parser(sub) -> None:
    p = sub.add_parser("monitor", help="show vehicles' status and plans from zenoh")
    p.add_argument("--vehicle", default="sysid1",
                   help="the vehicle's zenoh id, skylap/<id>/...; all: every vehicle heard, a line each")
    p.add_argument("--zenoh-connect", action="append", default=None,
                   help=f"endpoint to connect to (default {monitor.DEFAULT_LISTEN})")
    p.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to listen on (repeatable)")
    p.add_argument("--zenoh-hub", default=None, metavar="ENDPOINT",
                   help="a skylap hub's endpoint: watch a fleet's fabric as a client of it")
    p.add_argument("--zenoh-config", default=None,
                   help="zenoh JSON5 session config, e.g. with the credentials the daemon requires")
    p.add_argument("--duration", type=positive("--duration"), default=None,
                   help="stop after this many seconds")


def status_line(elapsed: float, counts: dict, last: dict, received: dict, now: float) -> str:
    """One line of the display from the newest message of each topic and when it arrived."""
    line = f"{elapsed:6.1f} s  plans {counts.get('plan', 0):5d}"
    plan, status, learning, ack = (last.get(k) for k in ("plan", "status", "learning", "ack"))
    if plan:
        line += f"  last plan {plan.duration_s:.2f} s to {plan.target_ned}"
    if status and status.final:
        return line + "  | daemon stopped" + (f" ({status.handed_back})" if status.handed_back else "")
    if status:
        line += f"  | {status.vehicle_mode} {status.core_mode} {'armed' if status.armed else 'disarmed'}"
        if status.pos_ned:
            north, east, down = status.pos_ned
            line += f"  N {north:.2f} E {east:.2f} alt {-down:.2f} m"
        if status.speed_mps is not None:
            line += f"  {status.speed_mps:.2f} m/s"
        if status.estimate_age_s is not None:
            line += f"  estimate {status.estimate_age_s * 1000:.0f} ms old"
        line += f"  compute p99 {status.loop.get('compute_p99_ms', float('nan')):.2f} ms"
        if status.failsafe:
            line += f"  FAILSAFE {status.failsafe}"
        if now - received["status"] > STALE_AFTER:
            line += f"  (no status for {now - received['status']:.0f} s)"
    if learning:
        line += f"  | lap {learning.iteration + 1} at {learning.speed:.2f}: RMS {learning.rms_m * 1000:.1f} mm"
    if ack and now - received["ack"] < STALE_AFTER:
        line += "  | target accepted" if ack.accepted else f"  | target REJECTED: {ack.reason}"
    return line


def run(args) -> int:
    import zenoh

    connect = args.zenoh_connect or [monitor.DEFAULT_LISTEN]
    try:
        config = monitor.session_config(args.zenoh_listen, connect, args.zenoh_config, args.zenoh_hub)
    except ValueError as exc:
        print(f"skylap monitor: error: {exc}", file=sys.stderr)
        return 2
    session = zenoh.open(config)
    vehicles: dict[str, dict] = {}  #: id -> {"counts", "last", "received"}
    lock = threading.Lock()

    def on_sample(sample):  # zenoh's thread
        _, vehicle, topic = str(sample.key_expr).split("/", 2)
        try:
            data = monitor.MESSAGES[topic].from_json(bytes(sample.payload.to_bytes()))
        except (KeyError, monitor.PayloadError) as exc:
            print(f"{vehicle}/{topic}: bad payload: {exc}")
            return
        with lock:
            seen = vehicles.setdefault(vehicle, {"counts": {}, "last": {}, "received": {}})
            seen["counts"][topic] = seen["counts"].get(topic, 0) + 1
            seen["last"][topic], seen["received"][topic] = data, time.monotonic()

    every = args.vehicle == "all"
    subs = [session.declare_subscriber(monitor.key(monitor.ANY_VEHICLE if every else args.vehicle, t), on_sample)
            for t in ("plan", "status", "learning", "ack")]
    print(f"monitoring skylap/{args.vehicle if not every else '*'}/ via {args.zenoh_hub or connect} "
          "(Ctrl-C to stop)")
    started = time.monotonic()
    try:
        while args.duration is None or time.monotonic() - started < args.duration:
            time.sleep(1.0)
            now = time.monotonic()
            with lock:
                if every:
                    print(f"{now - started:6.1f} s  {len(vehicles)} vehicle(s)", flush=True)
                for name in sorted(vehicles) if every else [args.vehicle]:
                    seen = vehicles.get(name, {"counts": {}, "last": {}, "received": {}})
                    line = status_line(now - started, seen["counts"], seen["last"], seen["received"], now)
                    print(f"  {name:>8s} {line}" if every else line, flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        for sub in subs:
            sub.undeclare()
        session.close()
    return 0
