"""Safety of the robot's link end against a restarted operator, large messages and forged timing inputs, over a
real loopback Zenoh connection with real signatures (two sessions in this process).

Each test reproduces a defect found by an outside attack on the previous wire version: a restarted operator's
e-stop ignored, a 4 MB message decoded before its size was checked, an unsigned announcement setting the playout
latency to 60 s, unsigned pongs reaching the clock estimate, a command stamped far in the future.
"""

from __future__ import annotations

import dataclasses
import time

import pytest
import zenoh

from operator_station.command_link import OperatorLink
from robot_station.command_link import RobotLink, RobotLinkConfig
from shared.channels import lower_bounds, upper_bounds
from shared.clock import MonotonicClock
from shared.command_auth import CommandSigner, CommandVerifier, Keyring, SigningKey
from shared.keys import Keys
from shared.messages import Announcement, ClockPing, ClockPong, Command, decode_as, new_run_id
from shared.transport import TransportConfig, free_tcp_port, open_session

MID = 0.5 * (lower_bounds() + upper_bounds())
ROBOT_ID = "unit"


def _wait(cond, timeout_s: float = 5.0) -> bool:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.01)
    return False


@pytest.fixture
def secure_pair():  # type: ignore[no-untyped-def]
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    keys = Keys(ROBOT_ID)
    key = SigningKey.generate()
    signer = CommandSigner(key, robot_id=ROBOT_ID)
    verifier = CommandVerifier(Keyring({"op": key.public_key}), robot_id=ROBOT_ID)
    rc, oc = MonotonicClock(), MonotonicClock(offset_ns=2_000_000_000)
    with open_session(TransportConfig(listen=(ep,))) as rs, open_session(TransportConfig(connect=(ep,))) as os_:
        with RobotLink(rs, keys, rc, config=RobotLinkConfig(ping_rate_hz=20), verify=verifier) as rl:
            time.sleep(0.3)
            yield rl, os_, keys, signer, oc


def _announced(rl: RobotLink, ol: OperatorLink) -> bool:
    """Announce once the operator knows the robot process (an announcement must name the robot's run)."""
    if not _wait(lambda: ol.robot_announcement() is not None):
        return False
    ol.announce(900_000_000)
    return _wait(lambda: rl.current_run() == ol.run_tag)


@pytest.mark.slow
def test_a_restarted_operators_estop_is_new_and_only_the_current_run_commands(secure_pair) -> None:  # type: ignore[no-untyped-def]
    rl, os_, keys, signer, oc = secure_pair
    stops: list = []
    with OperatorLink(os_, keys, oc, sign=signer) as run1:
        assert _announced(rl, run1)
        run1.send_estop(True)
        run1.send_estop(False)
        assert _wait(lambda: bool(stops.extend(rl.poll_estops()) or len(stops) >= 2), 15.0)
        assert [(s.msg.seq, s.msg.engage, s.run) for s in stops] == [(0, True, run1.run_tag), (1, False, run1.run_tag)]
        with OperatorLink(os_, keys, oc, sign=signer) as run2:  # a new process: its stops count from 0 again
            assert _announced(rl, run2)
            run2.send_estop(True)
            new: list = []
            assert _wait(lambda: bool(new.extend(rl.poll_estops()) or new), 15.0)
            (s,) = new
            assert (s.msg.seq, s.msg.engage, s.run, s.from_current_run) == (0, True, run2.run_tag, True)
            # a stop of the superseded run still stops (stop always wins) but is flagged: its reset would not count
            run1.send_estop(True)
            old: list = []
            assert _wait(lambda: bool(old.extend(rl.poll_estops()) or old), 15.0)
            assert old[0].run == run1.run_tag and not old[0].from_current_run
            # only the current run's commands; the old run cannot become current again by announcing. Commands
            # are latest-wins (a loaded machine may drop some on the way): each pair is sent until it arrived
            got: list = []
            for i in range(5):
                n_run1 = rl.stats()["commands_rejected"].get("not_current_run", 0)
                run1.send_command(MID)
                run2.send_command(MID)
                assert _wait(lambda: bool(got.extend(rl.poll()) or True) and len(got) >= i + 1 and
                             rl.stats()["commands_rejected"].get("not_current_run", 0) > n_run1, 15.0)  # fmt: skip
            run1.announce(900_000_000)
            time.sleep(0.3)
            got += rl.poll()
            assert {c.run for c in got} == {run2.run_tag} and len(got) == 5
            st = rl.stats()
            assert st["commands_rejected"].get("not_current_run", 0) >= 5
            assert st["other_rejected"].get("announcement_stale_run", 0) >= 1
            assert rl.current_run() == run2.run_tag and st["operator_restarts"] == 1


