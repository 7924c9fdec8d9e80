"""The fixed-rate scheduler and its statistics.

Ticks sit on a grid of the monotonic clock; a tick that wakes more than a period late skips the
lost slots (counted as missed deadlines) rather than bunching up. Statistics are kept in
fixed-size ring buffers, so a daemon that runs for days uses the same memory as one that runs
for a minute; percentiles are over the last ``capacity`` samples.

The processes that own a loop (``skylap serve``, ``fly``, ``sitl``) run it with :func:`run`, on
an event loop whose timers wake to the microsecond (:func:`precise_event_loop`).
"""

from __future__ import annotations

import asyncio
import selectors
import time
from typing import AsyncIterator, Awaitable, TypeVar

import numpy as np

T = TypeVar("T")


class Ring:
    """The last ``capacity`` floats."""

    def __init__(self, capacity: int):
        self._data = np.empty(capacity)
        self._n = 0

    def append(self, value: float) -> None:
        self._data[self._n % len(self._data)] = value
        self._n += 1

    def values(self) -> np.ndarray:
        return self._data[:min(self._n, len(self._data))]



class LoopStats:
    """Tick period, estimate-to-command latency and compute time, in seconds."""

    def __init__(self, rate_hz: float, capacity: int = 60_000):
        self.rate_hz = rate_hz
        self.periods, self.latencies, self.computes = Ring(capacity), Ring(capacity), Ring(capacity)
        self.missed = 0
        self.ticks = 0

    def summary(self) -> dict:
        def pct(values: np.ndarray, q: float) -> float:
            return float(np.percentile(values, q) * 1000) if len(values) else float("nan")

        jitter = np.abs(self.periods.values() - 1 / self.rate_hz)
        latencies, computes = self.latencies.values(), self.computes.values()
        return {"rate_hz": self.rate_hz, "ticks": self.ticks, "missed_deadlines": self.missed,
                "period_jitter_p50_ms": pct(jitter, 50), "period_jitter_p99_ms": pct(jitter, 99),
                "latency_p50_ms": pct(latencies, 50), "latency_p99_ms": pct(latencies, 99),
                "compute_p50_ms": pct(computes, 50), "compute_p99_ms": pct(computes, 99),
                "compute_max_ms": pct(computes, 100)}


async def fixed_rate(rate_hz: float, stats: LoopStats) -> AsyncIterator[tuple[float, float]]:
    """Yield (wake-up time, seconds of ticks skipped before it) for each tick on the ``rate_hz``
    grid, recording periods and misses."""
    period = 1.0 / rate_hz
    start = time.monotonic()
    k, last = 0, None
    while True:
        k += 1
        wake = start + k * period
        delay = wake - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)
        now = time.monotonic()
        missed = int((now - wake) / period)  # slots lost to lateness: skip to the next on the grid
        stats.missed += missed
        k += missed
        if last is not None:
            stats.periods.append(now - last)
        last = now
        yield now, missed * period


def precise_event_loop() -> asyncio.AbstractEventLoop:
    """An asyncio loop on select(2), whose timeout is in microseconds. asyncio's default selector,
    epoll, rounds every timeout up to a whole millisecond (``selectors.EpollSelector.select``),
    so each tick woke 0-1 ms late, a different amount each time: on this machine a 10 ms grid's
    lateness read 1.29 ms p50 and 2.22 ms p99 on epoll, 0.30 and 0.35 ms on select. A daemon
    watches a few sockets, where select's cost per call is nothing; it takes descriptors below
    FD_SETSIZE (1024), which a process of a few sockets has."""
    return asyncio.SelectorEventLoop(selectors.SelectSelector())


def run(main: Awaitable[T]) -> T:
    """``asyncio.run(main)`` on :func:`precise_event_loop`."""
    with asyncio.Runner(loop_factory=precise_event_loop) as runner:
        return runner.run(main)
