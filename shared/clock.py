"""Station clocks: monotonic time with an optional artificial offset and drift.

Each station stamps everything with its own :class:`MonotonicClock`. On one machine both stations share
CLOCK_MONOTONIC; giving one of them an offset and a drift makes the two behave like unsynchronised hosts, so
clock synchronisation is testable on one host. :meth:`MonotonicClock.step` changes the offset at run time
(what an NTP step looks like on a real host).
"""

from __future__ import annotations

import threading
import time
from typing import Callable, Protocol

__all__ = ["Clock", "MonotonicClock", "ManualClock"]


class Clock(Protocol):
    """Anything that tells the time in integer nanoseconds."""

    def now_ns(self) -> int: ...


class MonotonicClock:
    """``now_ns() = m + offset_ns + drift_ppm * 1e-6 * (m - m0)`` with ``m`` = time.monotonic_ns().

    Args:
        offset_ns: constant offset added to the monotonic clock [ns].
        drift_ppm: rate error [parts per million]; positive runs fast.
        source: the underlying monotonic time source [ns] (injectable for tests).
    """

    def __init__(
        self, offset_ns: int = 0, drift_ppm: float = 0.0, *, source: Callable[[], int] = time.monotonic_ns
    ) -> None:
        self._source = source
        self._m0 = source()
        self._offset_ns = int(offset_ns)
        self._drift = float(drift_ppm) * 1e-6
        self._lock = threading.Lock()

    @property
    def offset_ns(self) -> int:
        return self._offset_ns

    @property
    def drift_ppm(self) -> float:
        return self._drift * 1e6

    def now_ns(self) -> int:
        m = self._source()
        return m + self._offset_ns + int(self._drift * (m - self._m0))

    def to_monotonic_ns(self, t_ns: int) -> int:
        """The monotonic time at which this clock reads ``t_ns`` (for sleeping until a clock time)."""
        return self._m0 + int(round((t_ns - self._offset_ns - self._m0) / (1.0 + self._drift)))

    def step(self, delta_ns: int) -> None:
        """Step the clock by ``delta_ns`` (an NTP-like step on a real host)."""
        with self._lock:
            self._offset_ns += int(delta_ns)


class ManualClock:
    """A clock that only moves when told to (for tests of pure algorithms)."""

    def __init__(self, t_ns: int = 0) -> None:
        self.t_ns = int(t_ns)

    def now_ns(self) -> int:
        return self.t_ns

    def advance(self, dt_ns: int) -> None:
        self.t_ns += int(dt_ns)
