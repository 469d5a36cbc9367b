"""Replay as an input source: sample-and-hold playback, sessions with ground truth, 100 Hz absolute pacing."""

from __future__ import annotations

import numpy as np
import pytest

from operator_station.humans import generate_dataset
from operator_station.inputs import INPUT_SOURCES, InputSource, ReplaySource, build_session, make_source
from shared.pacer import Pacer
from shared.channels import CHANNEL_NAMES
from shared.clock import ManualClock, MonotonicClock
from shared.errors import ConfigError


@pytest.fixture(scope="module")
def motions():
    ds = generate_dataset("multiple-tasks", 0, tasks=("BottleTable", "PickBoxLow"))
    return ds.test[:2] + ds.test[-1:]


def test_replay_returns_the_newest_sample_at_or_before_t(motions):
    tr = motions[0]
    src = make_source("replay", motion=tr)
    assert isinstance(src, InputSource) and "replay" in INPUT_SOURCES
    t0 = 5_000_000_000
    src.start(t0)
    assert src.sample(t0 - 1) is None
    for k in (0, 1, 37, tr.n_samples - 1):
        np.testing.assert_array_equal(src.sample(t0 + k * 10_000_000), tr.values[k])
        np.testing.assert_array_equal(src.sample(t0 + k * 10_000_000 + 9_999_999), tr.values[k])
    out = src.sample(t0 + 20_000_000)
    assert out.shape == (len(CHANNEL_NAMES),) and not out.flags.writeable
    assert not src.finished
    assert src.sample(t0 + tr.n_samples * 10_000_000) is None and src.finished


def test_replay_loop_wraps_and_never_finishes(motions):
    tr = motions[0]
    src = ReplaySource(tr, loop=True)
    src.start(0)
    period_ns = tr.n_samples * 10_000_000
    np.testing.assert_array_equal(src.sample(period_ns + 30_000_000), tr.values[3])
    assert not src.finished


def test_replay_refuses_human_space_motions():
    ds = generate_dataset("goals", 0)
    with pytest.raises(ConfigError, match="retarget"):
        ReplaySource(ds.human[ds.train[0].name])


def test_session_concatenates_motions_with_rests_and_ground_truth(motions):
    s = build_session(list(motions), rest_s=[2.0, 3.0], lead_in_s=1.0)
    v = s.trajectory.values
    assert s.trajectory.channels == CHANNEL_NAMES
    np.testing.assert_allclose(np.diff(s.trajectory.t_s), 0.01, atol=1e-9)
    assert [seg.name for seg in s.segments] == [m.name for m in motions]
    assert s.segments[0].t_start_s == pytest.approx(1.0)
    assert s.segments[1].t_start_s == pytest.approx(s.segments[0].t_end_s + 0.01 + 2.0)
    assert s.segments[2].t_start_s == pytest.approx(s.segments[1].t_end_s + 0.01 + 3.0)
    for seg, m in zip(s.segments, motions):
        i = int(round(seg.t_start_s * 100))
        np.testing.assert_array_equal(v[i : i + m.n_samples], m.values)
        assert seg.t_start_s < seg.motion_start_s < seg.motion_end_s < seg.t_end_s
        assert s.segment_at(0.5 * (seg.motion_start_s + seg.motion_end_s)) == seg
    assert s.segment_at(0.5) is None and s.segment_at(s.segments[0].t_end_s + 1.0) is None
    # the stream is continuous: no jump between samples larger than the motions' own
    own = max(float(np.max(np.abs(np.diff(m.values, axis=0)))) for m in motions)
    assert float(np.max(np.abs(np.diff(v, axis=0)))) <= own + 1e-12
    with pytest.raises(ConfigError):
        build_session([])
    with pytest.raises(ConfigError):
        build_session(list(motions), rest_s=[1.0])


def test_pacer_keeps_absolute_deadlines_despite_slow_callbacks():
    """On a manual clock whose sleep advances time: each callback costs 4 ms, one stalls 35 ms. Deadlines stay
    on the 10 ms grid (no drift) and the ticks the stall overran are skipped, not run in a burst: the one due last
    before the stall ended runs at once (5 ms late), the others are counted."""
    clock = ManualClock(1_000_000_000)
    pacer = Pacer.at_rate(100.0, now_ns=clock.now_ns, sleep=lambda s: clock.advance(int(round(s * 1e9))))
    pacer.start(1_000_000_000)
    seen = []
    for _ in range(48):
        deadline = pacer.wait()
        seen.append((pacer.k, deadline, clock.now_ns()))
        clock.advance(35_000_000 if pacer.k == 10 else 4_000_000)
        pacer.done()
    ks = [k for k, _, _ in seen]
    assert all(d == 1_000_000_000 + k * 10_000_000 for k, d, _ in seen)
    assert all(now == d for k, d, now in seen if k != 13)  # every tick on time but the one after the stall
    assert [now - d for k, d, now in seen if k == 13] == [5_000_000]
    assert 11 not in ks and 12 not in ks and 13 in ks and ks[-1] == 49
    assert pacer.stats.skipped == 2 and pacer.stats.ticks == 48 and pacer.stats.late == 1


def test_pacer_restarts_its_grid_when_the_clock_jumps_back_and_a_stop_ends_its_wait():
    import threading

    clock = ManualClock(5_000_000_000)
    pacer = Pacer.at_rate(100.0, now_ns=clock.now_ns, sleep=lambda s: clock.advance(int(round(s * 1e9))))
    assert pacer.wait() == 5_000_000_000
    pacer.done()
    clock.advance(-2_000_000_000)  # an NTP-like step back by 2 s: no 2 s sleep, a new grid from now
    assert pacer.wait() == 3_000_000_000 and pacer.stats.restarts == 1
    pacer.done()
    stop = threading.Event()
    stop.set()
    assert pacer.wait(stop) is None


@pytest.mark.slow
def test_replay_paced_at_100_hz_in_real_time(motions):
    """Real clock, real sleeps: 1.5 s of replay at 100 Hz. The machine is shared, so the bounds are loose."""
    clock = MonotonicClock()
    tr = motions[0]
    src = ReplaySource(tr)
    got: list[tuple[int, int, np.ndarray | None]] = []
    t0 = clock.now_ns() + 20_000_000
    src.start(t0)
    pacer = Pacer.at_rate(100.0, now_ns=clock.now_ns)
    pacer.start(t0)
    while True:
        deadline = pacer.wait()
        if deadline is None or deadline >= t0 + 1_500_000_000:
            break
        got.append((pacer.k, clock.now_ns(), src.sample(deadline)))
        pacer.done()
    stats = pacer.stats
    assert stats.ticks + stats.skipped == 150  # the schedule never drifts: every deadline is run or counted
    # Missed ticks are counted, not hidden; on a loaded 2-core machine a few percent are normal (the pacer's
    # figures belong to a benchmark, this only checks that it is paced at all).
    assert stats.ticks >= 120
    calls = np.array([now for _, now, _ in got])
    assert float(np.median(np.diff(calls))) == pytest.approx(10e6, abs=1e6)
    assert stats.summary()["start_lateness_ms_p50"] < 3.0
    for k, _, v in got:  # each tick plays exactly the sample of its deadline
        np.testing.assert_array_equal(v, tr.values[k])
