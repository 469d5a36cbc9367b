"""The display thread: wakes at each frame's playout time and hands the frame to the sinks.

It is not a fixed-rate loop: it waits on a condition variable until the jitter buffer's next due time
(:meth:`JitterBuffer.next_due_ns`), or until :meth:`DisplayLoop.notify` says a frame arrived (which may be due
earlier). When it wakes it pops every due event, reads the clock once per event *just before* handing it to the
sinks (the viewer and the recorder), and reports that time to the buffer: display-time error = hand-off time -
scheduled playout time. NETWORK.md: a condition-variable wait had a far better release-time tail than busy
spinning or asyncio's call_at on these 2-core machines. Sinks must be quick (the pipeline's sink only queues
the event for the view thread); a sink's exception stops nothing, it is counted.
"""

from __future__ import annotations

import logging
import os
import threading
from typing import Callable, Sequence

from operator_station.jitter_buffer import DisplayEvent, JitterBuffer
from shared.clock import Clock
from shared.errors import ConfigError

__all__ = ["DisplaySink", "DisplayLoop"]

log = logging.getLogger(__name__)

#: called with the event and the operator time it is handed over [ns]
DisplaySink = Callable[[DisplayEvent, int], None]


class DisplayLoop:
    """Owns the thread that plays the jitter buffer out.

    Args:
        buffer: the jitter buffer; every access goes through ``cond``'s lock.
        clock: the operator's clock (the one the buffer's times are on).
        sinks: called in order for each event, outside the lock.
        cond: condition variable guarding ``buffer`` (shared with whoever pushes frames).
        max_wait_s: longest single wait [s] (so a stop is noticed even if nobody notifies).
        realtime_priority: run the display thread with SCHED_FIFO at this priority, 1..99 (Linux; needs root
            or CAP_SYS_NICE); None: normal scheduling. On a saturated machine this keeps the wake-up from
            waiting for a CPU; it cannot help while another thread of the process holds the GIL.
    """

    def __init__(
        self,
        buffer: JitterBuffer,
        clock: Clock,
        sinks: Sequence[DisplaySink],
        cond: threading.Condition,
        *,
        max_wait_s: float = 0.5,
        realtime_priority: int | None = None,
    ) -> None:
        if not 0.001 <= max_wait_s <= 10.0:
            raise ConfigError(f"max_wait_s={max_wait_s!r} must be in [0.001, 10] s")
        if realtime_priority is not None and not 1 <= realtime_priority <= 99:
            raise ConfigError(f"realtime_priority={realtime_priority!r} must be in [1, 99] (or None)")
        self._priority = realtime_priority
        self.realtime_error: str | None = None
        self._buffer = buffer
        self._clock = clock
        self._sinks = list(sinks)
        self._cond = cond
        self._max_wait_s = float(max_wait_s)
        self._stop = False
        self._thread: threading.Thread | None = None
        self.events_handed = 0
        self.sink_errors = 0
        self.wakeups = 0

    def start(self) -> None:
        if self._thread is not None:
            raise ConfigError("display loop already started")
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="display-loop", daemon=True)
        self._thread.start()

    def notify(self) -> None:
        """Tell the loop the buffer changed (call with or without holding the lock)."""
        with self._cond:
            self._cond.notify_all()

    def stop(self, timeout_s: float = 5.0) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)
            self._thread = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _set_realtime(self) -> None:
        assert self._priority is not None
        try:  # pid 0 = the calling thread on Linux
            os.sched_setscheduler(0, os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0),
                                  os.sched_param(self._priority))
        except (AttributeError, PermissionError, OSError) as e:
            self.realtime_error = (
                f"cannot run the display thread with SCHED_FIFO priority {self._priority}: {e}; run as root or "
                "grant CAP_SYS_NICE, or leave the priority off"
            )
            log.warning(self.realtime_error)

    def _run(self) -> None:
        if self._priority is not None:
            self._set_realtime()
        buf, clock, cond = self._buffer, self._clock, self._cond
        while True:
            with cond:
                if self._stop:
                    return
                now = clock.now_ns()
                events = buf.pop_due(now)
                if not events:
                    due = buf.next_due_ns()
                    timeout = self._max_wait_s if due is None else min(max(due - now, 0) / 1e9, self._max_wait_s)
                    if timeout > 0:
                        cond.wait(timeout)
                        self.wakeups += 1
                    continue
            for ev in events:
                t_display = clock.now_ns()
                for sink in self._sinks:
                    try:
                        sink(ev, t_display)
                    except Exception:  # a viewer problem must not stop the playout
                        self.sink_errors += 1
                        log.exception("display sink failed on %s frame of %s", ev.kind, ev.camera)
                with cond:
                    buf.record_display(ev, t_display)
                self.events_handed += 1
