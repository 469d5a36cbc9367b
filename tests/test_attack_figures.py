"""The attack campaign's figures on constructed tick series whose answers are known."""

from __future__ import annotations

from lab.attack_figures import TickSample, backlog_s, counter_delta, longest_tick_gap_ms, peak_growth_mb, values_seen

MS = 1_000_000


def _ticks(times_ms: list[float], *, rejected: list[int] | None = None, seqs: list[int] | None = None) -> list[TickSample]:
    seqs = seqs or list(range(len(times_ms)))
    rejected = rejected or [0] * len(times_ms)
    return [TickSample(s, int(t * MS), r, s, 900.0, "clear") for s, t, r in zip(seqs, times_ms, rejected)]


def test_longest_gap_counts_only_consecutive_ticks_and_the_entry_into_the_window() -> None:
    t = [0, 10, 20, 30, 75, 85, 95]  # a 45 ms stall between ticks 3 and 4
    assert longest_tick_gap_ms(_ticks(t), 0, 100 * MS) == 45.0
    assert longest_tick_gap_ms(_ticks(t), 40 * MS, 100 * MS) == 45.0  # the stall crossed the window's start
    assert longest_tick_gap_ms(_ticks(t), 80 * MS, 100 * MS) == 10.0
    # a lost telemetry message (seq 2 missing) is not taken for a 20 ms tick
    lost = _ticks([0, 10, 30, 40], seqs=[0, 1, 3, 4])
    assert longest_tick_gap_ms(lost, 0, 50 * MS) == 10.0
    assert longest_tick_gap_ms(_ticks([0]), 0, 10 * MS) is None


def test_counter_delta_between_the_last_ticks_before_each_bound() -> None:
    ticks = _ticks([0, 10, 20, 30, 40])  # accepted = seq
    assert counter_delta(ticks, "accepted", 5 * MS, 35 * MS) == 3 - 0
    assert counter_delta(ticks, "accepted", -1, 35 * MS) is None


def test_backlog_is_the_last_rising_refusal_count_after_the_end() -> None:
    t = [0, 10, 20, 30, 40, 50, 60]
    r = [0, 5, 10, 12, 13, 13, 13]  # still refusing until 40 ms
    assert abs(backlog_s(_ticks(t, rejected=r), 20 * MS) - 0.020) < 1e-12
    assert backlog_s(_ticks(t, rejected=[0] * 7), 20 * MS) == 0.0
    # beyond the horizon (e.g. the next window's own refusals) is not the flood's backlog
    assert abs(backlog_s(_ticks(t, rejected=r), 20 * MS, horizon_s=0.011) - 0.010) < 1e-12


def test_peak_growth_against_the_last_sample_before() -> None:
    rss = [(0, 100.0), (10, 101.0), (20, 150.0), (30, 120.0), (40, 300.0)]
    assert peak_growth_mb(rss, 15, 35) == 49.0
    assert peak_growth_mb(rss, -5, 35) is None


def test_values_seen_in_order() -> None:
    ticks = [TickSample(i, i * MS, 0, 0, v, "clear") for i, v in enumerate([900.0, 900.0, 60000.0, 900.0])]
    assert values_seen(ticks, "playout_latency_ms", 0, 10 * MS) == [900.0, 60000.0]


def test_accepted_of_seqs_counts_a_windows_commands_however_late_they_arrive() -> None:
    from lab.attack_figures import accepted_of_seqs, count_between

    # seqs 10..19 sent; the robot accepts 10..14 on time, loses 15, accepts 16..19 late (after the window)
    newest = [8, 9, 10, 12, 14, 14, 16, 18, 19, 19, 25]
    accepted = [8, 9, 10, 12, 14, 14, 15, 17, 18, 18, 24]
    ticks = [TickSample(i, i * MS, 0, a, 900.0, "clear", q) for i, (a, q) in enumerate(zip(accepted, newest))]
    assert accepted_of_seqs(ticks, 10, 19, horizon_ns := 20 * MS) == 18 - 9  # nine of ten executed
    assert accepted_of_seqs(ticks, 10, 19, 5 * MS) == 14 - 9  # horizon before the late ones: five
    assert accepted_of_seqs(ticks, 0, 19, horizon_ns) is None  # no tick before the first seq
    assert count_between([1, 5, 9], 5, 9) == 2
