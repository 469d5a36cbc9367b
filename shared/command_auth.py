"""End-to-end authentication of what the operator sends: Ed25519 signatures and a replay window.

TLS and the access-control lists protect one hop at a time: a relay (a router, the delay emulator) decrypts
and re-encrypts, so a compromised relay could inject or replay messages. The operator therefore signs every
command, emergency stop, clock pong and announcement with its own key (the pongs and the announcement's
playout latency are timing inputs of the robot), and the robot acts on one only if

1. it is signed (when signatures are required) by a key in its :class:`Keyring` (``unknown_key`` otherwise),
2. its (run id, sequence number) has not been accepted before (:class:`ReplayWindow`: ``replayed``,
   ``too_old``),
3. the verification budget of its type and key id is not exhausted (``rate_limited``: dropped unverified), and
4. the Ed25519 signature verifies over the whole message but the signature
   (:meth:`shared.messages._Message.signed_content`), bound to the robot id (``bad_signature``).

The cheap checks come first so that a flood of forged messages costs a look-up each, not a signature check.
On the paper's profile (forward delay Normal(750, 100) ms at 100 Hz) about half of adjacent commands arrive out
of order: those are not replays, so the window accepts any sequence number not yet seen within ``size`` of the
newest one, the scheme of IPsec's anti-replay window (RFC 4303, section 3.4.3).

Everything here is pure apart from the budget's clock (injectable): no I/O (keys are generated from the OS's
randomness by ``cryptography``).
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Callable, Mapping, Union

import msgpack
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import ed25519

from shared.errors import ConfigError, ValidationError
from shared.messages import Announcement, ClockPong, Command, EmergencyStop
from shared.token_bucket import BucketConfig, TokenBucket

__all__ = [
    "Rejection",
    "SigningKey",
    "Keyring",
    "ReplayWindow",
    "VerifyBudget",
    "LANES",
    "SIGNED_TYPES",
    "CommandSigner",
    "CommandVerifier",
    "signed_bytes",
    "key_id_of",
]

Signed = Union[Command, EmergencyStop, Announcement, ClockPong]
SIGNED_TYPES = (Command, EmergencyStop, Announcement, ClockPong)

#: domain separation: a signature made for a Prescient command cannot be reused for anything else
_DOMAIN = b"prescient-signed-message-v2\x00"


class Rejection(str, enum.Enum):
    """Why a message was refused (the value is the counter key in the robot's statistics)."""

    UNSIGNED = "unsigned"  #: no signature while signatures are required
    UNKNOWN_KEY = "unknown_key"  #: signed by a key the robot does not trust
    BAD_SIGNATURE = "bad_signature"  #: the signature does not verify (content altered, forged, other robot)
    REPLAYED = "replayed"  #: this (run, sequence number) was already accepted
    TOO_OLD = "too_old"  #: older than the replay window: cannot be told apart from a replay
    RATE_LIMITED = "rate_limited"  #: beyond the verification budget of its key or key id: dropped unverified


def key_id_of(public_key: ed25519.Ed25519PublicKey) -> str:
    """The key id of a public key: ``ed25519:`` + the first 16 hex digits of SHA-256 of its raw bytes."""
    raw = public_key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    return "ed25519:" + hashlib.sha256(raw).hexdigest()[:16]


def signed_bytes(msg: Signed, robot_id: str) -> bytes:
    """The bytes a signature covers: a domain tag, the robot id and the message without its signature.

    The message part is :meth:`shared.messages._Message.signed_content` (version, type and every field but the
    signature, the key id and the run id included). Binding the robot id stops a message for one robot being
    replayed to another that trusts the same operator key.
    """
    if not isinstance(msg, SIGNED_TYPES):
        raise TypeError(f"only commands, stops, pongs and announcements are signed, not {type(msg).__name__}")
    return _DOMAIN + msgpack.packb(robot_id, use_bin_type=True) + msg.signed_content()


@dataclass(frozen=True, eq=False)
class SigningKey:
    """An operator's Ed25519 private key (with its key id)."""

    private_key: ed25519.Ed25519PrivateKey = dataclasses.field(repr=False)

    @classmethod
    def generate(cls) -> "SigningKey":
        return cls(ed25519.Ed25519PrivateKey.generate())

    @classmethod
    def from_pem(cls, data: bytes) -> "SigningKey":
        """Load an unencrypted PKCS#8 PEM Ed25519 private key (``teleop certs`` writes ``signing-key.pem``)."""
        try:
            key = serialization.load_pem_private_key(data, password=None)
        except (ValueError, TypeError) as e:
            raise ConfigError(f"not an unencrypted PEM private key: {e}") from e
        if not isinstance(key, ed25519.Ed25519PrivateKey):
            raise ConfigError(f"the command-signing key must be Ed25519, got {type(key).__name__}")
        return cls(key)

    @property
    def public_key(self) -> ed25519.Ed25519PublicKey:
        return self.private_key.public_key()

    @property
    def key_id(self) -> str:
        return key_id_of(self.public_key)

    def private_pem(self) -> bytes:
        return self.private_key.private_bytes(
            serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
        )

    def public_pem(self) -> bytes:
        return self.public_key.public_bytes(serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo)


class Keyring:
    """The operator public keys a robot trusts, by key id (read-only after construction).

    Args:
        keys: name -> public key (the name is the operator's, for messages and statistics).
    """

    def __init__(self, keys: Mapping[str, ed25519.Ed25519PublicKey]) -> None:
        if not keys:
            raise ConfigError("a keyring needs at least one trusted operator key (teleop certs writes "
                              "robot/trusted-operators/<operator>.pub.pem)")  # fmt: skip
        self._by_id: dict[str, tuple[str, ed25519.Ed25519PublicKey]] = {}
        for name, k in keys.items():
            if not isinstance(k, ed25519.Ed25519PublicKey):
                raise ConfigError(f"trusted key {name!r} must be an Ed25519 public key, got {type(k).__name__}")
            self._by_id[key_id_of(k)] = (name, k)

    @classmethod
    def from_pems(cls, pems: Mapping[str, bytes]) -> "Keyring":
        """Build from name -> PEM SubjectPublicKeyInfo bytes."""
        keys = {}
        for name, data in pems.items():
            try:
                k = serialization.load_pem_public_key(data)
            except (ValueError, TypeError) as e:
                raise ConfigError(f"trusted key {name!r} is not a PEM public key: {e}") from e
            if not isinstance(k, ed25519.Ed25519PublicKey):
                raise ConfigError(f"trusted key {name!r} must be Ed25519, got {type(k).__name__}")
            keys[name] = k
        return cls(keys)

    def get(self, key_id: str) -> ed25519.Ed25519PublicKey | None:
        entry = self._by_id.get(key_id)
        return None if entry is None else entry[1]

    def name_of(self, key_id: str) -> str | None:
        entry = self._by_id.get(key_id)
        return None if entry is None else entry[0]

    @property
    def key_ids(self) -> tuple[str, ...]:
        return tuple(self._by_id)


class ReplayWindow:
    """Sequence numbers already accepted from one sender run, with out-of-order arrivals allowed.

    State: the highest accepted sequence number ``h`` and a bitmap of which of ``h - size + 1 .. h`` were
    accepted. A new ``seq`` is ``replayed`` if it was accepted before (in the window), ``too_old`` if
    ``seq <= h - size`` (no longer remembered: refused rather than risk a replay), accepted otherwise.
    One window covers one operator run (:attr:`shared.messages.Command.run_id`): a restarted operator counts
    from 0 again in a new window, so no timestamp decides what is a restart.

    Args:
        size: how many sequence numbers below the highest one are remembered (at 100 Hz, 1024 = 10.24 s; it
            must exceed the largest reordering depth, which is about 0.4 s = 40 commands on the paper's profile).
    """

    def __init__(self, size: int = 1024) -> None:
        if size < 1:
            raise ConfigError(f"replay window size = {size!r} must be >= 1")
        self.size = int(size)
        self._mask = (1 << self.size) - 1
        self._highest: int | None = None
        self._bits = 0  # bit i set <=> seq (highest - i) accepted

    @property
    def highest(self) -> int | None:
        """The highest accepted sequence number (None before the first)."""
        return self._highest

    def check(self, seq: int) -> Rejection | None:
        """What :meth:`accept` would decide, without changing the state (None: would accept)."""
        h = self._highest
        if h is None or seq > h:
            return None
        offset = h - seq
        if offset >= self.size:
            return Rejection.TOO_OLD
        if (self._bits >> offset) & 1:
            return Rejection.REPLAYED
        return None

    def accept(self, seq: int) -> Rejection | None:
        """Decide on ``seq`` and record it if accepted; returns None or the rejection."""
        verdict = self.check(seq)
        if verdict is not None:
            return verdict
        h = self._highest
        if h is None:
            self._highest, self._bits = seq, 1
        elif seq > h:
            shift = seq - h
            self._bits = ((self._bits << shift) | 1) & self._mask if shift < self.size else 1
            self._highest = seq
        else:
            self._bits |= 1 << (h - seq)
        return None


#: verification lanes: messages of the robot's current operator run, and of any other run (an e-stop of a
#: restarted operator before its announcement, a new run's first announcement)
LANES = ("current", "other")


@dataclass(frozen=True)
class VerifyBudget:
    """How many signature checks per second the robot spends, per message type and lane, and per key id.

    A message that passes the cheap checks (signed, trusted key id, not a replay) but finds its bucket empty is
    dropped unverified (``rate_limited``): a flood of forged messages costs at most this many Ed25519
    verifications per second. Buckets are kept per (message type, lane): the current run's lane cannot be
    reached by a host that does not know the run id (it travels only operator -> robot), so a flood from such a
    host, even carrying the trusted key id, never takes the budget of the genuine operator's commands or stops;
    and a flood on one key never takes another key's budget (a command flood cannot starve the e-stop). The
    defaults are several times what a genuine operator sends (100 commands, 20 pongs, 1 announcement and at most
    5 stops per second), with bursts for an outage's backlog.

    Attributes:
        per_type: "<type>" (current lane) or "<type>:other" -> bucket; a type without an entry is unbounded.
        per_key_id: one bucket per (trusted key id, type, lane).
    """

    per_type: Mapping[str, BucketConfig] = dataclasses.field(default_factory=lambda: {
        "command": BucketConfig(400.0, 400.0), "command:other": BucketConfig(20.0, 20.0),
        "estop": BucketConfig(50.0, 50.0), "estop:other": BucketConfig(50.0, 50.0),
        "announcement": BucketConfig(20.0, 20.0), "announcement:other": BucketConfig(10.0, 10.0),
        "clock_pong": BucketConfig(100.0, 60.0), "clock_pong:other": BucketConfig(20.0, 20.0)})  # fmt: skip
    per_key_id: BucketConfig = BucketConfig(600.0, 600.0)


class CommandSigner:
    """Signs the operator's commands and emergency stops (pass it as ``OperatorLink(sign=...)``).

    Args:
        key: the operator's signing key.
        robot_id: the robot the commands are for (part of what is signed).
    """

    def __init__(self, key: SigningKey, *, robot_id: str) -> None:
        self._key = key
        self.key_id = key.key_id
        self.robot_id = robot_id

    def __call__(self, msg: Signed) -> tuple[str, bytes]:
        """``(key_id, signature)`` for ``msg``; the signature covers ``msg`` with ``key_id`` set."""
        with_id = dataclasses.replace(msg, key_id=self.key_id, signature=b"")
        return self.key_id, self._key.private_key.sign(signed_bytes(with_id, self.robot_id))

    def sign(self, msg: Signed) -> Signed:
        """A copy of ``msg`` carrying its key id and signature."""
        key_id, sig = self(msg)
        return dataclasses.replace(msg, key_id=key_id, signature=sig)


class CommandVerifier:
    """Checks signatures and replays on the robot (pass it as ``RobotLink(verifier=...)``). Thread-safe.

    Each (key id, message type, run id) has its own :class:`ReplayWindow` (commands, stops, announcements and
    pongs have separate sequence numbers; a restarted operator has a new run id). The checks run cheapest
    first, so that a flood costs little: unsigned, unknown key id, replayed or too old (a window look-up),
    then the verification budget (:class:`VerifyBudget`), and only then the Ed25519 signature. A message is
    recorded in its window only after its signature verified, so forged messages cannot poison the window.

    Args:
        keyring: trusted operator keys.
        robot_id: this robot's id (signatures made for another robot do not verify).
        window_size: see :class:`ReplayWindow`.
        require_signature: refuse unsigned messages (``unsigned``); when False they pass unchecked (a
            migration aid only: then a relay can inject unsigned commands).
        budget: signature checks per second (None: the defaults).
        now_s: monotonic time source for the budget [s] (injectable for tests).
        max_windows: most (key id, type, run) windows remembered; the least recently used is forgotten beyond.
    """

    def __init__(self, keyring: Keyring, *, robot_id: str, window_size: int = 1024, require_signature: bool = True,
                 budget: VerifyBudget | None = None, now_s: Callable[[], float] = time.monotonic,
                 max_windows: int = 64) -> None:  # fmt: skip
        self.keyring = keyring
        self.robot_id = robot_id
        self.window_size = int(window_size)
        ReplayWindow(self.window_size)  # validates the size
        self.require_signature = require_signature
        self.budget = budget or VerifyBudget()
        self._now_s = now_s
        self._max_windows = int(max_windows)
        self._windows: OrderedDict[tuple[str, str, str], ReplayWindow] = OrderedDict()
        t = now_s()
        self._type_buckets = {k: TokenBucket(c, t) for k, c in self.budget.per_type.items()}
        self._key_buckets: dict[tuple[str, str], TokenBucket] = {}
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}
        self._n_accepted = 0
        self._n_verified = 0

    def check(self, msg: Signed, *, lane: str = "current") -> Rejection | None:
        """Verify ``msg``; record it as seen if accepted. Returns None (accept it) or why it was refused.

        ``lane``: "current" for a message of the robot's current operator run, "other" otherwise (its own
        budget, :class:`VerifyBudget`)."""
        verdict = self._admit(msg.TYPE, msg.run_id, msg.key_id, bool(msg.signature), msg.seq, lane)
        return self._count(verdict if verdict is not None else self._verify(msg))

    def _count(self, verdict: Rejection | None) -> Rejection | None:
        with self._lock:
            if verdict is None:
                self._n_accepted += 1
            else:
                self._counts[verdict.value] = self._counts.get(verdict.value, 0) + 1
        return verdict

    def admit(self, kind: str, run_id: str, key_id: str, signed: bool, seq: int, *, lane: str = "current") -> None:
        """The checks that need only raw fields, run before the message is decoded: unsigned, unknown key,
        replayed or too old, then the verification budget (a token is taken). Raises
        :class:`shared.errors.ValidationError` with the :class:`Rejection` value as ``reason`` (counted); a message
        admitted must then go through :meth:`verify_admitted`."""
        verdict = self._admit(kind, run_id, key_id, signed, seq, lane)
        if verdict is not None:
            self._count(verdict)
            raise ValidationError(f"{kind} seq {seq} refused before decoding: {verdict.value}", reason=verdict.value)

    def verify_admitted(self, msg: Signed) -> None:
        """The signature of a message :meth:`admit` let through, and its record in the replay window. Raises
        :class:`shared.errors.ValidationError` (``bad_signature``, ``replayed``), counted."""
        verdict = self._verify(msg)
        if self._count(verdict) is not None:
            raise ValidationError(f"{msg.TYPE} seq {msg.seq} refused: {verdict.value}", reason=verdict.value)  # type: ignore[union-attr]

    def _window(self, key_id: str, kind: str, run_id: str) -> ReplayWindow:
        key = (key_id, kind, run_id)
        w = self._windows.get(key)
        if w is None:
            w = self._windows[key] = ReplayWindow(self.window_size)
            while len(self._windows) > self._max_windows:
                self._windows.popitem(last=False)
        else:
            self._windows.move_to_end(key)
        return w

    def _admit(self, kind: str, run_id: str, key_id: str, signed: bool, seq: int, lane: str) -> Rejection | None:
        if lane not in LANES:
            raise ValueError(f"lane must be one of {LANES}, got {lane!r}")
        if not signed and not key_id:
            return Rejection.UNSIGNED if self.require_signature else None
        if self.keyring.get(key_id) is None:
            return Rejection.UNKNOWN_KEY
        if not isinstance(seq, int) or isinstance(seq, bool) or seq < 0:
            return None  # the full decode refuses it (type or range)
        with self._lock:
            verdict = self._window(key_id, kind, run_id).check(seq)
            if verdict is not None:
                return verdict
            now = self._now_s()
            name = kind if lane == "current" else f"{kind}:other"
            type_bucket = self._type_buckets.get(name)
            key_bucket = self._key_buckets.get((key_id, name))
            if key_bucket is None:
                key_bucket = self._key_buckets[(key_id, name)] = TokenBucket(self.budget.per_key_id, now)
            if (type_bucket is not None and not type_bucket.take(now)) or not key_bucket.take(now):
                return Rejection.RATE_LIMITED
            self._n_verified += 1
        return None

    def _verify(self, msg: Signed) -> Rejection | None:
        """The signature and the replay window's record (nothing for an unsigned message :meth:`_admit` let pass)."""
        if not msg.signature and not msg.key_id:
            return None
        public = self.keyring.get(msg.key_id)
        if public is None:
            return Rejection.UNKNOWN_KEY
        try:
            public.verify(msg.signature, signed_bytes(msg, self.robot_id))
        except InvalidSignature:
            return Rejection.BAD_SIGNATURE
        with self._lock:
            return self._window(msg.key_id, msg.TYPE, msg.run_id).accept(msg.seq)

    def __call__(self, msg: Signed, *, lane: str = "current") -> None:
        """The verify hook: raises :class:`shared.errors.ValidationError` (``reason`` = the
        :class:`Rejection` value) when ``msg`` must not be acted upon."""
        verdict = self.check(msg, lane=lane)
        if verdict is not None:
            who = self.keyring.name_of(msg.key_id) or msg.key_id or "(unsigned)"
            raise ValidationError(f"{msg.TYPE} seq {msg.seq} from {who} refused: {verdict.value}", reason=verdict.value)

    def stats(self) -> dict[str, object]:
        """Accepted count, rejections by reason, signatures checked (JSON-serialisable)."""
        with self._lock:
            return {
                "accepted": self._n_accepted,
                "rejected": dict(self._counts),
                "signatures_checked": self._n_verified,
                "rate_limited_by_type": {k: b.refused for k, b in self._type_buckets.items()},
            }
