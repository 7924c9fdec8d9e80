"""zenoh for the daemon: plans, state, status and learning out; targets in, each acknowledged.

Publishing happens on a thread of its own: the tick hands over a function that builds the
payload (the plan and the estimate are immutable), and the thread builds the JSON and puts it, so
neither the JSON nor zenoh runs inside the tick's deadline. A full queue drops the message and
counts it. Target payloads arrive on zenoh's threads and are handed to the asyncio loop with
``call_soon_threadsafe``; the daemon answers every one on ``ack`` (accepted, or rejected with the
reason). The session is optional: if zenoh cannot open, the daemon flies without monitoring.

Who may send targets is zenoh's to decide, through a session config file (``zenoh_config``):
with user/password authentication (or TLS) only authenticated peers connect, and an access
control list can allow ``put`` on ``skylap/*/target`` to some users only (docs/zenoh-security.md).
"""

from __future__ import annotations

import asyncio
import logging
import queue
import threading
from typing import Callable


from protocol import monitor

from .counters import Counters

log = logging.getLogger("skylap.monitoring")

PUBLISHED = ("plan", "state", "status", "learning", "ack")
QUEUE_SIZE = 256


class Monitoring:
    def __init__(self, listen, connect, counters: Counters, config_file: str | None = None,
                 hub: str | None = None):
        self.listen, self.connect = tuple(listen), tuple(connect)
        self.config_file, self.hub = config_file, hub
        self.counters = counters
        self._session = None
        self._publishers: dict[str, object] = {}
        self._subscriber = None
        self._queue: queue.Queue = queue.Queue(QUEUE_SIZE)
        self._thread: threading.Thread | None = None

    @property
    def open(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, vehicle_id: str, on_target: Callable[[bytes], None]) -> None:
        """Open the session under ``skylap/<vehicle_id>/`` on the publishing thread (opening can
        take a while on a loaded machine, never inside a tick); ``on_target`` runs on the
        asyncio loop."""
        if self._thread is not None:
            return
        loop = asyncio.get_running_loop()
        self._thread = threading.Thread(target=self._run, args=(vehicle_id, on_target, loop),
                                        daemon=True, name="skylap-zenoh")
        self._thread.start()

    def _run(self, vehicle_id: str, on_target, loop) -> None:
        try:
            import zenoh

            self._session = zenoh.open(monitor.session_config(self.listen, self.connect, self.config_file,
                                                              self.hub))
            for topic in PUBLISHED:
                self._publishers[topic] = self._session.declare_publisher(monitor.key(vehicle_id, topic))
            def deliver(sample) -> None:  # on a zenoh thread
                try:
                    loop.call_soon_threadsafe(on_target, bytes(sample.payload.to_bytes()))
                except RuntimeError:  # the event loop is closed: the daemon is stopping
                    pass

            self._subscriber = self._session.declare_subscriber(monitor.key(vehicle_id, "target"), deliver)
        except Exception as exc:
            log.error("zenoh unavailable, flying without monitoring: %s", exc)
            self.counters.count("zenoh_errors")
            self._session, self._publishers = None, {}
            return
        if self.hub:
            log.info("zenoh: publishing under skylap/%s/, a client of the hub %s", vehicle_id, self.hub)
        elif self.config_file:
            log.info("zenoh: publishing under skylap/%s/, session config %s", vehicle_id, self.config_file)
        else:
            log.info("zenoh: publishing under skylap/%s/, listen %s, connect %s", vehicle_id,
                     list(self.listen), list(self.connect))
        self._publish_loop()

    def publish(self, topic: str, build: Callable[[], monitor.Message]) -> None:
        """Queue ``build()``'s message for ``topic``; built and sent on the publishing thread."""
        if self._thread is None or not self._thread.is_alive():
            return
        try:
            self._queue.put_nowait((topic, build))
        except queue.Full:
            self.counters.count("zenoh_dropped", "zenoh publisher behind")

    def _publish_loop(self) -> None:
        while (item := self._queue.get()) is not None:
            topic, build = item
            try:
                self._publishers[topic].put(build().to_json())
            except Exception as exc:
                self.counters.count("zenoh_errors")
                log.debug("zenoh put %s: %s", topic, exc)

    def close(self) -> None:
        """Send what is queued, then undeclare everything and close the session, all before
        the interpreter exits: a zenoh object dropped at exit, after its runtime is gone, can
        abort the process (SIGABRT, seen once in a daemon stopped by SIGTERM)."""
        if self._thread is not None:
            try:
                self._queue.put(None, timeout=2.0)
            except queue.Full:
                pass
            self._thread.join(timeout=10.0)
        if self._session is not None:
            try:
                if self._subscriber is not None:
                    self._subscriber.undeclare()
                for publisher in self._publishers.values():
                    publisher.undeclare()
                self._session.close()
            except Exception as exc:
                log.warning("zenoh close: %s", exc)
            self._session, self._subscriber, self._publishers = None, None, {}
