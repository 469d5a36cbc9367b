"""The display thread wakes at each frame's playout time (not on a grid) and measures its own error."""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from operator_station.display_loop import DisplayLoop
from operator_station.jitter_buffer import FrameMeta, JitterBuffer, JitterBufferConfig
from shared.clock import MonotonicClock
from shared.errors import ConfigError

MS = 1_000_000


def test_wakes_at_irregular_playout_times_and_hands_over_in_order():
    clock = MonotonicClock(offset_ns=2_000_000_000)
    L = 60 * MS
    buf = JitterBuffer(JitterBufferConfig(cameras=("head",), frame_period_ns=50 * MS), latency_ns=L)
    cond = threading.Condition()
    handed: list[tuple[int, int, int]] = []
    loop = DisplayLoop(buf, clock, [lambda ev, t: handed.append((ev.frame.seq, ev.scheduled_ns, t))], cond)
    rng = np.random.default_rng(1)
    gaps_ms = rng.uniform(7, 45, size=25)  # irregular capture times: no fixed grid could hit them
    t0 = clock.now_ns() + 20 * MS
    captures = (t0 + np.cumsum(gaps_ms) * MS).astype(np.int64)
    loop.start()
    try:
        # everything is pushed at once, in reverse order, well before it is due
        with cond:
            for k in reversed(range(len(captures))):
                buf.push(FrameMeta("head", k, int(captures[k]), 0), clock.now_ns())
        loop.notify()
        deadline = time.monotonic() + 5
        while len(handed) < len(captures) and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        loop.stop()
    assert [h[0] for h in handed] == list(range(len(captures)))
    assert [h[1] for h in handed] == [int(c) + L for c in captures]
    errors_ms = np.array([(t - s) / MS for _, s, t in handed])
    assert errors_ms.min() >= 0.0, "never handed over before its playout time"
    assert np.median(errors_ms) < 2.0  # loose: the machine is shared; the bench reports the real figure
    s = buf.stats()
    assert s.display_error_ms.n == len(captures) and s.freezes == 0
    assert not loop.running


def test_a_sink_failure_does_not_stop_playout():
    clock = MonotonicClock()
    buf = JitterBuffer(JitterBufferConfig(cameras=("head",)), latency_ns=5 * MS)
    cond = threading.Condition()
    seen: list[int] = []

    def bad(ev, t):
        raise RuntimeError("viewer broke")

    loop = DisplayLoop(buf, clock, [bad, lambda ev, t: ev.kind == "frame" and seen.append(ev.frame.seq)], cond)
    loop.start()
    try:
        for k in range(3):
            with cond:
                buf.push(FrameMeta("head", k, clock.now_ns(), 0), clock.now_ns())
            loop.notify()
            time.sleep(0.04)
        time.sleep(0.05)
    finally:
        loop.stop()
    assert seen[:3] == [0, 1, 2]
    assert loop.sink_errors >= 3


def test_realtime_priority_is_applied_to_the_display_thread_or_the_failure_says_how_to_fix():
    clock = MonotonicClock()
    buf = JitterBuffer(JitterBufferConfig(cameras=("head",)), latency_ns=2 * MS)
    cond = threading.Condition()
    policies: list[int] = []
    reset_flag = getattr(os, "SCHED_RESET_ON_FORK", 0)
    loop = DisplayLoop(buf, clock, [lambda ev, t: policies.append(os.sched_getscheduler(0) & ~reset_flag)], cond,
                       realtime_priority=5)
    loop.start()
    try:
        with cond:
            buf.push(FrameMeta("head", 0, clock.now_ns(), 0), clock.now_ns())
        loop.notify()
        deadline = time.monotonic() + 2
        while not policies and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        loop.stop()
    assert policies, "the sink never ran"
    if loop.realtime_error is None:
        assert policies[0] == os.SCHED_FIFO
        assert os.sched_getscheduler(0) & ~reset_flag != os.SCHED_FIFO, "only the display thread may change"
    else:
        assert "CAP_SYS_NICE" in loop.realtime_error and policies[0] != os.SCHED_FIFO
    with pytest.raises(ConfigError):
        DisplayLoop(buf, clock, [], cond, realtime_priority=0)