class _HugeSample:
    """A Zenoh sample whose payload says it is 4 MiB long and must never be copied."""

    class _Payload:
        def __len__(self) -> int:
            return 4 * 1024 * 1024

        def to_bytes(self) -> bytes:
            raise AssertionError("the payload was copied before its size was checked")

    payload = _Payload()


@pytest.mark.slow
def test_large_messages_are_refused_on_their_length_before_any_copy(secure_pair) -> None:  # type: ignore[no-untyped-def]
    rl, os_, keys, *_ = secure_pair
    for handler in (rl._on_command, rl._on_estop_sample, rl._on_pong, rl._on_announcement):
        handler(_HugeSample())  # type: ignore[arg-type]
    st = rl.stats()
    assert st["commands_rejected"] == {"oversized": 1}
    assert {k: v for k, v in st["other_rejected"].items()} == {"estop_oversized": 1, "pong_oversized": 1,
                                                               "announcement_oversized": 1}  # fmt: skip
    # and for real: five 4 MiB payloads of empty lists (the attack) are counted and cost no decoding
    blob = b"\xdd\x00\x40\x00\x00" + b"\x90" * (4 * 1024 * 1024 - 5)
    for _ in range(5):  # blocking: on a loaded machine Zenoh's default would drop some of them at the sender
        os_.put(keys.command, blob, congestion_control=zenoh.CongestionControl.BLOCK)
    assert _wait(lambda: rl.stats()["commands_rejected"].get("oversized", 0) == 6, 30.0)


@pytest.mark.slow
def test_forged_timing_inputs_never_reach_the_robot(secure_pair) -> None:  # type: ignore[no-untyped-def]
    rl, os_, keys, signer, oc = secure_pair
    with OperatorLink(os_, keys, oc, sign=signer) as ol:
        assert _announced(rl, ol)
        assert _wait(lambda: rl.playout_latency_ns() == 900_000_000)
        assert _wait(lambda: rl.clock_estimate().converged, 8.0)
        # an on-path relay knows the run id, but cannot sign: a plausible new latency at a frame boundary is refused
        forged = Announcement(station="operator", seq=10_000, t_ns=oc.now_ns(), run_id=ol.run_id, robot_run_id=rl.run_id,
                              playout_latency_ns=1_000_000_000, playout_effective_seq=10**6)  # fmt: skip
        os_.put(keys.announce_operator, forged.encode())
        # ... and even signed by the genuine key: 60 s is above the 5 s limit; a change needs a frame boundary
        os_.put(keys.announce_operator, signer.sign(dataclasses.replace(forged, seq=10_001, playout_latency_ns=60 * 10**9)).encode())
        os_.put(keys.announce_operator, signer.sign(dataclasses.replace(forged, seq=10_002, playout_latency_ns=2 * 10**9,
                                                                        playout_effective_seq=None)).encode())  # fmt: skip
        reasons = ("announcement_unsigned", "announcement_playout_latency_range", "announcement_playout_latency_change")
        assert _wait(lambda: all(rl.stats()["other_rejected"].get(k) for k in reasons))
        rej = rl.stats()["other_rejected"]
        assert rej.get("announcement_unsigned") == 1 and rej.get("announcement_playout_latency_range") == 1
        assert rej.get("announcement_playout_latency_change") == 1
        assert rl.playout_latency_ns() == 900_000_000
        # a change at a later announced frame boundary is accepted
        ol.announce(1_200_000_000, playout_effective_seq=500)
        assert _wait(lambda: rl.playout_latency_ns() == 1_200_000_000)

        # forged pongs answering the robot's real pings (t2, t3 moved by an hour: a clock step if accepted)
        answered = []

        def forge(sample: zenoh.Sample) -> None:
            ping = decode_as(ClockPing, sample.payload.to_bytes())
            t2 = oc.now_ns() + 3600 * 10**9
            os_.put(keys.clock_pong, ClockPong(seq=ping.seq, t1_ns=ping.t1_ns, t2_ns=t2, t3_ns=t2, run_id=ol.run_id).encode())
            answered.append(ping.seq)

        steps0 = rl.stats()["clock_steps_detected"]
        sub = os_.declare_subscriber(keys.clock_ping, forge)
        try:
            assert _wait(lambda: len(answered) >= 20)
            time.sleep(0.3)
        finally:
            sub.undeclare()
        st = rl.stats()
        assert st["clock_steps_detected"] == steps0
        # each forged pong is refused: unsigned, or unmatched when the genuine pong answered that ping first
        assert st["other_rejected"].get("pong_unsigned", 0) + st["other_rejected"].get("pong_unmatched", 0) >= 20
        theta = rl.clock_estimate().theta_ns
        assert abs(theta - 2_000_000_000) < 5_000_000


