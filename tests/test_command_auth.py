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
from shared.messages import Command, EmergencyStop, decode

VALUES = 0.5 * (lower_bounds() + upper_bounds())


class SetModel:
    """The replay rules over unbounded sets (the specification, without the bitmap)."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.accepted: set[int] = set()
        self.t_max: int | None = None
        self.t_floor: int | None = None

    def accept(self, seq: int, t: int) -> Rejection | None:
        if self.t_floor is not None and t <= self.t_floor:
            return Rejection.STALE_RUN
        if self.accepted:
            h = max(self.accepted)
            if seq <= h and t > self.t_max:  # type: ignore[operator]
                self.t_floor = self.t_max
                self.accepted = {seq}
                self.t_max = t
                return None
            if seq <= h - self.size:  # forgotten by the window, even if the model still knows it
                return Rejection.TOO_OLD
            if seq in self.accepted:
                return Rejection.REPLAYED
        self.accepted.add(seq)
        self.t_max = t if self.t_max is None else max(self.t_max, t)
        return None


@st.composite
def arrivals(draw: st.DrawFn) -> tuple[int, list[tuple[int, int]]]:
    """(window size, [(seq, t_operator_ns)]): runs of commands sent with t = base + 10 * seq, shuffled locally,
    with duplicates, stragglers and restarts (a new run counts from 0 again with later times)."""
    size = draw(st.integers(1, 40))
    out: list[tuple[int, int]] = []
    t_base = 0
    for _ in range(draw(st.integers(1, 3))):
        n = draw(st.integers(1, 80))
        sent = [(s, t_base + 10 * s) for s in range(n)]
        order = list(range(n))
        # local reordering: each message may swap with one up to `depth` later
        depth = draw(st.integers(0, 50))
        for i in range(n):
            j = min(n - 1, i + draw(st.integers(0, depth)))
            order[i], order[j] = order[j], order[i]
        run = [sent[i] for i in order]
        # duplicates and replays of earlier messages (also of earlier runs) inserted anywhere
        history = out + run
        for _ in range(draw(st.integers(0, 15))):
            k = draw(st.integers(0, len(history) - 1))
            pos = draw(st.integers(0, len(run)))
            run.insert(pos, history[k])
        out.extend(run)
        t_base += 10 * n + draw(st.integers(1, 1000))
    return size, out


@settings(max_examples=150, deadline=None)
@given(arrivals())
def test_replay_window_matches_the_set_model(case: tuple[int, list[tuple[int, int]]]) -> None:
    size, seq_ts = case
    w, m = ReplayWindow(size), SetModel(size)
    for seq, t in seq_ts:
        expected = m.accept(seq, t)
        assert w.check(seq, t) == expected, (seq, t)
        assert w.accept(seq, t) == expected, (seq, t)


@settings(max_examples=100, deadline=None)
@given(arrivals())
def test_no_message_is_accepted_twice(case: tuple[int, list[tuple[int, int]]]) -> None:
    size, seq_ts = case
    w = ReplayWindow(size)
    accepted = [(s, t) for s, t in seq_ts if w.accept(s, t) is None]
    assert len(accepted) == len(set(accepted))


@settings(max_examples=200, deadline=None)
@given(st.permutations(list(range(60))), st.integers(60, 200))
def test_reordering_shallower_than_the_window_loses_nothing(order: list[int], size: int) -> None:
    """Any permutation of a run is accepted in full when the window covers the whole run."""
    w = ReplayWindow(size)
    assert all(w.accept(s, 10 * s) is None for s in order)
    assert all(w.accept(s, 10 * s) is Rejection.REPLAYED for s in order)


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
    assert all(w.accept(int(s), int(s) * 10_000_000) is None for s in order)


def test_too_old_and_restart_rules() -> None:
    w = ReplayWindow(8)
    assert w.accept(100, 1000) is None
    assert w.accept(92, 920) is Rejection.TOO_OLD  # 100 - 8
    assert w.accept(93, 930) is None  # the oldest remembered
    assert w.accept(100, 1000) is Rejection.REPLAYED
    # the operator restarts: seq from 0, later times; the old run is refused from then on
    assert w.accept(0, 5000) is None and w.n_restarts == 1
    assert w.accept(99, 990) is Rejection.STALE_RUN
    assert w.accept(1, 5010) is None
    assert w.accept(0, 5000) is Rejection.REPLAYED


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
    cmd = signer.sign(Command(seq=3, t_operator_ns=123, values=VALUES))
    wire = decode(cmd.encode())
    assert wire.key_id == signer.key_id and len(wire.signature) == 64  # type: ignore[attr-defined]
    assert verifier.check(wire) is None  # type: ignore[arg-type]
    assert verifier.check(wire) is Rejection.REPLAYED  # type: ignore[arg-type]


@pytest.mark.parametrize("field", ["seq", "t_operator_ns", "values", "key_id", "signature"])
def test_changing_any_signed_field_breaks_the_signature(keys, field: str) -> None:  # type: ignore[no-untyped-def]
    k, signer, verifier = keys
    cmd = signer.sign(Command(seq=3, t_operator_ns=123, values=VALUES))
    changed = {
        "seq": 4,
        "t_operator_ns": 124,
        "values": VALUES + np.eye(len(VALUES))[5] * 1e-9,
        "key_id": key_id_of(SigningKey.generate().public_key),
        "signature": bytes(64),
    }[field]
    bad = decode(dataclasses.replace(cmd, **{field: changed}).encode())
    expected = Rejection.UNKNOWN_KEY if field == "key_id" else Rejection.BAD_SIGNATURE
    assert verifier.check(bad) is expected  # type: ignore[arg-type]
    # a forged message did not use up the genuine sequence number
    assert verifier.check(cmd) is None


def test_other_robot_unsigned_and_foreign_keys_are_refused(keys) -> None:  # type: ignore[no-untyped-def]
    k, _, verifier = keys
    for_bob = CommandSigner(k, robot_id="bob").sign(Command(seq=1, t_operator_ns=1, values=VALUES))
    assert verifier.check(for_bob) is Rejection.BAD_SIGNATURE
    assert verifier.check(Command(seq=2, t_operator_ns=2, values=VALUES)) is Rejection.UNSIGNED
    mallory = CommandSigner(SigningKey.generate(), robot_id="icub").sign(Command(seq=3, t_operator_ns=3, values=VALUES))
    assert verifier.check(mallory) is Rejection.UNKNOWN_KEY
    with pytest.raises(ValidationError) as e:
        verifier(mallory)
    assert e.value.reason == "unknown_key"
    assert verifier.stats()["rejected"] == {"bad_signature": 1, "unsigned": 1, "unknown_key": 2}


def test_unsigned_commands_pass_only_when_signatures_are_optional(keys) -> None:  # type: ignore[no-untyped-def]
    k, _, _ = keys
    lax = CommandVerifier(Keyring({"alice": k.public_key}), robot_id="icub", require_signature=False)
    assert lax.check(Command(seq=2, t_operator_ns=2, values=VALUES)) is None


def test_estops_have_their_own_sequence_space_and_are_signed_too(keys) -> None:  # type: ignore[no-untyped-def]
    _, signer, verifier = keys
    cmd = signer.sign(Command(seq=0, t_operator_ns=10, values=VALUES))
    stop = signer.sign(EmergencyStop(seq=0, t_operator_ns=11, engage=True))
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
