"""Flight logs, written off the tick path: a MAVLink .tlog and a numeric .csv.

The tick only puts raw bytes, or a function that builds a row from its immutable data, on a
bounded queue; a writer thread builds, formats and writes them. If the disk stalls and the queue fills, records are dropped and counted, never
waited for: a late command is worse than a gap in the log.
"""

from __future__ import annotations

import csv
import logging
import os
import queue
import threading
import time
from typing import Callable

from protocol.mavlink import TlogWriter

from .counters import Counters

log = logging.getLogger("skylap.flightlog")

CSV_COLUMNS = ("t", "mode", "n", "e", "d", "vn", "ve", "vd", "p", "q", "r", "thrust",
               "plan_duration", "compute_ms", "failsafe")
QUEUE_SIZE = 20_000


class FlightLog:
    def __init__(self, log_dir: str | None, counters: Counters):
        self.counters = counters
        self.paths: list[str] = []
        self._queue: queue.Queue = queue.Queue(QUEUE_SIZE)
        self._thread: threading.Thread | None = None
        if log_dir:
            self._open(log_dir)

    def _open(self, log_dir: str) -> None:
        try:
            os.makedirs(log_dir, exist_ok=True)
            stem = os.path.join(log_dir, time.strftime("skylap-%Y%m%d-%H%M%S") + f"-{os.getpid()}")
            tlog = TlogWriter(stem + ".tlog")
            table = open(stem + ".csv", "w", newline="")
        except OSError as exc:
            log.error("cannot write logs in %s: %s (flying without logs)", log_dir, exc)
            return
        self.paths = [stem + ".tlog", stem + ".csv"]
        self._thread = threading.Thread(target=self._write, args=(tlog, table), daemon=True,
                                        name="skylap-flightlog")
        self._thread.start()
        log.info("logging to %s.{tlog,csv}", stem)

    def _put(self, record) -> None:
        if self._thread is None:
            return
        try:
            self._queue.put_nowait(record)
        except queue.Full:
            self.counters.count("log_records_dropped", "log writer behind")

    def message(self, raw: bytes) -> None:
        """A MAVLink message sent or received now."""
        self._put((time.time(), raw))

    def row(self, build: Callable[[], tuple]) -> None:
        """One tick: ``build()`` gives its values in the order of :data:`CSV_COLUMNS` (floats, or
        None for empty), on the writer thread."""
        self._put(build)

    def _write(self, tlog: TlogWriter, table) -> None:
        writer = csv.writer(table)
        writer.writerow(CSV_COLUMNS)
        try:
            while (record := self._queue.get()) is not None:
                if callable(record):
                    writer.writerow(["" if v is None else f"{v:.4f}" if isinstance(v, float) else v
                                     for v in record()])
                else:
                    tlog.write(record[1], record[0])
        except OSError as exc:
            log.error("log writing failed: %s", exc)
        finally:
            tlog.close()
            table.close()

    def close(self) -> None:
        """Write what is queued, then close the files."""
        if self._thread is not None:
            try:
                self._queue.put(None, timeout=5.0)
            except queue.Full:
                log.error("log writer stuck: %d records not written", self._queue.qsize())
            self._thread.join(timeout=10)
            self._thread = None
