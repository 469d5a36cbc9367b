"""The one fixed-rate pacer of both stations: absolute deadlines, overruns counted, never drifting.

Tick ``k`` is due at ``t0 + k * period`` exactly (deadlines are never re-based on when a tick happened to
start, so the rate never drifts). A tick is *late* when its work ends after the next deadline. When the loop is
so far behind that whole deadlines have passed, they are skipped (counted in ``skipped``) rather than run in a
burst: the tick due last before now runs at once, late by less than a period. When the clock jumps backwards
by more than a period (a station clock stepped by an NTP-like correction), the grid restarts at the new now
(counted in ``restarts``) instead of sleeping out the step. Time and sleep are injected, so the arithmetic is
testable without waiting; a stop event ends a wait early.

The robot station paces its control loop with it on the monotonic clock, the operator station its 100 Hz
commands on the operator's clock.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from shared.errors import ConfigError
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
        restarts: times the grid restarted because the clock jumped backwards by more than a period.
        tick_ms: work duration of each tick (start of work to end of work) [ms], the last :data:`WINDOW` ticks.
        start_lateness_ms: how late each tick started relative to its deadline [ms], the last :data:`WINDOW` ticks.

    ``ticks``, ``late``, ``skipped`` and ``tick_ms_max`` cover the whole run; the percentiles cover the window.
    """

    ticks: int = 0
    late: int = 0
    skipped: int = 0
    restarts: int = 0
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
            raise ConfigError(f"period_ns must be > 0, got {period_ns!r}")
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

    @classmethod
    def at_rate(cls, rate_hz: float, **kwargs: Callable) -> "Pacer":
        """A pacer ticking at ``rate_hz`` [Hz] (period rounded to the nanosecond)."""
        if not 0.1 <= rate_hz <= 10_000.0:
            raise ConfigError(f"rate_hz = {rate_hz!r} outside [0.1, 10000] Hz")
        return cls(int(round(1e9 / rate_hz)), **kwargs)

    def start(self, t0_ns: int | None = None) -> None:
        """Put tick 0 at ``t0_ns`` [ns] (default: now); without it the first :meth:`wait` starts the grid now."""
        self.t0_ns = self._now() if t0_ns is None else int(t0_ns)
        self.k = -1
        self._start_ns = self._now()

    def wait(self, stop: threading.Event | None = None) -> int | None:
        """Sleep until the next tick is due and return its deadline [ns]; None when ``stop`` was set meanwhile.
        The first call starts the grid now (unless :meth:`start` placed it)."""
        now = self._now()
        if self.t0_ns is None:
            self.t0_ns, self.k = now, 0
        else:
            self.k += 1
            behind = (now - self.deadline_ns) // self.period_ns
            if behind > 0:  # whole periods missed: skip them, stay on the grid
                self.stats.skipped += int(behind)
                self.k += int(behind)
            elif now < self._start_ns - self.period_ns:  # the clock jumped backwards: restart from now
                self.stats.restarts += 1
                self.t0_ns, self.k = now, 0
            if not self._sleep_until_deadline(stop):
                return None
        self._start_ns = self._now()
        self.stats.start_lateness_ms.append((self._start_ns - self.deadline_ns) / 1e6)
        return self.deadline_ns

    def _sleep_until_deadline(self, stop: threading.Event | None) -> bool:
        """False if ``stop`` was set while waiting."""
        while True:
            remaining = self.deadline_ns - self._now()
            if remaining <= 0:
                return True
            if stop is not None:
                if stop.wait(remaining / 1e9):
                    return False
            else:
                self._sleep(remaining / 1e9)

    def done(self) -> bool:
        """Record the end of the current tick's work; returns True if it was late."""
        end = self._now()
        self.stats.ticks += 1
        self.stats.tick_ms.append((end - self._start_ns) / 1e6)
        late = end > self.deadline_ns + self.period_ns
        if late:
            self.stats.late += 1
        return late
