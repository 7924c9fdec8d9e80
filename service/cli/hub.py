"""``skylap hub``: a zenoh router for a fleet. Every daemon and monitor connects to it, so N
vehicles on one machine (or a network) share one zenoh fabric without multicast scouting."""

from __future__ import annotations

import signal
import sys
import threading
import time

from .common import positive


def add_parser(sub) -> None:
    p = sub.add_parser("hub", help="a zenoh router the daemons and monitors of a fleet connect to")
    p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                   help="endpoint to listen on (repeatable; default tcp/127.0.0.1:7447)")
    p.add_argument("--zenoh-config", default=None,
                   help="a zenoh JSON5 router config instead (authentication, access control: "
                        "docs/zenoh/router.json5)")
    p.add_argument("--report-every", type=positive("--report-every"), default=5.0,
                   help="[s] between the lines that list the vehicles heard")


def run(args) -> int:
    import json

    import zenoh

    from protocol import monitor

    listen = args.listen or [monitor.DEFAULT_LISTEN]
    try:
        if args.zenoh_config:
            config = zenoh.Config.from_file(args.zenoh_config)
        else:
            config = zenoh.Config.from_json5(json.dumps({
                "mode": "router", "listen": {"endpoints": listen},
                "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}))
        session = zenoh.open(config)
    except Exception as exc:  # zenoh.ZError: a bad config, an endpoint in use
        print(f"skylap hub: error: {exc}", file=sys.stderr)
        return 2
    heard: dict[str, float] = {}
    lock = threading.Lock()

    def on_status(sample):  # zenoh's thread
        with lock:
            heard[str(sample.key_expr).split("/")[1]] = time.monotonic()

    sub = session.declare_subscriber(monitor.key(monitor.ANY_VEHICLE, "status"), on_status)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"skylap hub: zenoh router on {args.zenoh_config or listen} (Ctrl-C to stop)", flush=True)
    while not stop.wait(args.report_every):
        with lock:
            live = sorted(v for v, t in heard.items() if time.monotonic() - t < 3.0)
        print(f"skylap hub: {len(live)} vehicle(s) live: {', '.join(live) or '-'}", flush=True)
    sub.undeclare()
    session.close()
    return 0
