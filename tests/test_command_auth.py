"""End-to-end command authentication: the replay window against a brute-force model, signatures against tampering.

The model keeps every accepted sequence number of the current run in a plain set and applies the rules of
:class:`shared.command_auth.ReplayWindow` literally; the window keeps a bitmap of ``size`` bits. Hypothesis drives
both with the same arrivals: in-order, reordered, duplicated, far jumps and operator restarts.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.channels import lower_bounds, upper_bounds
from shared.command_auth import CommandSigner, CommandVerifier, Keyring, Rejection, ReplayWindow, SigningKey, key_id_of
from shared.errors import ConfigError, ValidationError
from shared.messages import Announcement, ClockPong, Command, EmergencyStop, decode, new_run_id

VALUES = 0.5 * (lower_bounds() + upper_bounds())
RUN = new_run_id()


class SetModel:
    """The replay rules over unbounded sets (the specification, without the bitmap)."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.accepted: set[int] = set()

    def accept(self, seq: int) -> Rejection | None:
        if self.accepted:
            h = max(self.accepted)
            if seq <= h - self.size:  # forgotten by the window, even if the model still knows it
                return Rejection.TOO_OLD
            if seq in self.accepted:
                return Rejection.REPLAYED
        self.accepted.add(seq)
        return None


@st.composite
def arrivals(draw: st.DrawFn) -> tuple[int, list[int]]:
    """(window size, [seq]): one run's commands, shuffled locally, with duplicates and far stragglers."""
    size = draw(st.integers(1, 40))
    n = draw(st.integers(1, 120))
    order = list(range(n))
    depth = draw(st.integers(0, 50))  # local reordering: each message may swap with one up to `depth` later
    for i in range(n):
        j = min(n - 1, i + draw(st.integers(0, depth)))
        order[i], order[j] = order[j], order[i]
    for _ in range(draw(st.integers(0, 15))):  # duplicates and replays inserted anywhere
        order.insert(draw(st.integers(0, len(order))), order[draw(st.integers(0, len(order) - 1))])
    return size, order


@settings(max_examples=150, deadline=None)
@given(arrivals())
def test_replay_window_matches_the_set_model(case: tuple[int, list[int]]) -> None:
    size, seqs = case
    w, m = ReplayWindow(size), SetModel(size)
    for seq in seqs:
        expected = m.accept(seq)
        assert w.check(seq) == expected, seq
        assert w.accept(seq) == expected, seq


@settings(max_examples=100, deadline=None)
@given(arrivals())
def test_no_message_is_accepted_twice(case: tuple[int, list[int]]) -> None:
    size, seqs = case
    w = ReplayWindow(size)
    accepted = [s for s in seqs if w.accept(s) is None]
    assert len(accepted) == len(set(accepted))


@settings(max_examples=200, deadline=None)
@given(st.permutations(list(range(60))), st.integers(60, 200))
def test_reordering_shallower_than_the_window_loses_nothing(order: list[int], size: int) -> None:
    """Any permutation of a run is accepted in full when the window covers the whole run."""
    w = ReplayWindow(size)
    assert all(w.accept(s) is None for s in order)
    assert all(w.accept(s) is Rejection.REPLAYED for s in order)


def test_paper_profile_reordering_is_accepted() -> None:
    """Forward delay Normal(750, 100) ms at 100 Hz (about half of adjacent pairs swapped): nothing is refused."""
    rng = np.random.default_rng(7)
    n = 3000
    send_ms = 10.0 * np.arange(n)
    arrive = send_ms + rng.normal(750.0, 100.0, n)
    order = np.argsort(arrive, kind="stable")
    swapped = np.mean(np.diff(order) < 0)
    assert 0.3 < swapped < 0.6
    w = ReplayWindow(1024)
    assert all(w.accept(int(s)) is None for s in order)


def test_too_old_rule() -> None:
    w = ReplayWindow(8)
    assert w.accept(100) is None
    assert w.accept(92) is Rejection.TOO_OLD  # 100 - 8
    assert w.accept(93) is None  # the oldest remembered
    assert w.accept(100) is Rejection.REPLAYED


def test_window_size_is_checked() -> None:
    with pytest.raises(ConfigError):
        ReplayWindow(0)


# -------------------------------------------------------------------------------------------- signatures
@pytest.fixture
def keys() -> tuple[SigningKey, CommandSigner, CommandVerifier]:
    k = SigningKey.generate()
    return k, CommandSigner(k, robot_id="icub"), CommandVerifier(Keyring({"alice": k.public_key}), robot_id="icub")


