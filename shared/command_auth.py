"""End-to-end authentication of operator commands: Ed25519 signatures and a replay window.

TLS and the access-control lists protect one hop at a time: a relay (a router, the delay emulator) decrypts
and re-encrypts, so a compromised relay could inject or replay commands. The operator therefore signs every
command with its own key, and the robot executes a command only if

1. it is signed (when signatures are required) by a key in its :class:`Keyring` (``unknown_key`` otherwise),
2. the Ed25519 signature verifies over the command's content, sequence number and key id
   (:meth:`shared.messages.Command.signed_content`) bound to the robot id (``bad_signature``), and
3. its sequence number has not been executed before (:class:`ReplayWindow`: ``replayed``, ``too_old``,
   ``stale_run``).

On the paper's profile (forward delay Normal(750, 100) ms at 100 Hz) about half of adjacent commands arrive out
of order: those are not replays, so the window accepts any sequence number not yet seen within ``size`` of the
newest one, the scheme of IPsec's anti-replay window (RFC 4303, section 3.4.3).

Everything here is pure: no I/O, no clock (keys are generated from the OS's randomness by ``cryptography``).
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import threading
from dataclasses import dataclass
from typing import Mapping, Union

import msgpack
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import ed25519

from shared.errors import ConfigError, ValidationError
from shared.messages import WIRE_VERSION, Command, EmergencyStop

__all__ = [
    "Rejection",
    "SigningKey",
    "Keyring",
    "ReplayWindow",
    "CommandSigner",
    "CommandVerifier",
    "signed_bytes",
    "key_id_of",
]

Signed = Union[Command, EmergencyStop]

#: domain separation: a signature made for a Prescient command cannot be reused for anything else
_DOMAIN = b"prescient-signed-message-v1\x00"


class Rejection(str, enum.Enum):
    """Why a command was refused (the value is the counter key in the robot's statistics)."""

    UNSIGNED = "unsigned"  #: no signature while signatures are required
    UNKNOWN_KEY = "unknown_key"  #: signed by a key the robot does not trust
    BAD_SIGNATURE = "bad_signature"  #: the signature does not verify (content altered, forged, other robot)
    REPLAYED = "replayed"  #: this sequence number was already accepted
    TOO_OLD = "too_old"  #: older than the replay window: cannot be told apart from a replay
    STALE_RUN = "stale_run"  #: from an earlier run of the operator (before its newest restart)


def key_id_of(public_key: ed25519.Ed25519PublicKey) -> str:
    """The key id of a public key: ``ed25519:`` + the first 16 hex digits of SHA-256 of its raw bytes."""
    raw = public_key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    return "ed25519:" + hashlib.sha256(raw).hexdigest()[:16]


def signed_bytes(msg: Signed, robot_id: str) -> bytes:
    """The bytes a signature covers: a domain tag, the robot id and the message without its signature.

    For a :class:`Command` that is :meth:`Command.signed_content` (version, type, seq, t_operator_ns, values,
    channel set, key id); an :class:`EmergencyStop` is covered the same way (version, type, seq, t_operator_ns,
    engage, key id). Binding the robot id stops a command for one robot being replayed to another that trusts
    the same operator key.
    """
    if isinstance(msg, Command):
        body = msg.signed_content()
    elif isinstance(msg, EmergencyStop):
        body = msgpack.packb([WIRE_VERSION, msg.TYPE, msg.seq, msg.t_operator_ns, msg.engage, msg.key_id], use_bin_type=True)
    else:
        raise TypeError(f"only commands and emergency stops are signed, not {type(msg).__name__}")
    return _DOMAIN + msgpack.packb(robot_id, use_bin_type=True) + body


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
    """Sequence numbers already accepted from one sender, with out-of-order arrivals allowed.

    State: the highest accepted sequence number ``h``, a bitmap of which of ``h - size + 1 .. h`` were accepted,
    the largest accepted send time ``t_max`` and a floor ``t_floor`` (the ``t_max`` of the operator's previous
    run). A new ``(seq, t)`` is

    - ``stale_run`` if ``t <= t_floor`` (sent before the operator's newest restart),
    - accepted as the *first command of a new run* if ``seq <= h`` and ``t > t_max``: one run's send times do not
      decrease with its sequence numbers (they come from the operator's monotonic clock), so an older or equal
      sequence number with a newer time can only be a restarted operator counting from 0 again; since ``t`` is
      covered by the signature a relay cannot fake it. The window restarts and ``t_floor`` becomes the old
      ``t_max``, so nothing of the earlier run is accepted afterwards;
    - ``replayed`` if ``seq`` was accepted before (in the window),
    - ``too_old`` if ``seq <= h - size`` (no longer remembered: refused rather than risk a replay),
    - accepted otherwise.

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
        self._t_max: int | None = None
        self._t_floor: int | None = None
        self.n_restarts = 0

    @property
    def highest(self) -> int | None:
        """The highest accepted sequence number of the current run (None before the first)."""
        return self._highest

    def check(self, seq: int, t_operator_ns: int) -> Rejection | None:
        """What :meth:`accept` would decide, without changing the state (None: would accept)."""
        if self._t_floor is not None and t_operator_ns <= self._t_floor:
            return Rejection.STALE_RUN
        h = self._highest
        if h is None:
            return None
        if seq <= h and self._t_max is not None and t_operator_ns > self._t_max:
            return None  # a restarted operator
        if seq > h:
            return None
        offset = h - seq
        if offset >= self.size:
            return Rejection.TOO_OLD
        if (self._bits >> offset) & 1:
            return Rejection.REPLAYED
        return None

    def accept(self, seq: int, t_operator_ns: int) -> Rejection | None:
        """Decide on ``(seq, t_operator_ns)`` and record it if accepted; returns None or the rejection."""
        verdict = self.check(seq, t_operator_ns)
        if verdict is not None:
            return verdict
        h = self._highest
        if h is not None and seq <= h and self._t_max is not None and t_operator_ns > self._t_max:
            self._t_floor = self._t_max
            self._highest, self._bits, self._t_max = None, 0, None
            self.n_restarts += 1
            h = None
        if h is None:
            self._highest, self._bits = seq, 1
        elif seq > h:
            shift = seq - h
            self._bits = ((self._bits << shift) | 1) & self._mask if shift < self.size else 1
            self._highest = seq
        else:
            self._bits |= 1 << (h - seq)
        self._t_max = t_operator_ns if self._t_max is None else max(self._t_max, t_operator_ns)
        return None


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
    """Checks signatures and replays on the robot (pass it as ``RobotLink(verify=...)``). Thread-safe.

    Commands and emergency stops have separate sequence numbers, so each (key id, message type) has its own
    :class:`ReplayWindow`. A message is recorded in the window only after its signature verified, so forged
    messages cannot poison the window.

    Args:
        keyring: trusted operator keys.
        robot_id: this robot's id (signatures made for another robot do not verify).
        window_size: see :class:`ReplayWindow`.
        require_signature: refuse unsigned messages (``unsigned``); when False they pass unchecked (a
            migration aid only: then a relay can inject unsigned commands).
    """

    def __init__(self, keyring: Keyring, *, robot_id: str, window_size: int = 1024, require_signature: bool = True) -> None:
        self.keyring = keyring
        self.robot_id = robot_id
        self.window_size = int(window_size)
        ReplayWindow(self.window_size)  # validates the size
        self.require_signature = require_signature
        self._windows: dict[tuple[str, str], ReplayWindow] = {}
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}
        self._n_accepted = 0

    def check(self, msg: Signed) -> Rejection | None:
        """Verify ``msg``; record it as seen if accepted. Returns None (execute it) or why it was refused."""
        verdict = self._check(msg)
        with self._lock:
            if verdict is None:
                self._n_accepted += 1
            else:
                self._counts[verdict.value] = self._counts.get(verdict.value, 0) + 1
        return verdict

    def _check(self, msg: Signed) -> Rejection | None:
        if not msg.signature and not msg.key_id:
            return Rejection.UNSIGNED if self.require_signature else None
        public = self.keyring.get(msg.key_id)
        if public is None:
            return Rejection.UNKNOWN_KEY
        try:
            public.verify(msg.signature, signed_bytes(msg, self.robot_id))
        except InvalidSignature:
            return Rejection.BAD_SIGNATURE
        with self._lock:
            w = self._windows.get((msg.key_id, msg.TYPE))
            if w is None:
                w = self._windows[(msg.key_id, msg.TYPE)] = ReplayWindow(self.window_size)
            return w.accept(msg.seq, msg.t_operator_ns)

    def __call__(self, msg: Signed) -> None:
        """The ``RobotLink`` verify hook: raises :class:`shared.errors.ValidationError` (``reason`` = the
        :class:`Rejection` value) when ``msg`` must not be executed."""
        verdict = self.check(msg)
        if verdict is not None:
            who = self.keyring.name_of(msg.key_id) or msg.key_id or "(unsigned)"
            raise ValidationError(f"{msg.TYPE} seq {msg.seq} from {who} refused: {verdict.value}", reason=verdict.value)

    def stats(self) -> dict[str, object]:
        """Accepted count, rejections by reason and operator restarts seen (JSON-serialisable)."""
        with self._lock:
            return {
                "accepted": self._n_accepted,
                "rejected": dict(self._counts),
                "operator_restarts": sum(w.n_restarts for w in self._windows.values()),
            }

