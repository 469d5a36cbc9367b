"""The video figures of a window (lab/video_windows.py) against the real jitter buffer's own counters and
against hand-counted cases."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from operator_station.jitter_buffer import FrameMeta, JitterBuffer, JitterBufferConfig
from shared.errors import ValidationError
from lab.video_windows import CameraStream, freeze_episodes, split_restarts, video_window_figures

MS = 1_000_000
PERIOD = 33_333_333


def _run_buffer(seed: int, *, latency_ms: float = 800.0, outage: tuple[float, float] = (3.0, 4.5),
                n_frames: int = 240, pass_through_frames: int = 0, restart_at: int | None = None):  # fmt: skip
    """A 30 Hz stream with Normal(700, 100) ms delays (some later than L; the last 15 frames 300 ms), a duplicate every 50 frames and an
    outage (frames captured in it never arrive), through the real JitterBuffer stepped every millisecond.
    With ``restart_at`` the robot restarts before that frame: later frames are numbered from 0 again and
    captured 5 s later. Returns the buffer and the logged input and output as a CameraStream."""
    rng = np.random.default_rng(seed)
    buf = JitterBuffer(JitterBufferConfig(cameras=("head",), frame_period_ns=PERIOD),
                       latency_ns=None if pass_through_frames else int(latency_ms * MS))  # fmt: skip
    arrivals: list[tuple[int, int]] = []
    gap = 5 * 10**9

    def seq_cap(k: int) -> tuple[int, int]:
        if restart_at is None or k < restart_at:
            return k, k * PERIOD
        return k - restart_at, k * PERIOD + gap

    for k in range(n_frames):
        t_cap = seq_cap(k)[1]
        if outage[0] * 1e9 <= t_cap < outage[1] * 1e9:
            continue
        # the last frames arrive early: every frame is then shown or dropped (none left unresolved at the end)
        d = int((max(50.0, rng.normal(700.0, 100.0)) if k < n_frames - 15 else 300.0) * MS)
        arrivals.append((t_cap + d, k))
        if k % 50 == 7:
            arrivals.append((t_cap + d + 5 * MS, k))  # a duplicate
    arrivals.sort()
    log_t, log_q, log_c, ev_t, ev_fz, ev_q, ev_s = [], [], [], [], [], [], []
    i = 0
    t_end = arrivals[-1][0] + int(2 * latency_ms * MS)
    for now in range(0, t_end, MS):
        while i < len(arrivals) and arrivals[i][0] <= now:
            t_arr, k = arrivals[i]
            if pass_through_frames and k == pass_through_frames:
                buf.set_latency(int(latency_ms * MS))
            q, t_cap = seq_cap(k)
            buf.push(FrameMeta("head", q, t_cap, 0), t_arr)
            log_t.append(t_arr)
            log_q.append(q)
            log_c.append(t_cap)
            i += 1
        for ev in buf.pop_due(now):
            buf.record_display(ev, now)
            ev_t.append(ev.scheduled_ns)
            ev_fz.append(ev.kind == "freeze")
            ev_q.append(ev.frame.seq)
            ev_s.append(ev.latency_ns is not None)
    stream = CameraStream("head", np.array(log_t), np.array(log_q), np.array(ev_t), np.array(ev_fz, dtype=bool),
                          np.array(ev_q), np.array(ev_s, dtype=bool), t_end,
                          np.array(log_c) if restart_at is not None else None)  # fmt: skip
    return buf, stream, t_end


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), latency_ms=st.sampled_from([650.0, 800.0, 900.0]))
def test_whole_stream_equals_the_buffers_counters(seed: int, latency_ms: float) -> None:
    buf, stream, t_end = _run_buffer(seed, latency_ms=latency_ms)
    s = buf.stats(t_end).stream("head")
    f = video_window_figures([stream], 0, t_end + 1)
    assert f.frames_received == s.received
    assert f.duplicates == s.duplicates
    assert f.late_dropped + f.unresolved == s.late_dropped + s.overflow_dropped
    assert f.unresolved == 0
    assert f.frames_lost == s.lost
    assert f.freezes == s.freezes
    assert f.longest_freeze_s * 1e3 == pytest.approx(s.longest_freeze_ms, abs=1e-6)
    assert f.total_freeze_s * 1e3 == pytest.approx(s.total_freeze_ms, abs=1e-6)
    assert f.frames_shown == s.shown


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10_000), restart_at=st.integers(60, 180))
def test_a_robot_restart_splits_the_stream_as_the_buffer_does(seed: int, restart_at: int) -> None:
    """Frames numbered from 0 again after a restart: the figures over the pieces equal the buffer's counters."""
    buf, stream, t_end = _run_buffer(seed, n_frames=300, restart_at=restart_at)
    s = buf.stats(t_end).stream("head")
    assert buf.counters("head")["stream_restarts"] == 1
    assert len(split_restarts(stream)) == 2
    f = video_window_figures([stream], 0, t_end + 1)
    assert f.frames_received == s.received
    assert f.duplicates == s.duplicates
    assert f.late_dropped + f.unresolved == s.late_dropped + s.overflow_dropped
    assert f.frames_lost == s.lost
    assert f.freezes == s.freezes
    assert f.longest_freeze_s * 1e3 == pytest.approx(s.longest_freeze_ms, abs=1e-6)
    assert f.frames_shown == s.shown


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000), cut_s=st.floats(0.5, 8.0))
def test_counts_add_up_over_adjacent_windows(seed: int, cut_s: float) -> None:
    _, stream, t_end = _run_buffer(seed)
    cut = int(cut_s * 1e9)
    a, b = video_window_figures([stream], 0, cut), video_window_figures([stream], cut, t_end + 1)
    whole = video_window_figures([stream], 0, t_end + 1)
    for name in ("frames_received", "late_dropped", "duplicates", "frames_lost", "freezes", "frames_shown"):
        assert getattr(a, name) + getattr(b, name) == getattr(whole, name), name
    assert max(a.longest_freeze_s, b.longest_freeze_s) == pytest.approx(whole.longest_freeze_s)


