"""Received commands: sorted by operator time, duplicates dropped, newest by sequence executed, bounded."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_station.command_history import CommandHistory
from shared.channels import CHANNEL_INDEX, N_CHANNELS

MS = 1_000_000


def _cmd(x: float) -> np.ndarray:
    v = np.zeros(N_CHANNELS)
    v[CHANNEL_INDEX["waist_z"]] = 0.6
    v[CHANNEL_INDEX["l_elbow"]] = 0.5
    v[CHANNEL_INDEX["r_elbow"]] = 0.5
    v[CHANNEL_INDEX["r_hand_x"]] = x
    return v


@given(st.permutations(list(range(40))), st.lists(st.integers(0, 39), max_size=20))
@settings(max_examples=100, deadline=None)
def test_any_arrival_order_gives_the_sorted_stream_and_the_newest_seq(order: list[int], dups: list[int]) -> None:
    h = CommandHistory()
    arrivals = order + dups  # duplicates re-sent after the originals
    seen: set[int] = set()
    best = -1
    for k, seq in enumerate(arrivals):
        out = h.add(seq, 1000 * MS + seq * 10 * MS, _cmd(0.01 * seq), t_arrival_ns=k)
        if seq in seen:
            assert out == "duplicate"
        elif seq > best:
            assert out == "newest"
        else:
            assert out == "late"
        seen.add(seq)
        best = max(best, seq)
        assert h.newest is not None and h.newest.seq == best
    t, v = h.window()
    assert list(t) == [1000 * MS + s * 10 * MS for s in range(40)]
    np.testing.assert_allclose(v[:, CHANNEL_INDEX["r_hand_x"]], 0.01 * np.arange(40))
    assert h.counts["duplicate"] == len(dups)
    assert h.counts["newest"] + h.counts["late"] == 40


def test_bad_commands_are_rejected_and_change_nothing() -> None:
    h = CommandHistory()
    assert h.add(1, 10 * MS, _cmd(0.2), 0) == "newest"
    bad_nan = _cmd(0.3)
    bad_nan[4] = np.nan
    bad_range = _cmd(5.0)  # a hand 5 m forward
    assert h.add(2, 20 * MS, bad_nan, 1) == "invalid"
    assert h.add(3, 30 * MS, bad_range, 2) == "invalid"
    assert h.add(4, 40 * MS, np.zeros(7), 3) == "invalid"
    assert len(h) == 1 and h.newest.seq == 1 and h.counts["invalid"] == 3
    # the stream continues normally afterwards
    assert h.add(5, 50 * MS, _cmd(0.25), 4) == "newest"


def test_bounded_oldest_evicted_and_expired_seq_rejected() -> None:
    h = CommandHistory(max_samples=10)
    for s in range(25):
        h.add(s, s * 10 * MS, _cmd(0.0), s)
    assert len(h) == 10
    t, _ = h.window()
    assert t[0] == 15 * 10 * MS
    assert h.add(3, 3 * 10 * MS, _cmd(0.0), 99) == "expired"


def test_value_at_interpolates_between_received_samples() -> None:
    h = CommandHistory()
    h.add(0, 0, _cmd(0.0), 0)
    h.add(2, 20 * MS, _cmd(0.2), 1)
    np.testing.assert_allclose(h.value_at(5 * MS)[CHANNEL_INDEX["r_hand_x"]], 0.05)
    h.add(1, 10 * MS, _cmd(0.3), 2)  # a late sample lands between
    np.testing.assert_allclose(h.value_at(5 * MS)[CHANNEL_INDEX["r_hand_x"]], 0.15)
    np.testing.assert_allclose(h.value_at(-5)[CHANNEL_INDEX["r_hand_x"]], 0.0)
    np.testing.assert_allclose(h.value_at(10**12)[CHANNEL_INDEX["r_hand_x"]], 0.2)
