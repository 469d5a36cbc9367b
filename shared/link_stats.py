"""Counters and summary statistics for the links: rejections by reason (with rate-limited logging) and
running delay statistics over a bounded window.

Pure apart from logging; thread-safe (the links update them from Zenoh callback threads).
"""

from __future__ import annotations

import logging
import math
import threading
from collections import Counter, deque
from typing import Callable

import numpy as np

__all__ = ["RejectionCounter", "WindowStats"]


class RejectionCounter:
    """Counts rejected payloads by reason and logs at most one line per reason per ``log_period_s``.

    Args:
        logger: where to log (warning level).
        what: what is being rejected, for the log line ("command", "pong", ...).
        log_period_s: shortest interval between two log lines of one reason [s].
        now_s: time source for rate limiting [s] (injectable for tests).
    """

    def __init__(
        self,
        logger: logging.Logger,
        what: str,
        *,
        log_period_s: float = 5.0,
        now_s: Callable[[], float] | None = None,
    ) -> None:
        import time

        self._logger = logger
        self._what = what
        self._period_s = float(log_period_s)
        self._now_s = now_s or time.monotonic
        self._counts: Counter[str] = Counter()
        self._last_log_s: dict[str, float] = {}
        self._suppressed: Counter[str] = Counter()
        self._lock = threading.Lock()

    def reject(self, reason: str, detail: str = "") -> None:
        """Count one rejection of ``reason``; log it unless one was logged less than a period ago."""
        with self._lock:
            self._counts[reason] += 1
            now = self._now_s()
            last = self._last_log_s.get(reason)
            if last is not None and now - last < self._period_s:
                self._suppressed[reason] += 1
                return
            suppressed = self._suppressed.pop(reason, 0)
            self._last_log_s[reason] = now
        more = f" (+{suppressed} more since the last report)" if suppressed else ""
        self._logger.warning("dropped %s: %s%s%s", self._what, reason, f": {detail}" if detail else "", more)

    def counts(self) -> dict[str, int]:
        """Rejections so far by reason."""
        with self._lock:
            return dict(self._counts)

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self._counts.values())


class WindowStats:
    """Summary statistics of the last ``maxlen`` values of a quantity (e.g. a delay in ms)."""

    def __init__(self, maxlen: int = 2048) -> None:
        self._values: deque[float] = deque(maxlen=maxlen)
        self._count = 0
        self._lock = threading.Lock()

    def add(self, value: float) -> None:
        with self._lock:
            self._values.append(float(value))
            self._count += 1

    @property
    def count(self) -> int:
        """Values added since creation (not only those in the window)."""
        return self._count

    def summary(self) -> dict[str, float]:
        """``{"n", "mean", "std", "min", "p50", "p95", "p99", "max"}`` of the window (NaN when empty)."""
        with self._lock:
            a = np.array(self._values, dtype=np.float64)
        if a.size == 0:
            nan = math.nan
            return {"n": 0, "mean": nan, "std": nan, "min": nan, "p50": nan, "p95": nan, "p99": nan, "max": nan}
        p50, p95, p99 = np.percentile(a, [50, 95, 99])
        return {
            "n": int(a.size),
            "mean": float(a.mean()),
            "std": float(a.std(ddof=1)) if a.size > 1 else 0.0,
            "min": float(a.min()),
            "p50": float(p50),
            "p95": float(p95),
            "p99": float(p99),
            "max": float(a.max()),
        }
