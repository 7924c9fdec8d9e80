"""Counters of rejected or unusual input, by category, logged at a bounded rate.

Categories are a fixed set of names chosen by the code, never values taken from the input, so a
flood of distinct bad messages costs one integer, and the log shows at most one line per category
every ``log_every`` seconds (with the count since the last line).
"""

from __future__ import annotations

import logging
import time

log = logging.getLogger("skylap.counters")


class Counters(dict):
    """``count(category, detail)``; a ``dict`` of category -> count."""

    def __init__(self, log_every: float = 5.0):
        super().__init__()
        self.log_every = log_every
        self._logged: dict[str, tuple[float, int]] = {}

    def count(self, category: str, detail: str | None = None) -> None:
        self[category] = self.get(category, 0) + 1
        if detail is None:
            return
        now = time.monotonic()
        last, count_then = self._logged.get(category, (-float("inf"), 0))
        if now - last >= self.log_every:
            log.warning("%s: %s (%d since the last report)", category, detail, self[category] - count_then)
            self._logged[category] = (now, self[category])
