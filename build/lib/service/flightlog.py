"""Flight logs, written off the tick path: a MAVLink .tlog and a numeric .csv.

The tick only puts raw bytes, or a function that builds a row from its immutable data, on a
bounded queue; a writer thread builds, formats and writes them. If the disk stalls and the queue
fills, records are dropped and counted, never waited for: a late command is worse than a gap in
the log.

Bounded on disk: when either file of a part reaches ``max_part_bytes`` the writer starts the next
part (``-002``, ...), and the oldest skylap logs in the directory are deleted, at start and at
every new part, while all of them together exceed ``keep_bytes``. The part being written is
never deleted.
"""

from __future__ import annotations

import csv
import glob
import logging
import os
import queue
import threading
import time
from dataclasses import dataclass
from typing import Callable

from protocol.mavlink import TlogWriter

from .counters import Counters

log = logging.getLogger("skylap.flightlog")

#: t: the monotonic clock the loop runs on [s]; unix_time: the wall clock the .tlog is stamped
#: with [s]; mode: what produced the command (``idle`` when the daemon is not streaming);
#: vehicle_mode: the autopilot's; roll, pitch, yaw [deg]; p, q, r [rad/s] FRD and thrust
#: (normalised) as sent; the target and the estimate local NED.
CSV_COLUMNS = ("t", "unix_time", "mode", "vehicle_mode", "n", "e", "d", "vn", "ve", "vd", "roll", "pitch",
               "yaw", "p", "q", "r", "thrust", "target_n", "target_e", "target_d", "plan_duration",
               "compute_ms", "failsafe")
QUEUE_SIZE = 20_000
LOG_PATTERN = "skylap-*"


@dataclass(frozen=True)
class LogLimits:
    max_part_bytes: int = 100_000_000  #: per file, before the next part starts
    keep_bytes: int = 2_000_000_000  #: all skylap logs in the directory together

    def __post_init__(self) -> None:
        if not 0 < self.max_part_bytes <= self.keep_bytes:
            raise ValueError(f"log limits need 0 < max part <= keep, got {self.max_part_bytes} "
                             f"and {self.keep_bytes} bytes")


class _Part:
    """The files of one part: the .tlog, the .csv and its writer."""

    def __init__(self, stem: str):
        self.stem = stem
        self.tlog = TlogWriter(stem + ".tlog")
        self.table = open(stem + ".csv", "w", newline="")
        self.rows = csv.writer(self.table)
        self.rows.writerow(CSV_COLUMNS)

    def size(self) -> int:
        return max(self.tlog.tell(), self.table.tell())

    def close(self) -> None:
        self.tlog.close()
        self.table.close()


class FlightLog:
    def __init__(self, log_dir: str | None, counters: Counters, limits: LogLimits = LogLimits()):
        self.counters = counters
        self.limits = limits
        self.paths: list[str] = []  #: every file written, in order
        self._queue: queue.Queue = queue.Queue(QUEUE_SIZE)
        self._thread: threading.Thread | None = None
        if log_dir:
            self._open(log_dir)

    def _open(self, log_dir: str) -> None:
        self._base = os.path.join(log_dir, time.strftime("skylap-%Y%m%d-%H%M%S") + f"-{os.getpid()}")
        self._dir = log_dir
        try:
            os.makedirs(log_dir, exist_ok=True)
            part = self._start_part(1)
        except OSError as exc:
            log.error("cannot write logs in %s: %s (flying without logs)", log_dir, exc)
            return
        self._thread = threading.Thread(target=self._write, args=(part,), daemon=True,
                                        name="skylap-flightlog")
        self._thread.start()
        log.info("logging to %s.{tlog,csv}", part.stem)

    def _start_part(self, number: int) -> _Part:
        part = _Part(self._base if number == 1 else f"{self._base}-{number:03d}")
        self.paths += [part.stem + ".tlog", part.stem + ".csv"]
        self._prune(keep={part.stem + ".tlog", part.stem + ".csv"})
        return part

    def _prune(self, keep: set[str]) -> None:
        """Delete the oldest skylap logs while they all exceed ``keep_bytes``."""
        files = []
        for path in glob.glob(os.path.join(self._dir, LOG_PATTERN)):
            try:
                files.append((os.path.getmtime(path), os.path.getsize(path), path))
            except OSError:
                continue  # deleted meanwhile
        total = sum(size for _, size, _ in files)
        for _, size, path in sorted(files):
            if total <= self.limits.keep_bytes:
                break
            if path in keep:
                continue
            try:
                os.remove(path)
                total -= size
                log.info("deleted old log %s (%d bytes) to stay under %d bytes", path, size,
                         self.limits.keep_bytes)
            except OSError as exc:
                log.warning("cannot delete old log %s: %s", path, exc)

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

    def _write(self, part: _Part) -> None:
        number = 1
        try:
            while (record := self._queue.get()) is not None:
                if callable(record):
                    part.rows.writerow(["" if v is None else f"{v:.4f}" if isinstance(v, float) else v
                                        for v in record()])
                else:
                    part.tlog.write(record[1], record[0])
                if part.size() >= self.limits.max_part_bytes:
                    part.close()
                    number += 1
                    part = self._start_part(number)
        except OSError as exc:
            log.error("log writing failed: %s", exc)
        finally:
            part.close()

    def close(self) -> None:
        """Write what is queued, then close the files."""
        if self._thread is not None:
            try:
                self._queue.put(None, timeout=5.0)
            except queue.Full:
                log.error("log writer stuck: %d records not written", self._queue.qsize())
            self._thread.join(timeout=10)
            self._thread = None
