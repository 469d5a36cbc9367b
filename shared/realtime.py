"""Real-time scheduling for latency-critical processes (the emulator's release thread, benchmark peers).

On a loaded or virtualised 2-core machine a thread waking from a timed wait is late by 1 to 4 ms at the 99th
percentile under the default scheduler; with SCHED_FIFO it is about 0.2 ms. Call :func:`try_realtime`
*before* opening Zenoh sessions: threads started afterwards (Zenoh's runtime included) inherit the policy.
Needs root or CAP_SYS_NICE (or an rtprio limit); without it the process simply keeps the default scheduler.
"""

from __future__ import annotations

import logging
import os

__all__ = ["try_realtime"]

log = logging.getLogger(__name__)


def try_realtime(priority: int = 10) -> bool:
    """Switch the calling thread (and the threads it starts later) to SCHED_FIFO at ``priority`` (1-99).

    Returns True on success, False (with a log line saying why) when not permitted or not supported.
    """
    if not 1 <= priority <= 99:
        raise ValueError(f"priority {priority!r} must be in [1, 99]")
    if not hasattr(os, "sched_setscheduler"):
        log.info("real-time scheduling is not available on this platform")
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as e:
        log.info("real-time scheduling refused (%s): run as root or grant CAP_SYS_NICE; continuing without", e)
        return False
    return True