def test_outage_window_holds_the_long_freeze() -> None:
    # frames captured in [3.0, 4.5) s never arrive: the screen freezes from the first missing frame's playout
    # (3.0 s + L) until the next frame's (4.5 s + L): 1.5 s; the buffer counts them lost when that frame is shown
    _, stream, t_end = _run_buffer(3, outage=(3.0, 4.5))
    k0, k1 = int(np.ceil(3.0e9 / PERIOD)), int(np.ceil(4.5e9 / PERIOD))
    f = video_window_figures([stream], int(3.5e9), int(6e9))
    longest = max(f.episodes, key=lambda e: e.duration_ns)
    assert longest.t_start_ns == pytest.approx(k0 * PERIOD + 800 * MS, abs=2 * PERIOD)
    assert f.longest_freeze_s == pytest.approx((k1 - k0) * PERIOD * 1e-9, abs=2 * PERIOD * 1e-9)
    assert f.frames_lost >= k1 - k0
    before = video_window_figures([stream], 0, int(3.5e9))
    assert before.longest_freeze_s < 0.5


def test_hand_counted_stream() -> None:
    # frames 0..9 every 100 ms shown at capture + 1 s; 4 and 5 never arrive; 7 arrives after 8 was shown
    sched = {k: 1_000 + 100 * k for k in range(10)}
    arrivals = [(500 + 100 * k, k) for k in (0, 1, 2, 3, 6, 8, 9)] + [(1_900, 7)]
    arrivals.sort()
    events = [(sched[k], False, k) for k in (0, 1, 2, 3)] + [(sched[4], True, 3), (sched[5], True, 3)]
    events += [(sched[6], False, 6), (sched[7], True, 6), (sched[8], False, 8), (sched[9], False, 9)]
    ms = lambda xs: np.array(xs, dtype=np.int64) * MS  # noqa: E731
    stream = CameraStream("head", ms([a for a, _ in arrivals]), np.array([k for _, k in arrivals]),
                          ms([e[0] for e in events]), np.array([e[1] for e in events]), np.array([e[2] for e in events]),
                          np.ones(len(events), dtype=bool), 3_000 * MS)  # fmt: skip
    f = video_window_figures([stream], 0, 3_000 * MS)
    assert (f.frames_received, f.frames_shown, f.late_dropped, f.frames_lost, f.freezes) == (8, 7, 1, 2, 2)
    assert f.late_dropped_fraction == pytest.approx(1 / 8)
    assert [e.duration_ns // MS for e in freeze_episodes(stream)] == [200, 100]
    assert f.longest_freeze_s == pytest.approx(0.2)
    # the loss of 4 and 5 is counted when 6 is shown (1.6 s), the late 7 when it arrived (1.9 s)
    early = video_window_figures([stream], 0, 1_700 * MS)
    assert (early.frames_lost, early.late_dropped, early.freezes) == (2, 0, 1)


def test_frames_before_the_latency_are_not_late() -> None:
    buf, stream, t_end = _run_buffer(5, pass_through_frames=30)
    s = buf.stats(t_end).stream("head")
    f = video_window_figures([stream], 0, t_end + 1)
    assert f.unscheduled_dropped == s.unscheduled_dropped
    assert f.late_dropped == s.late_dropped


def test_rejects_bad_shapes_and_windows() -> None:
    z = np.zeros(2, dtype=np.int64)
    with pytest.raises(ValidationError):
        CameraStream("head", z, np.zeros(3, dtype=np.int64), z, np.zeros(2, dtype=bool), z, np.zeros(2, dtype=bool), 0)
    ok = CameraStream("head", z, z, z, np.zeros(2, dtype=bool), z, np.zeros(2, dtype=bool), 0)
    with pytest.raises(ValidationError):
        video_window_figures([ok], 10, 5)
