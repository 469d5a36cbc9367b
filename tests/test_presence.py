"""Presence: the displayed peer state (pure) and real liveliness tokens between two loopback Zenoh sessions."""

from __future__ import annotations

import time

import pytest

from shared.clock import MonotonicClock
from shared.errors import ConfigError
from shared.keys import Keys
from shared.presence import PeerView, Presence, PresenceConfig
from shared.transport import TransportConfig, free_tcp_port, open_session

S = 1_000_000_000


def test_peer_view_states_in_order():
    v = PeerView(PresenceConfig(silent_after_s=3.0))
    assert v.state(0) == "unknown"
    v.on_token(True, 1 * S)
    assert v.state(1 * S) == "present"
    v.on_announcement("running", 2 * S)
    assert v.state(2 * S) == "running"
    assert v.state(int(4.9 * S)) == "running" and v.state(int(5.1 * S)) == "silent"
    v.on_announcement("estop_disabled", 6 * S)
    assert v.state(6 * S) == "estop_disabled"
    v.on_token(False, 7 * S)
    assert v.state(7 * S) == "gone"
    v.on_announcement("running", 8 * S)  # a restarted peer announcing before its token is seen again
    assert v.state(8 * S) == "running"
    assert [s for _, s in v.events] == ["present", "running", "silent", "estop_disabled", "gone", "running"]


def test_event_history_is_bounded():
    v = PeerView(PresenceConfig(max_events=4))
    for k in range(20):
        v.on_announcement(f"s{k}", k * S)
        v.state(k * S)
    assert len(v.events) == 4 and v.events[-1][1] == "s19"


def test_config_validation():
    with pytest.raises(ConfigError, match="silent_after_s"):
        PresenceConfig(silent_after_s=0.0)


def _wait(cond, timeout_s=5.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return False


def test_tokens_seen_both_ways_and_a_closed_session_is_seen_gone():
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    keys = Keys("presence_test")
    clock = MonotonicClock()
    with open_session(TransportConfig(listen=(ep,))) as rs:
        robot = Presence(rs, keys, "robot", clock.now_ns)
        os_ = open_session(TransportConfig(connect=(ep,)))
        try:
            op = Presence(os_, keys, "operator", clock.now_ns)
            assert _wait(lambda: robot.poll() == "present") and _wait(lambda: op.poll() == "present")
            op.close()
        finally:
            os_.close()
        assert _wait(lambda: robot.poll() == "gone")
        assert [s for _, s in robot.view.events] == ["present", "gone"]
        robot.close()
