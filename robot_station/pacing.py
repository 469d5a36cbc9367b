"""Fixed-rate pacing on absolute deadlines of a monotonic clock: overruns counted, never drifting.

Tick ``k`` is due at ``t0 + k * period`` exactly (deadlines are never re-based on when a tick happened to
start, so the rate never drifts). A tick is *late* when its work ends after the next deadline. When the loop is
so far behind that whole deadlines have passed, they are skipped (counted in ``skipped``) rather than run in a
burst. Time and sleep are injected, so the arithmetic is testable without waiting.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from shared.sample_ring import SampleRing

__all__ = ["Pacer", "PacerStats", "WINDOW"]

#: samples kept for the timing percentiles (the last 10 min at 100 Hz; 480 kB a series, resident from the start)
WINDOW = 60_000


@dataclass
class PacerStats:
    """Per-tick timings of a paced loop.

    Attributes:
        ticks: ticks run.
        late: ticks whose work ended after the next deadline.
        skipped: deadlines skipped because the loop was more than a period behind.
        tick_ms: work duration of each tick (start of work to end of work) [ms], the last :data:`WINDOW` ticks.
        start_lateness_ms: how late each tick started relative to its deadline [ms], the last :data:`WINDOW` ticks.

    ``ticks``, ``late``, ``skipped`` and ``tick_ms_max`` cover the whole run; the percentiles cover the window.
    """

    ticks: int = 0
    late: int = 0
    skipped: int = 0
    tick_ms: SampleRing = field(default_factory=lambda: SampleRing(WINDOW))
    start_lateness_ms: SampleRing = field(default_factory=lambda: SampleRing(WINDOW))

    def summary(self) -> dict[str, float | int]:
        t = self.tick_ms.values() if len(self.tick_ms) else np.zeros(1)
        s = self.start_lateness_ms.values() if len(self.start_lateness_ms) else np.zeros(1)
        return {
            "ticks": self.ticks,
            "late_ticks": self.late,
            "skipped_deadlines": self.skipped,
            "late_tick_fraction": self.late / max(1, self.ticks),
            "tick_ms_p50": float(np.percentile(t, 50)),
            "tick_ms_p99": float(np.percentile(t, 99)),
            "tick_ms_max": float(self.tick_ms.peak) if len(self.tick_ms) else 0.0,
            "start_lateness_ms_p50": float(np.percentile(s, 50)),
            "start_lateness_ms_p99": float(np.percentile(s, 99)),
        }


class Pacer:
    """Absolute-deadline pacing.

    Args:
        period_ns: tick period [ns].
        now_ns: monotonic time source [ns].
        sleep: sleep function taking seconds.
    """

    def __init__(self, period_ns: int, *, now_ns: Callable[[], int] = time.monotonic_ns,
                 sleep: Callable[[float], None] = time.sleep) -> None:  # fmt: skip
        if period_ns <= 0:
            raise ValueError(f"period_ns must be > 0, got {period_ns!r}")
        self.period_ns = int(period_ns)
        self._now = now_ns
        self._sleep = sleep
        self.t0_ns: int | None = None
        self.k = 0
        self.stats = PacerStats()
        self._start_ns = 0

    @property
    def deadline_ns(self) -> int:
        """The deadline of the current tick [ns]."""
        assert self.t0_ns is not None
        return self.t0_ns + self.k * self.period_ns

    def wait(self) -> int:
        """Sleep until the next tick is due and return its deadline [ns]. The first call starts the grid now."""
        now = self._now()
        if self.t0_ns is None:
            self.t0_ns = now
            self.k = 0
        else:
            self.k += 1
            behind = (now - self.deadline_ns) // self.period_ns
            if behind > 0:  # whole periods missed: skip them, stay on the grid
                self.stats.skipped += int(behind)
                self.k += int(behind)
            while True:
                remaining = self.deadline_ns - self._now()
                if remaining <= 0:
                    break
                self._sleep(remaining / 1e9)
        self._start_ns = self._now()
        self.stats.start_lateness_ms.append((self._start_ns - self.deadline_ns) / 1e6)
        return self.deadline_ns

    def done(self) -> bool:
        """Record the end of the current tick's work; returns True if it was late."""
        end = self._now()
        self.stats.ticks += 1
        self.stats.tick_ms.append((end - self._start_ns) / 1e6)
        late = end > self.deadline_ns + self.period_ns
        if late:
            self.stats.late += 1
        return late
