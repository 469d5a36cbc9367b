"""A real-time pacer: calls a function at a fixed rate on an absolute-deadline schedule.

Tick k is due at ``t0 + k * period`` on the given clock (any object with ``now_ns() -> int``, e.g.
``shared.clock.Clock``); deadlines do not drift with the callback's run time. A tick more than one period late
is skipped (counted in ``missed``) and the pacer resumes at the first deadline still ahead, instead of running
the overdue ticks in a burst, so a stall does not replay stale commands at full speed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from shared.errors import ConfigError
from shared.sample_ring import SampleRing

__all__ = ["NowNs", "PacerStats", "Pacer", "LATENESS_WINDOW"]

#: run ticks whose lateness is kept for the statistics (one hour at 100 Hz)
LATENESS_WINDOW = 60_000


class NowNs(Protocol):
    def now_ns(self) -> int: ...


@dataclass
class PacerStats:
    """What happened in a run.

    Attributes:
        ticks: callbacks run.
        missed: ticks skipped because they were more than one period late.
        lateness_ns: how late the callback started after its deadline, for the last
            :data:`LATENESS_WINDOW` run ticks (10 min at 100 Hz; a fixed-size ring, resident from the start) [ns]
            (``max`` in the percentiles covers the whole run).
    """

    ticks: int = 0
    missed: int = 0
    lateness_ns: SampleRing = field(default_factory=lambda: SampleRing(LATENESS_WINDOW))

    def lateness_percentiles_ms(self) -> dict[str, float]:
        """Median, p95 and max lateness [ms]."""
        if not len(self.lateness_ns):
            return {"median": 0.0, "p95": 0.0, "max": 0.0}
        a = self.lateness_ns.values() * 1e-6
        return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "max": self.lateness_ns.peak * 1e-6}


class Pacer:
    """Run ``callback(k, deadline_ns)`` at ``rate_hz`` on ``clock``.

    Args:
        clock: the operator's clock (``now_ns()`` [ns]).
        rate_hz: tick rate [Hz] (100 for operator commands).
        sleep: function sleeping a number of seconds (injected for tests; default ``time.sleep``).
    """

    def __init__(self, clock: NowNs, rate_hz: float = 100.0, *, sleep: Callable[[float], None] = time.sleep) -> None:
        if not (0.1 <= rate_hz <= 10000.0):
            raise ConfigError(f"Pacer.rate_hz = {rate_hz!r} outside [0.1, 10000] Hz")
        if not callable(getattr(clock, "now_ns", None)):
            raise ConfigError("Pacer needs a clock with a now_ns() method (e.g. shared.clock.Clock)")
        self.clock = clock
        self.rate_hz = float(rate_hz)
        self.period_ns = int(round(1e9 / rate_hz))
        self._sleep = sleep

    def run(
        self,
        callback: Callable[[int, int], bool | None],
        *,
        duration_s: float | None = None,
        max_ticks: int | None = None,
        t0_ns: int | None = None,
    ) -> PacerStats:
        """Tick until ``callback`` returns ``False``, ``duration_s`` has elapsed or ``max_ticks`` ran.

        Args:
            callback: ``callback(k, deadline_ns)``; k is the tick index (skipped ticks leave gaps), deadline_ns
                the tick's scheduled time on the clock [ns].
            duration_s: stop at the first deadline at or beyond t0 + duration_s [s].
            max_ticks: stop after this many callbacks.
            t0_ns: deadline of tick 0 (default: now).
        """
        stats = PacerStats()
        t0 = self.clock.now_ns() if t0_ns is None else int(t0_ns)
        end = None if duration_s is None else t0 + int(round(duration_s * 1e9))
        k = 0
        while True:
            deadline = t0 + k * self.period_ns
            if end is not None and deadline >= end:
                break
            if max_ticks is not None and stats.ticks >= max_ticks:
                break
            now = self.clock.now_ns()
            if now < deadline:
                self._sleep((deadline - now) * 1e-9)
                now = self.clock.now_ns()
            late = now - deadline
            if late > self.period_ns:
                # resume at the first deadline not yet past; the ticks in between are dropped
                new_k = k + int(-(-late // self.period_ns))
                n_due = new_k if end is None else min(new_k, -(-(end - t0) // self.period_ns))
                stats.missed += max(n_due - k, 0)
                k = new_k
                continue
            stats.lateness_ns.append(int(late))
            stats.ticks += 1
            if callback(k, deadline) is False:
                break
            k += 1
        return stats