def test_signed_command_survives_the_wire_and_verifies(keys) -> None:  # type: ignore[no-untyped-def]
    _, signer, verifier = keys
    cmd = signer.sign(Command(seq=3, t_operator_ns=123, values=VALUES, run_id=RUN))
    wire = decode(cmd.encode())
    assert wire.key_id == signer.key_id and len(wire.signature) == 64  # type: ignore[attr-defined]
    assert verifier.check(wire) is None  # type: ignore[arg-type]
    assert verifier.check(wire) is Rejection.REPLAYED  # type: ignore[arg-type]


@pytest.mark.parametrize("field", ["seq", "t_operator_ns", "values", "key_id", "signature", "run_id"])
def test_changing_any_signed_field_breaks_the_signature(keys, field: str) -> None:  # type: ignore[no-untyped-def]
    k, signer, verifier = keys
    cmd = signer.sign(Command(seq=3, t_operator_ns=123, values=VALUES, run_id=RUN))
    changed = {
        "seq": 4,
        "t_operator_ns": 124,
        "values": VALUES + np.eye(len(VALUES))[5] * 1e-9,
        "key_id": key_id_of(SigningKey.generate().public_key),
        "signature": bytes(64),
        "run_id": new_run_id(),
    }[field]
    bad = decode(dataclasses.replace(cmd, **{field: changed}).encode())
    expected = Rejection.UNKNOWN_KEY if field == "key_id" else Rejection.BAD_SIGNATURE
    assert verifier.check(bad) is expected  # type: ignore[arg-type]
    # a forged message did not use up the genuine sequence number
    assert verifier.check(cmd) is None


def test_other_robot_unsigned_and_foreign_keys_are_refused(keys) -> None:  # type: ignore[no-untyped-def]
    k, _, verifier = keys
    for_bob = CommandSigner(k, robot_id="bob").sign(Command(seq=1, t_operator_ns=1, values=VALUES, run_id=RUN))
    assert verifier.check(for_bob) is Rejection.BAD_SIGNATURE
    assert verifier.check(Command(seq=2, t_operator_ns=2, values=VALUES, run_id=RUN)) is Rejection.UNSIGNED
    mallory = CommandSigner(SigningKey.generate(), robot_id="icub").sign(Command(seq=3, t_operator_ns=3, values=VALUES, run_id=RUN))
    assert verifier.check(mallory) is Rejection.UNKNOWN_KEY
    with pytest.raises(ValidationError) as e:
        verifier(mallory)
    assert e.value.reason == "unknown_key"
    assert verifier.stats()["rejected"] == {"bad_signature": 1, "unsigned": 1, "unknown_key": 2}


def test_unsigned_commands_pass_only_when_signatures_are_optional(keys) -> None:  # type: ignore[no-untyped-def]
    k, _, _ = keys
    lax = CommandVerifier(Keyring({"alice": k.public_key}), robot_id="icub", require_signature=False)
    assert lax.check(Command(seq=2, t_operator_ns=2, values=VALUES, run_id=RUN)) is None


def test_estops_have_their_own_sequence_space_and_are_signed_too(keys) -> None:  # type: ignore[no-untyped-def]
    _, signer, verifier = keys
    cmd = signer.sign(Command(seq=0, t_operator_ns=10, values=VALUES, run_id=RUN))
    stop = signer.sign(EmergencyStop(seq=0, t_operator_ns=11, engage=True, run_id=RUN))
    assert verifier.check(cmd) is None and verifier.check(decode(stop.encode())) is None  # type: ignore[arg-type]
    reset_forged = dataclasses.replace(stop, seq=1, engage=False)  # turn a stop into a reset
    assert verifier.check(reset_forged) is Rejection.BAD_SIGNATURE
    assert verifier.check(stop) is Rejection.REPLAYED


def test_keys_round_trip_through_pem() -> None:
    k = SigningKey.generate()
    k2 = SigningKey.from_pem(k.private_pem())
    assert k2.key_id == k.key_id
    ring = Keyring.from_pems({"alice": k.public_pem()})
    assert ring.key_ids == (k.key_id,) and ring.name_of(k.key_id) == "alice"
    with pytest.raises(ConfigError):
        SigningKey.from_pem(b"not a key")
    with pytest.raises(ConfigError):
        Keyring({})


