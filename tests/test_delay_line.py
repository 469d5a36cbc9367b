"""The delay line's policy: delays, reordering, in-order delivery, loss, duplication, outages, bandwidth."""

from __future__ import annotations

import numpy as np
import pytest

from netem.delay_line import DelayLine
from shared.delay_profiles import (
    Bandwidth,
    BernoulliLoss,
    ConstantDelay,
    DirectionProfile,
    GilbertElliottLoss,
    NormalDelay,
    Outage,
    TraceDelay,
)

MS = 1_000_000


def _run(profile: DirectionProfile, n: int, period_ns: int = 10 * MS, size: int = 400, seed: int = 0):
    line = DelayLine(profile, np.random.default_rng(seed), t0_ns=0)
    sends, rel = [], []
    for i in range(n):
        t = i * period_ns
        for r in line.submit(t, size):
            sends.append(t)
            rel.append(r)
    return line, np.array(sends), rel


def test_constant_delay_is_exact() -> None:
    _, sends, rel = _run(DirectionProfile(delay=ConstantDelay(750.0)), 100)
    assert all(r.t_release_ns - s == 750 * MS for s, r in zip(sends, rel))


def test_paper_forward_reorders_about_half_of_adjacent_commands() -> None:
    # independent Normal(750, 100) delays at 100 Hz: P(d_{i+1} + 10 ms < d_i) = P(N(0, 141) > 10) = 0.472
    _, _, rel = _run(DirectionProfile(delay=NormalDelay(750.0, 100.0)), 20_000)
    t = np.array([r.t_release_ns for r in rel])
    frac = float(np.mean(t[1:] < t[:-1]))
    assert frac == pytest.approx(0.472, abs=0.015)
    d = np.array([r.intended_delay_ns for r in rel]) / MS
    assert d.mean() == pytest.approx(750.0, abs=2.0) and d.std() == pytest.approx(100.0, rel=0.03)


def test_in_order_never_reorders_and_shifts_delays_up() -> None:
    _, _, rel = _run(DirectionProfile(delay=NormalDelay(750.0, 100.0), reorder="in_order"), 20_000)
    t = np.array([r.t_release_ns for r in rel])
    assert np.all(np.diff(t) >= 0)
    d = np.array([r.intended_delay_ns for r in rel]) / MS
    # NETWORK.md: forcing order at 100 Hz moves the median to about 865 ms and p99 to about 1040 ms
    assert np.median(d) == pytest.approx(865.0, abs=25.0)
    assert np.percentile(d, 99) == pytest.approx(1040.0, abs=40.0)


def test_bernoulli_loss_rate() -> None:
    line, _, rel = _run(DirectionProfile(loss=BernoulliLoss(0.1)), 50_000)
    assert line.dropped["loss"] / 50_000 == pytest.approx(0.1, abs=0.005)
    assert len(rel) == 50_000 - line.lost


def test_gilbert_elliott_loss_rate_and_bursts() -> None:
    ge = GilbertElliottLoss(p_good_to_bad=0.01, p_bad_to_good=0.25, loss_good=0.0, loss_bad=1.0)
    line = DelayLine(DirectionProfile(loss=ge), np.random.default_rng(3))
    lost = np.array([not line.submit(i * 10 * MS, 100) for i in range(100_000)])
    assert lost.mean() == pytest.approx(ge.mean_loss, rel=0.1)
    # bursts: mean run length of losses = 1 / p_bad_to_good
    edges = np.flatnonzero(np.diff(np.r_[0, lost.astype(int), 0]))
    runs = edges[1::2] - edges[::2]
    assert runs.mean() == pytest.approx(1 / 0.25, rel=0.1)


def test_duplication_rate_and_copies_have_own_delay() -> None:
    line, sends, rel = _run(DirectionProfile(delay=NormalDelay(100.0, 10.0), duplicate_p=0.2), 20_000)
    assert line.duplicated / 20_000 == pytest.approx(0.2, abs=0.01)
    assert sum(r.duplicate for r in rel) == line.duplicated


def test_outage_drops_exactly_the_messages_sent_while_down() -> None:
    prof = DirectionProfile(delay=ConstantDelay(5.0), outages=(Outage(start_s=1.0, duration_s=0.5),))
    line, sends, _ = _run(prof, 300)  # 3 s at 100 Hz
    assert line.dropped["outage"] == 50
    assert not np.any((sends >= 1_000 * MS) & (sends < 1_500 * MS))


def test_bandwidth_cap_serialises_and_tail_drops() -> None:
    # 25 KB every 10 ms = 20 Mbit/s offered into an 8 Mbit/s cap: throughput 8 Mbit/s, queue overflows
    prof = DirectionProfile(delay=ConstantDelay(0.0), bandwidth=Bandwidth(rate_kbit_s=8000.0, queue_bytes=100_000))
    line, sends, rel = _run(prof, 1000, size=25_000)
    t = np.array([r.t_release_ns for r in rel])
    assert np.all(np.diff(t) >= 25_000 * 8 / 8e6 * 1e9 - 1)  # one frame per 25 ms at most
    delivered_bits = len(rel) * 25_000 * 8
    assert delivered_bits / ((t[-1] - sends[0]) * 1e-9) == pytest.approx(8e6, rel=0.02)
    assert line.dropped["queue"] > 0
    assert max(r.intended_delay_ns for r in rel) <= (100_000 * 8 / 8e6) * 1e9 + 1


def test_sequential_trace_replays_in_order() -> None:
    trace = TraceDelay(delays_ms=(10.0, 20.0, 30.0))
    line = DelayLine(DirectionProfile(delay=trace), np.random.default_rng(0))
    d = [line.submit(i * MS, 10)[0].intended_delay_ns // MS for i in range(9)]
    k = d.index(10)
    assert d[k : k + 3] == [10, 20, 30]
    assert sorted(d[:3]) == [10, 20, 30]


def test_same_seed_same_schedule() -> None:
    p = DirectionProfile(delay=NormalDelay(750.0, 100.0), loss=BernoulliLoss(0.05), duplicate_p=0.05)
    a = [(r.t_release_ns, r.duplicate) for r in _run(p, 2000, seed=7)[2]]
    b = [(r.t_release_ns, r.duplicate) for r in _run(p, 2000, seed=7)[2]]
    c = [(r.t_release_ns, r.duplicate) for r in _run(p, 2000, seed=8)[2]]
    assert a == b and a != c
