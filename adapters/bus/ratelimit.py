"""Rate-limited logging so a flood of bad messages cannot flood the log."""
from __future__ import annotations

import logging
import time


class RateLimitedLog:
    """Logs at most ``per_s`` messages per second per key; reports how many it suppressed."""

    def __init__(self, logger: logging.Logger, per_s: float = 1.0) -> None:
        self.logger = logger
        self.period = 1.0 / per_s
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def warning(self, key: str, msg: str, *args: object) -> None:
        now = time.monotonic()
        last = self._last.get(key)
        if last is not None and now - last < self.period:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return
        skipped = self._suppressed.pop(key, 0)
        self._last[key] = now
        suffix = f" ({skipped} similar suppressed)" if skipped else ""
        self.logger.warning(msg + suffix, *args)
