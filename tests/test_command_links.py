"""The two link ends over a real loopback Zenoh connection (two sessions in this process): sequencing,
duplicates, out-of-order flags, rejections by reason, announcements, pings answered, frames latest-only."""

from __future__ import annotations

import time

import numpy as np
import pytest

from operator_station.command_link import OperatorLink
from robot_station.command_link import RobotLink, RobotLinkConfig
from shared.channels import lower_bounds, upper_bounds
from shared.clock import MonotonicClock
from shared.errors import ConfigError, ValidationError
from shared.keys import Keys
from shared.messages import Command, EmergencyStop, VideoFrame
from shared.transport import TransportConfig, free_tcp_port, open_session

MID = 0.5 * (lower_bounds() + upper_bounds())


def _wait(cond, timeout_s: float = 3.0) -> bool:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.01)
    return False


@pytest.fixture
def pair():  # type: ignore[no-untyped-def]
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    keys = Keys("unit")
    rc, oc = MonotonicClock(), MonotonicClock(offset_ns=2_000_000_000, drift_ppm=-20)
    with open_session(TransportConfig(listen=(ep,))) as rs, open_session(TransportConfig(connect=(ep,))) as os_:
        with RobotLink(rs, keys, rc, config=RobotLinkConfig(ping_rate_hz=20)) as rl, OperatorLink(os_, keys, oc) as ol:
            time.sleep(0.4)
            # the operator's announcements must name the robot's run: wait for the robot's (it announces every
            # second; the operator link then announces itself at once)
            assert _wait(lambda: rl.current_run() == ol.run_tag)
            yield rl, ol, os_, keys, rc, oc


@pytest.mark.slow
def test_duplicates_dropped_old_seqs_flagged_rejections_counted(pair) -> None:  # type: ignore[no-untyped-def]
    rl, ol, os_, keys, _, oc = pair
    ol.announce()
    assert _wait(lambda: rl.current_run() == ol.run_tag)
    t = oc.now_ns()
    order = [0, 1, 2, 5, 3, 3, 4, 5, 6]  # 3 and 5 duplicated, 3 and 4 arrive after 5
    for seq in order:
        os_.put(keys.command, Command(seq=seq, t_operator_ns=t + seq, values=MID, run_id=ol.run_id).encode())
    bad = MID.copy()
    bad[0] = 5.0  # com_x far outside its plausible range
    os_.put(keys.command, Command(seq=7, t_operator_ns=t, values=bad, run_id=ol.run_id).encode())
    os_.put(keys.command, b"\xc1")
    assert _wait(lambda: rl.stats()["commands_received"] >= 7 and rl.stats()["commands_rejected_total"] >= 2)
    got = rl.poll()
    assert [c.seq for c in got] == [0, 1, 2, 5, 3, 4, 6]
    assert [c.out_of_order for c in got] == [False, False, False, False, True, True, False]
    assert all(c.values.flags.writeable is False for c in got)
    s = rl.stats()
    assert s["commands_duplicates"] == 2 and s["commands_out_of_order"] == 2
    assert s["commands_rejected"] == {"range": 1, "malformed": 1}
    assert rl.poll() == []


@pytest.mark.slow
def test_send_command_sequences_and_refuses_invalid_values(pair) -> None:  # type: ignore[no-untyped-def]
    rl, ol, *_ = pair
    sent = [ol.send_command(MID) for _ in range(5)]
    assert [c.seq for c in sent] == list(range(5))
    assert all(b.t_operator_ns >= a.t_operator_ns for a, b in zip(sent, sent[1:]))
    with pytest.raises(ValidationError):
        ol.send_command(np.full(20, np.nan))
    assert _wait(lambda: rl.stats()["commands_received"] == 5)
    arrived = rl.poll()
    assert [c.seq for c in arrived] == list(range(5))
    assert all(a.t_arrival_ns > 0 for a in arrived)


@pytest.mark.slow
def test_clock_estimate_announcements_stops_and_frames(pair) -> None:  # type: ignore[no-untyped-def]
    rl, ol, _, _, rc, oc = pair
    assert rl.playout_latency_ns() is None
    ol.announce(playout_latency_ns=850_000_000)
    assert _wait(lambda: rl.playout_latency_ns() == 850_000_000)
    assert _wait(lambda: rl.clock_estimate().converged, 5.0)
    c = rl.clock_estimate()
    truth = oc.now_ns() - rc.now_ns()
    assert abs(c.theta_ns - truth) < 1e6  # loopback: well under a millisecond
    ol.send_estop(True)
    stops: list = []
    assert _wait(lambda: bool(stops.extend(rl.poll_estops()) or stops))
    (stop,) = stops
    assert isinstance(stop.msg, EmergencyStop) and stop.msg.engage
    assert stop.run == ol.run_tag and stop.from_current_run
    for i in range(20):  # published faster than sent: latest-only, never blocking
        rl.publish_frame(VideoFrame(seq=i, camera="head", t_capture_ns=rc.now_ns(), width=1, height=1, jpeg=b"\xff\xd8x"))
    assert _wait(lambda: ol.stats()["frames_received"] >= 1)
    time.sleep(0.3)
    s = rl.stats()
    assert s["frames_sent"] + s["frames_superseded"] == 20
    frames = ol.poll_frames()
    assert frames[-1].frame.seq == 19 and frames[-1].frame.clock.converged
    assert abs(frames[-1].frame.clock.theta_ns - truth) < 1e6
    assert _wait(lambda: ol.robot_announcement() is not None, 2.0)


def test_ping_rate_is_capped() -> None:
    with pytest.raises(ConfigError, match="20"):
        RobotLinkConfig(ping_rate_hz=50.0)


@pytest.mark.slow
def test_a_restarted_operator_on_another_clock_is_learnt_afresh() -> None:
    """The operator process restarts (sequence from 0 again) on a host whose clock is 3 s ahead of the first
    one's: once the robot has seen the new run's commands it never again reports a converged offset that is
    the previous operator's (it would schedule the new operator's video 3 s off), and converges on the new
    one."""
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    keys = Keys("unit")
    rc = MonotonicClock()
    first, second = MonotonicClock(offset_ns=1_000_000_000), MonotonicClock(offset_ns=4_000_000_000)
    with open_session(TransportConfig(listen=(ep,))) as rs, \
            RobotLink(rs, keys, rc, config=RobotLinkConfig(ping_rate_hz=20)) as rl:  # fmt: skip
        for run, oc in enumerate((first, second)):
            with open_session(TransportConfig(connect=(ep,))) as os_, OperatorLink(os_, keys, oc) as ol:
                truth = oc.now_ns() - rc.now_ns()
                deadline = time.monotonic() + 8.0
                n_correct = 0
                while time.monotonic() < deadline and n_correct < 50:  # 100 Hz commands
                    ol.send_command(MID)
                    time.sleep(0.01)
                    if rl.stats()["operator_restarts"] < run or rl.stats()["commands_received"] == 0:
                        continue  # this run's commands have not been seen yet
                    c = rl.clock_estimate()
                    if c.converged:
                        assert abs(c.theta_ns - truth) < 5e6, (run, c.theta_ns, truth)
                        n_correct += 1
                assert n_correct == 50, run
        assert rl.stats()["operator_restarts"] == 1