@pytest.mark.slow
def test_a_command_stamped_far_ahead_is_refused_and_later_runs_still_work(secure_pair) -> None:  # type: ignore[no-untyped-def]
    rl, os_, keys, signer, oc = secure_pair
    with OperatorLink(os_, keys, oc, sign=signer) as ol:
        assert _announced(rl, ol)
        assert _wait(lambda: rl.clock_estimate().converged, 8.0)
        ol.send_command(MID, t_operator_ns=oc.now_ns() + 3600 * 10**9)  # validly signed, an hour ahead
        assert _wait(lambda: rl.stats()["commands_rejected"].get("future_timestamp", 0) == 1)
        ol.send_command(MID)
        assert _wait(lambda: rl.stats()["commands_received"] == 1)
    with OperatorLink(os_, keys, oc, sign=signer) as later:
        assert _announced(rl, later)
        later.send_command(MID)
        assert _wait(lambda: rl.stats()["commands_received"] == 2)
    assert [c.run for c in rl.poll()] == [ol.run_tag, later.run_tag]


def test_commands_of_unknown_runs_are_refused_unverified(secure_pair) -> None:  # type: ignore[no-untyped-def]
    """Before any announcement, and for a run that was never announced, no signature is checked at all."""
    rl, os_, keys, signer, _ = secure_pair
    cmd = signer.sign(Command(seq=0, t_operator_ns=0, values=MID, run_id=new_run_id()))
    os_.put(keys.command, cmd.encode())
    assert _wait(lambda: rl.stats()["commands_rejected"].get("unannounced_run", 0) == 1)
    assert rl._verify.stats()["signatures_checked"] == 0  # type: ignore[union-attr]


@pytest.mark.slow
def test_an_announcement_replayed_to_a_restarted_robot_cannot_make_an_old_run_current(secure_pair) -> None:  # type: ignore[no-untyped-def]
    """A relay records an operator run's announcement and commands, the robot process restarts (a new robot run),
    the relay replays them: the announcement names the earlier robot run, so the old operator run never becomes
    current and none of its commands is executed (the restarted robot's replay windows are empty)."""
    rl, os_, keys, signer, oc = secure_pair
    with OperatorLink(os_, keys, oc, sign=signer) as ol:
        assert _wait(lambda: ol.robot_announcement() is not None)
        assert _announced(rl, ol)
        recorded_ann = ol.announce(900_000_000)
        recorded_cmds = [ol.send_command(MID) for _ in range(5)]
    # a freshly started robot process on the same session
    with RobotLink(os_, keys, MonotonicClock(), config=RobotLinkConfig(ping_rate_hz=0, announce_period_s=0),
                   verify=CommandVerifier(Keyring({"op": rl._verify.keyring.get(signer.key_id)}), robot_id=ROBOT_ID)) as fresh:  # type: ignore[union-attr]  # fmt: skip
        time.sleep(0.3)
        fresh._on_announcement(_Sample(recorded_ann.encode()))  # the replay, straight into the new process
        for c in recorded_cmds:
            fresh._on_command(_Sample(c.encode()))
        st = fresh.stats()
        assert fresh.current_run() == "" and st["commands_received"] == 0
        assert st["other_rejected"].get("announcement_other_robot_run") == 1
        assert st["commands_rejected"].get("unannounced_run") == 5


class _Sample:
    def __init__(self, payload: bytes) -> None:
        self.payload = zenoh.ZBytes(payload)
