"""Emergency stop state machine: category 1 (stop, then actuators off), acknowledged, explicit reset."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from robot_station.estop import ESTOP_STATES, EStop

MS = 1_000_000


def test_engage_stop_disable_reset_cycle():
    e = EStop()
    assert e.state == "clear" and e.actuators_enabled and not e.engaged
    assert e.on_message(0, True, 10 * MS)
    assert e.state == "stopping" and e.engaged and e.actuators_enabled and e.ack_seq == 0
    assert not e.on_message(1, False, 20 * MS)  # reset during the deceleration: refused
    assert e.state == "stopping" and e.resets_refused == 1 and e.ack_seq == 1
    assert e.on_standstill(300 * MS)
    assert e.state == "disabled" and not e.actuators_enabled and e.t_disabled_ns == 300 * MS
    assert not e.on_message(2, True, 310 * MS)  # engaging again changes nothing, but is acknowledged
    assert e.ack_seq == 2
    assert e.on_message(3, False, 400 * MS)
    assert e.state == "clear" and e.actuators_enabled and e.resets == 1


def test_standstill_without_engage_changes_nothing():
    e = EStop()
    assert not e.on_standstill(0) and e.state == "clear"


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["engage", "reset", "standstill"]), st.integers(0, 10)), max_size=40))
def test_actuators_are_off_only_after_a_complete_stop_and_never_clear_without_a_reset(events):
    """Against an independent model: the state is only "clear" again after a reset received while disabled;
    "disabled" is only reached from "stopping"; ack_seq is the newest sequence number seen."""
    e = EStop()
    seqs = []
    for k, (what, seq) in enumerate(events):
        before = e.state
        if what == "standstill":
            e.on_standstill(k)
        else:
            seqs.append(seq)
            e.on_message(seq, what == "engage", k)
        assert e.state in ESTOP_STATES
        if e.state == "disabled" and before != "disabled":
            assert before == "stopping" and what == "standstill"
        if e.state == "clear" and before != "clear":
            assert before == "disabled" and what == "reset"
        if before != "clear" and what != "reset":
            assert e.state != "clear"
        assert e.ack_seq == (max(seqs) if seqs else -1)
