"""Flight logs, written off the tick path: a MAVLink .tlog and a numeric .csv.

The tick only puts raw bytes and a tuple of numbers on a bounded queue; a writer thread formats
and writes them. If the disk stalls and the queue fills, records are dropped and counted, never
waited for: a late command is worse than a gap in the log.
"""

from __future__ import annotations

import csv
import logging
import os
import queue
import threading
import time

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

    def row(self, values: tuple) -> None:
        """One tick, in the order of :data:`CSV_COLUMNS` (floats, or None for empty)."""
        self._put(values)

    def _write(self, tlog: TlogWriter, table) -> None:
        writer = csv.writer(table)
        writer.writerow(CSV_COLUMNS)
        try:
            while (record := self._queue.get()) is not None:
                if isinstance(record[1], (bytes, bytearray)):
                    tlog.write(record[1], record[0])
                else:
                    writer.writerow(["" if v is None else f"{v:.4f}" if isinstance(v, float) else v
                                     for v in record])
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
