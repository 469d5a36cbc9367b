"""Deadman: predicted continuation for at most 0.5 s after the watchdog fires, then a category-2 stop."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_station.deadman import Deadman, DeadmanConfig
from shared.errors import ConfigError

MS = 1_000_000


@settings(max_examples=50, deadline=None)
@given(continue_ms=st.integers(0, 500), fire_tick=st.integers(0, 300))
def test_stop_exactly_when_the_continuation_runs_out(continue_ms, fire_tick):
    """With the watchdog firing from tick ``fire_tick`` on (10 ms ticks), the first ``"stop"`` comes at the first
    tick at least ``continue_s`` after it, never earlier, and the state stays ``"stop"``."""
    d = Deadman(DeadmanConfig(continue_s=continue_ms / 1000))
    states = [d.update(k * 10 * MS, overdue=k >= fire_tick) for k in range(fire_tick + 80)]
    first_stop = states.index("stop")
    expected = fire_tick + -(-continue_ms // 10)  # ceil(continue_ms / 10) ticks after the first overdue tick
    assert first_stop == expected
    assert all(s == "live" for s in states[:fire_tick])
    assert all(s == "continuing" for s in states[fire_tick:first_stop])
    assert all(s == "stop" for s in states[first_stop:]) and d.stops == 1


def test_commands_back_during_the_continuation_mean_no_stop():
    d = Deadman()
    assert d.update(0, True) == "continuing"
    assert d.update(300 * MS, True) == "continuing" and d.continued_s(300 * MS) == pytest.approx(0.3)
    assert d.update(310 * MS, False) == "live"
    assert d.stops == 0 and d.continuations == 1
    # a later trip starts a fresh 0.5 s
    assert d.update(1000 * MS, True) == "continuing"
    assert d.update(1499 * MS, True) == "continuing"
    assert d.update(1500 * MS, True) == "stop"


def test_stop_holds_until_rearmed_even_if_commands_return():
    d = Deadman()
    d.update(0, True)
    assert d.update(600 * MS, True) == "stop"
    assert d.update(700 * MS, False) == "stop"  # the station resumes, not the deadman
    d.rearm()
    assert d.update(800 * MS, False) == "live"


def test_continuation_longer_than_half_a_second_is_refused():
    with pytest.raises(ConfigError, match="continue_s"):
        DeadmanConfig(continue_s=0.6)