def test_a_new_run_has_its_own_window_and_old_runs_stay_replay_checked(keys) -> None:  # type: ignore[no-untyped-def]
    _, signer, verifier = keys
    run2 = new_run_id()
    a = signer.sign(Command(seq=0, t_operator_ns=10, values=VALUES, run_id=RUN))
    b = signer.sign(Command(seq=0, t_operator_ns=5, values=VALUES, run_id=run2))  # restart: seq 0, any time
    assert verifier.check(a) is None and verifier.check(b) is None
    assert verifier.check(a) is Rejection.REPLAYED and verifier.check(b) is Rejection.REPLAYED
    # a command stamped far in the future does not make later runs stale (no timestamp decides a run)
    future = signer.sign(Command(seq=1, t_operator_ns=2**62, values=VALUES, run_id=run2))
    assert verifier.check(future) is None
    assert verifier.check(signer.sign(Command(seq=0, t_operator_ns=1, values=VALUES, run_id=new_run_id()))) is None


def test_pongs_and_announcements_are_signed_and_checked(keys) -> None:  # type: ignore[no-untyped-def]
    _, signer, verifier = keys
    pong = signer.sign(ClockPong(seq=4, t1_ns=1, t2_ns=2, t3_ns=3, run_id=RUN))
    ann = signer.sign(Announcement(station="operator", seq=0, t_ns=1, run_id=RUN, playout_latency_ns=900_000_000,
                                   info={"flag": True, "x": 1.5}))  # fmt: skip
    assert verifier.check(decode(pong.encode())) is None  # type: ignore[arg-type]
    assert verifier.check(decode(ann.encode())) is None  # type: ignore[arg-type]
    forged = dataclasses.replace(ann, seq=1, playout_latency_ns=60 * 10**9)
    assert verifier.check(forged) is Rejection.BAD_SIGNATURE
    forged_pong = dataclasses.replace(pong, seq=5, t2_ns=10**12, t3_ns=10**12)
    assert verifier.check(forged_pong) is Rejection.BAD_SIGNATURE
    assert verifier.check(Announcement(station="operator", seq=2, t_ns=1, run_id=RUN)) is Rejection.UNSIGNED


def test_budget_bounds_signature_checks_and_refills() -> None:
    """A flood of forged but well-formed messages costs at most the budget's signature checks; genuine ones pass
    again once the budget refills."""
    from shared.command_auth import VerifyBudget
    from shared.token_bucket import BucketConfig

    k = SigningKey.generate()
    signer = CommandSigner(k, robot_id="icub")
    now = [0.0]
    budget = VerifyBudget(per_type={"command": BucketConfig(100.0, 50.0)}, per_key_id=BucketConfig(1000.0, 1000.0))
    v = CommandVerifier(Keyring({"alice": k.public_key}), robot_id="icub", budget=budget, now_s=lambda: now[0])
    forged = [dataclasses.replace(signer.sign(Command(seq=s, t_operator_ns=s, values=VALUES, run_id=RUN)),
                                  signature=bytes(64)) for s in range(1000)]  # fmt: skip
    verdicts = [v.check(m) for m in forged]
    assert verdicts.count(Rejection.BAD_SIGNATURE) == 50
    assert verdicts.count(Rejection.RATE_LIMITED) == 950
    assert v.stats()["signatures_checked"] == 50
    # replays and unknown keys never reach the budget
    good = signer.sign(Command(seq=2000, t_operator_ns=1, values=VALUES, run_id=RUN))
    assert v.check(good) is Rejection.RATE_LIMITED  # the budget is exhausted for everyone: that is the bound
    now[0] += 1.0
    assert v.check(good) is None
    assert v.check(good) is Rejection.REPLAYED
    assert v.stats()["signatures_checked"] == 51


def test_a_flood_in_one_lane_or_type_leaves_the_others_budget() -> None:
    """Forged commands of the current run (an on-path relay's flood) cannot starve the e-stop, and forged stops
    of unknown runs (any other host's flood) cannot starve the current run's stop."""
    k = SigningKey.generate()
    signer = CommandSigner(k, robot_id="icub")
    v = CommandVerifier(Keyring({"alice": k.public_key}), robot_id="icub", now_s=lambda: 0.0)
    for s in range(2000):
        v.check(dataclasses.replace(signer.sign(Command(seq=s, t_operator_ns=s, values=VALUES, run_id=RUN)), signature=bytes(64)))
    for s in range(2000):
        v.check(dataclasses.replace(signer.sign(EmergencyStop(seq=s, t_operator_ns=s, engage=True, run_id=new_run_id())),
                                    signature=bytes(64)), lane="other")  # fmt: skip
    assert v.stats()["rejected"]["rate_limited"] > 3000
    genuine = signer.sign(EmergencyStop(seq=0, t_operator_ns=1, engage=True, run_id=RUN))
    assert v.check(genuine, lane="current") is None
