"""Properties of the fixed-latency video jitter buffer, checked by event-driven simulation against an oracle.

The oracle is the playout rule itself: with capture times increasing along the stream and a constant offset,
frame k is shown iff its first copy arrived no later than ``t_capture + theta + L``, and then exactly at that time.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from operator_station.jitter_buffer import DisplayEvent, FrameMeta, JitterBuffer, JitterBufferConfig, PushOutcome
from shared.errors import ConfigError, ValidationError

MS = 1_000_000
PERIOD = 33 * MS


def _simulate(buf: JitterBuffer, arrivals: list[tuple[int, FrameMeta]], t_end_ns: int) -> list[DisplayEvent]:
    """Drive the buffer as the display loop would: push at arrival times, pop at each next due time, and hand
    every event over exactly at the time it is popped (so display error = pop time - scheduled)."""
    arrivals = sorted(arrivals, key=lambda a: a[0])
    events: list[DisplayEvent] = []
    i = 0
    max_occ = 0
    while True:
        nd = buf.next_due_ns()
        na = arrivals[i][0] if i < len(arrivals) else None
        if na is None and (nd is None or nd > t_end_ns):
            break
        if na is not None and (nd is None or na < nd):
            buf.push(arrivals[i][1], na)
            max_occ = max(max_occ, sum(buf.occupancy(c) for c in buf.cameras))
            now = na
            i += 1
        else:
            assert nd is not None
            now = nd
        for ev in buf.pop_due(now):
            assert ev.scheduled_ns <= now
            buf.record_display(ev, now)
            events.append(ev)
    _simulate.max_occupancy = max_occ  # type: ignore[attr-defined]
    return events


def _frames(n: int, theta_ns: int, camera: str = "head", jitter_ns: list[int] | None = None) -> list[FrameMeta]:
    jit = jitter_ns or [0] * n
    return [FrameMeta(camera, k, 10**9 + k * PERIOD + jit[k], theta_ns, payload=k) for k in range(n)]


delays_ms = st.lists(st.integers(min_value=0, max_value=400), min_size=2, max_size=80)


@settings(max_examples=150, deadline=None)
@given(
    delays=delays_ms,
    latency_ms=st.integers(min_value=0, max_value=300),
    theta_s=st.integers(min_value=-5, max_value=5),
    capture_jitter=st.lists(st.integers(min_value=-5 * MS, max_value=5 * MS), min_size=80, max_size=80),
)
def test_reordered_input_gives_in_order_output_at_fixed_latency(delays, latency_ms, theta_s, capture_jitter):
    """Any arrival order: frames leave in sequence order, each exactly at capture + theta + L, and the shown set
    is exactly the set of frames that arrived in time (late frames never shown)."""
    n = len(delays)
    theta = theta_s * 10**9 + 123_456
    L = latency_ms * MS
    frames = _frames(n, theta, jitter_ns=capture_jitter[:n])
    arrivals = [(f.t_capture_operator_ns + d * MS, f) for f, d in zip(frames, delays)]
    buf = JitterBuffer(JitterBufferConfig(cameras=("head",)), latency_ns=L)
    events = _simulate(buf, arrivals, t_end_ns=frames[-1].t_capture_operator_ns + L + 2 * PERIOD)

    shown = [e for e in events if e.kind == "frame"]
    seqs = [e.frame.seq for e in shown]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs), "frames must leave in sequence order"
    for e in shown:
        assert e.scheduled_ns - e.frame.t_capture_operator_ns == L, "fixed latency not held"
        assert e.latency_ns == L
    on_time = {f.seq for (t, f) in arrivals if t <= f.t_capture_operator_ns + L}
    assert set(seqs) == on_time, "shown set must be exactly the frames that arrived by their playout time"
    st_ = buf.stats()
    assert st_.late_dropped == n - len(on_time)
    assert st_.shown == len(on_time)
    assert st_.display_error_ms.n == len(events)
    if events:
        assert st_.display_error_ms.max == 0.0


@settings(max_examples=100, deadline=None)
@given(
    order=st.permutations(list(range(30))),
    dup_idx=st.lists(st.integers(min_value=0, max_value=29), max_size=15),
    max_frames=st.integers(min_value=1, max_value=40),
)
def test_duplicates_dropped_and_size_bounded(order, dup_idx, max_frames):
    """Duplicated frames are counted and never shown twice; the queue never exceeds max_frames; every push
    ends up shown, late, duplicate, evicted or still queued."""
    theta = 0
    L = 500 * MS
    frames = _frames(30, theta)
    # all frames arrive in a burst, in a random order, with some sent twice
    t0 = frames[0].t_capture_operator_ns + 100 * MS
    seq_order = list(order) + list(dup_idx)
    arrivals = [(t0 + i * 1000, frames[k]) for i, k in enumerate(seq_order)]
    buf = JitterBuffer(JitterBufferConfig(cameras=("head",), max_frames=max_frames), latency_ns=L)
    outcomes = []
    for t, f in arrivals:
        outcomes.append(buf.push(f, t))
        assert buf.occupancy("head") <= max_frames
    assert outcomes.count(PushOutcome.DUPLICATE) == len(dup_idx)
    events = _simulate(buf, [], t_end_ns=frames[-1].t_capture_operator_ns + L + PERIOD)
    shown = [e.frame.seq for e in events if e.kind == "frame"]
    assert len(shown) == len(set(shown))
    s = buf.stats()
    assert s.duplicates == len(dup_idx)
    assert s.received == len(arrivals)
    assert s.received == (s.shown + s.late_dropped + s.duplicates + s.overflow_dropped + s.unscheduled_dropped
                          + buf.occupancy("head"))
    if max_frames >= 30:
        assert shown == list(range(30)) and s.overflow_dropped == 0


def test_missing_frame_gives_one_freeze_at_its_playout_time():
    """A frame that never arrives: at its (extrapolated) playout time the last frame is repeated; the freeze
    lasts one period, the frame is counted lost, and nothing is late."""
    L = 200 * MS
    frames = _frames(20, theta_ns=7 * 10**9)
    arrivals = [(f.t_capture_operator_ns + 50 * MS, f) for f in frames if f.seq != 8]
    buf = JitterBuffer(JitterBufferConfig(cameras=("head",)), latency_ns=L)
    events = _simulate(buf, arrivals, t_end_ns=frames[-1].t_capture_operator_ns + L)
    freezes = [e for e in events if e.kind == "freeze"]
    assert len(freezes) == 1
    fz = freezes[0]
    assert fz.missing_seq == 8 and fz.frame.seq == 7
    assert fz.scheduled_ns == frames[8].t_capture_operator_ns + L  # exact: the stream is strictly periodic
    s = buf.stats()
    assert (s.freezes, s.freeze_events, s.lost, s.late_dropped) == (1, 1, 1, 0)
    assert s.longest_freeze_ms == pytest.approx(PERIOD / MS)


def test_outage_repeats_last_frame_each_period_and_late_frames_are_not_lost():
    """Frames 5..9 arrive after their playout time: five freeze events (one per missing frame), one freeze
    episode of six periods, five late drops and no loss."""
    L = 100 * MS
    frames = _frames(20, theta_ns=0)
    arrivals = [(f.t_capture_operator_ns + (400 * MS if 5 <= f.seq <= 9 else 20 * MS), f) for f in frames]
    buf = JitterBuffer(JitterBufferConfig(cameras=("head",)), latency_ns=L)
    events = _simulate(buf, arrivals, t_end_ns=frames[-1].t_capture_operator_ns + L)
    freezes = [e for e in events if e.kind == "freeze"]
    assert [e.missing_seq for e in freezes] == [5, 6, 7, 8, 9]
    assert all(e.frame.seq == 4 for e in freezes)
    s = buf.stats()
    assert (s.freezes, s.late_dropped, s.lost) == (1, 5, 0)
    assert s.longest_freeze_ms == pytest.approx(5 * PERIOD / MS)


def test_latency_change_takes_effect_at_the_announced_frame_boundary():
    L1, L2 = 150 * MS, 260 * MS
    frames = _frames(30, theta_ns=-3 * 10**9)
    buf = JitterBuffer(JitterBufferConfig(cameras=("head",)), latency_ns=L1)
    eff = buf.set_latency(L2, {"head": 12})
    assert eff == {"head": 12}
    arrivals = [(f.t_capture_operator_ns + 40 * MS, f) for f in frames]
    events = _simulate(buf, arrivals, t_end_ns=frames[-1].t_capture_operator_ns + L2)
    for e in events:
        assert e.kind == "frame"
        expected = L1 if e.frame.seq < 12 else L2
        assert e.scheduled_ns - e.frame.t_capture_operator_ns == expected
    assert [e.frame.seq for e in events] == list(range(30))
    assert buf.stats().freezes == 0
    with pytest.raises(ValidationError):
        buf.set_latency(L1, {"head": 5})


def test_pass_through_before_latency_is_known_then_scheduled():
    """Before L is set frames are shown on arrival (in order); frames from the effective seq on are scheduled."""
    frames = _frames(20, theta_ns=0)
    buf = JitterBuffer(JitterBufferConfig(cameras=("head",)))
    assert buf.latency_ns() is None
    arrivals = [(f.t_capture_operator_ns + 30 * MS, f) for f in frames]
    ev1 = _simulate(buf, arrivals[:10], t_end_ns=arrivals[9][0])
    assert [e.frame.seq for e in ev1] == list(range(10))
    # out of order before L is known: shown on arrival, an older one behind it is dropped apart from "late"
    assert buf.push(FrameMeta("head", 3, frames[3].t_capture_ns, 0), arrivals[9][0]) == PushOutcome.DUPLICATE
    assert all(e.latency_ns is None and e.scheduled_ns == arrivals[e.frame.seq][0] for e in ev1)
    eff = buf.set_latency(80 * MS)
    assert eff == {"head": 10}
    ev2 = _simulate(buf, arrivals[10:], t_end_ns=frames[-1].t_capture_operator_ns + 80 * MS)
    assert [e.kind for e in ev2] == ["frame"] * 10, "the switch to a fixed latency must not count as a freeze"
    assert all(e.scheduled_ns - e.frame.t_capture_operator_ns == 80 * MS for e in ev2)
    # display-time error and glass-to-glass are measured against the schedule: pass-through events are left out
    assert buf.stats().display_error_ms.n == len(ev2) and buf.stats().glass_to_glass_ms.n == len(ev2)


def test_two_cameras_are_scheduled_independently_and_merged_in_time_order():
    L = 120 * MS
    head = _frames(15, theta_ns=0, camera="head")
    ext = [FrameMeta("external", k, f.t_capture_ns + 5 * MS, 0) for k, f in enumerate(head)]
    rng = np.random.default_rng(3)
    arrivals = [(f.t_capture_operator_ns + int(rng.uniform(10, 90)) * MS, f) for f in head + ext]
    buf = JitterBuffer(JitterBufferConfig(cameras=("head", "external")), latency_ns=L)
    events = _simulate(buf, arrivals, t_end_ns=ext[-1].t_capture_operator_ns + L)
    times = [e.scheduled_ns for e in events]
    assert times == sorted(times)
    for cam in ("head", "external"):
        assert [e.frame.seq for e in events if e.camera == cam] == list(range(15))
    with pytest.raises(ValidationError, match="configured streams"):
        buf.push(FrameMeta("left_eye", 0, 0, 0), 0)


def test_glass_to_glass_is_latency_plus_display_error():
    L = 90 * MS
    frames = _frames(10, theta_ns=42 * MS)
    buf = JitterBuffer(JitterBufferConfig(cameras=("head",)), latency_ns=L)
    for f in frames:
        buf.push(f, f.t_capture_operator_ns + 10 * MS)
    late_by = 2 * MS
    for ev in buf.pop_due(frames[-1].t_capture_operator_ns + L):
        buf.record_display(ev, ev.scheduled_ns + late_by)
    s = buf.stream_stats("head")
    assert s.glass_to_glass_ms.p50 == pytest.approx((L + late_by) / MS)
    assert s.display_error_ms.max == pytest.approx(late_by / MS)
    assert s.arrival_margin_ms.p50 == pytest.approx(80.0)
    assert s.latency_ms == pytest.approx(90.0)
    assert s.occupancy_max == 10 and s.occupancy_mean == pytest.approx(5.5)  # 1, 2, ..., 10 queued


def test_config_is_validated():
    with pytest.raises(ConfigError):
        JitterBufferConfig(cameras=())
    with pytest.raises(ConfigError):
        JitterBufferConfig(cameras=("a", "a"))
    with pytest.raises(ConfigError):
        JitterBufferConfig(max_frames=0)
    with pytest.raises(ValidationError):
        JitterBuffer(latency_ns=-1)


def test_out_of_order_before_latency_is_known_is_not_counted_late():
    buf = JitterBuffer(JitterBufferConfig(cameras=("head",)))
    f = _frames(6, theta_ns=0)
    t = f[5].t_capture_ns + 50 * MS
    assert buf.push(f[5], t) == PushOutcome.QUEUED
    assert [e.frame.seq for e in buf.pop_due(t)] == [5]
    assert buf.push(f[4], t + 1) == PushOutcome.LATE
    s = buf.stats()
    assert (s.unscheduled_dropped, s.late_dropped, s.late_drop_rate) == (1, 0, 0.0)


def test_freeze_times_follow_the_estimated_frame_period():
    """With a 50 ms capture period (not the 30 Hz default) the freeze for a missing frame is placed one
    estimated period after the last shown frame."""
    L = 100 * MS
    frames = [FrameMeta("head", k, 10**9 + k * 50 * MS, 0) for k in range(12)]
    arrivals = [(f.t_capture_operator_ns + 10 * MS, f) for f in frames if f.seq != 9]
    buf = JitterBuffer(JitterBufferConfig(cameras=("head",)), latency_ns=L)
    events = _simulate(buf, arrivals, t_end_ns=frames[-1].t_capture_operator_ns + L)
    fz = [e for e in events if e.kind == "freeze"]
    assert len(fz) == 1 and fz[0].scheduled_ns == frames[9].t_capture_operator_ns + L


def test_a_restarted_robot_numbering_from_zero_is_shown_at_its_playout_times_and_nothing_is_forgotten():
    """The robot restarts 5 s after its 300th frame and numbers frames from 0 again: the new run's frames are
    shown exactly at capture + theta + L (not dropped as duplicates or as older than the last shown), the
    lost frames of the first run stay counted, and a late copy of an old frame is still just late."""
    L, theta = 200 * MS, 3 * 10**9
    buf = JitterBuffer(JitterBufferConfig(), latency_ns=L)
    first = [f for f in _frames(300, theta) if f.seq != 100]  # frame 100 never arrives: 1 lost
    t_restart = first[-1].t_capture_ns + 5 * 10**9
    second = [FrameMeta("head", k, t_restart + k * PERIOD, theta + 2 * MS, payload=("new", k)) for k in range(60)]
    arrivals = [(f.t_capture_operator_ns + 50 * MS, f) for f in first]
    arrivals += [(f.t_capture_operator_ns + 50 * MS, f) for f in second]
    arrivals.append((second[10].t_capture_operator_ns + 60 * MS, first[150]))  # a stale copy of the old run
    events = _simulate(buf, arrivals, t_end_ns=second[-1].t_capture_operator_ns + L + 1)
    shown = [e for e in events if e.kind == "frame"]
    new = [e for e in shown if isinstance(e.frame.payload, tuple)]
    assert [e.frame.seq for e in new] == list(range(60))
    for e in new:
        assert e.scheduled_ns == e.frame.t_capture_operator_ns + L
    c = buf.counters("head")
    assert c["stream_restarts"] == 1
    assert c["lost"] == 1
    assert c["shown"] == 299 + 60
    assert c["duplicates"] + c["late_dropped"] == 1  # the stale copy, nothing of the new run


def test_reordering_within_one_stream_never_looks_like_a_restart():
    """Frames arriving up to 600 ms out of order (older numbers, older captures) are late or queued, never a
    restart."""
    rng = np.random.default_rng(3)
    frames = _frames(200, 0)
    arrivals = [(f.t_capture_ns + int(rng.uniform(0, 600)) * MS, f) for f in frames]
    buf = JitterBuffer(JitterBufferConfig(), latency_ns=300 * MS)
    _simulate(buf, arrivals, t_end_ns=frames[-1].t_capture_ns + 10**9)
    assert buf.counters("head")["stream_restarts"] == 0


def test_lost_frames_stay_counted_when_old_sequence_numbers_are_pruned():
    cfg = JitterBufferConfig(seen_window=16)
    buf = JitterBuffer(cfg, latency_ns=100 * MS)
    frames = [f for f in _frames(200, 0) if f.seq % 10 != 5]  # 20 never arrive
    _simulate(buf, [(f.t_capture_ns + 10 * MS, f) for f in frames], t_end_ns=frames[-1].t_capture_ns + 10**9)
    assert buf.counters("head")["lost"] == 20
