"""Versioned msgpack wire messages, strict on decode.

Every payload is a msgpack map ``{"v": WIRE_VERSION, "type": <name>, ...fields}``. Sequence numbers and
timestamps live inside the message (never rely on the middleware's). Decoding is strict: a payload that is
not msgpack, too large for its type, of an unknown version or type, with a missing or unknown field, a wrong
type, NaN/inf, or a value out of range raises :class:`shared.errors.DecodeError` whose ``reason`` is a short
counter key. Stations count, log and drop such payloads and keep running.

Times are integer nanoseconds on the clock named in the field (``t_operator_ns``: operator clock,
``t_robot_ns`` / ``t_capture_ns``: robot clock). Positions are metres in the robot frame (x forward, y left,
z up, origin on the floor midway between the feet), angles radians.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field, fields
from typing import Any, Callable, ClassVar, Mapping, TypeVar

import msgpack
import numpy as np

from shared.channels import CHANNEL_NAMES, COMMAND_CHANNELS, N_CHANNELS
from shared.errors import DecodeError

__all__ = [
    "WIRE_VERSION",
    "CHANNEL_SET_ID",
    "MAX_PAYLOAD_BYTES",
    "Command",
    "ClockPing",
    "ClockPong",
    "ClockState",
    "RobotState",
    "VideoFrame",
    "Telemetry",
    "Announcement",
    "EmergencyStop",
    "MESSAGE_TYPES",
    "decode",
    "decode_as",
    "check_payload_size",
    "Envelope",
    "open_envelope",
    "new_run_id",
    "run_tag",
    "RUN_ID_HEX",
]

#: 2: operator run ids (``run_id``) in commands, stops, pongs and announcements; pongs and operator
#: announcements signed like commands. A version-1 payload is refused with ``reason="version"``.
WIRE_VERSION = 2

#: length of a run id: 32 lowercase hex digits (128 random bits, :func:`new_run_id`)
RUN_ID_HEX = 32

#: identifies the command channel set (names and units, in order): a command built for another set is refused
CHANNEL_SET_ID: str = "cmd%d-%08x" % (
    N_CHANNELS,
    zlib.crc32(",".join(f"{c.name}:{c.unit}" for c in COMMAND_CHANNELS).encode()),
)

_INT64_MAX = 2**63 - 1
_MAX_STR = 256
_MAX_INFO_ITEMS = 64
_MAX_JOINTS = 64

#: largest accepted payload per message type [bytes]; a receiver checks it on the raw payload length (before
#: copying or unpacking, :func:`check_payload_size`), and :func:`decode` again before unpacking
MAX_PAYLOAD_BYTES: Mapping[str, int] = {
    "command": 4096,
    "clock_ping": 512,
    "clock_pong": 512,
    "video_frame": 4 * 1024 * 1024,
    "telemetry": 16384,
    "announcement": 8192,
    "estop": 1024,
}
_MAX_ANY = max(MAX_PAYLOAD_BYTES.values())

#: msgpack container limits per message type (array items, map items): what the largest valid message needs,
#: so a small payload cannot declare a huge container (the unpacker refuses it before allocating)
_MAX_ARRAY_ITEMS: Mapping[str, int] = {"command": 256, "clock_ping": 0, "clock_pong": 0, "video_frame": 64,
                                       "telemetry": 64, "announcement": 0, "estop": 0}  # fmt: skip
_MAX_MAP_ITEMS = 64


def new_run_id() -> str:
    """A fresh operator run id: 32 hex digits from the OS's randomness (one per operator process start)."""
    import secrets

    return secrets.token_hex(RUN_ID_HEX // 2)


def run_tag(run_id: str) -> str:
    """A public tag of a run id (16 hex digits of its SHA-256): what the robot sends back in acknowledgements.

    The run id itself travels only operator -> robot, so a host that sees only the robot's output (telemetry,
    video) cannot make messages of the current run; the tag still lets the operator recognise its own run.
    """
    import hashlib

    return hashlib.sha256(run_id.encode()).hexdigest()[:16] if run_id else ""


def check_payload_size(kind: str, n_bytes: int) -> None:
    """Refuse a payload of ``n_bytes`` on the key of message type ``kind`` before it is copied or unpacked.

    Call it with ``len(sample.payload)`` (the length of Zenoh's buffer, without copying it).

    Raises:
        DecodeError: ``reason="oversized"``.
    """
    limit = MAX_PAYLOAD_BYTES[kind]
    if n_bytes > limit:
        raise DecodeError(f"{kind} payload of {n_bytes} bytes exceeds its limit of {limit}", reason="oversized")


# ---------------------------------------------------------------- field checkers (wire value -> python value)
def _int(lo: int = 0, hi: int = _INT64_MAX) -> Callable[[str, Any], int]:
    def check(name: str, v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise DecodeError(f"field {name!r} must be an integer, got {type(v).__name__}", reason="type")
        if not lo <= v <= hi:
            raise DecodeError(f"field {name!r} = {v} is outside [{lo}, {hi}]", reason="range")
        return v

    return check


def _float(lo: float = -math.inf, hi: float = math.inf) -> Callable[[str, Any], float]:
    def check(name: str, v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise DecodeError(f"field {name!r} must be a number, got {type(v).__name__}", reason="type")
        f = float(v)
        if not math.isfinite(f):
            raise DecodeError(f"field {name!r} is not finite ({f})", reason="nan")
        if not lo <= f <= hi:
            raise DecodeError(f"field {name!r} = {f} is outside [{lo}, {hi}]", reason="range")
        return f

    return check


def _bool(name: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise DecodeError(f"field {name!r} must be a boolean, got {type(v).__name__}", reason="type")
    return v


def _str(max_len: int = _MAX_STR, choices: tuple[str, ...] | None = None) -> Callable[[str, Any], str]:
    def check(name: str, v: Any) -> str:
        if not isinstance(v, str):
            raise DecodeError(f"field {name!r} must be a string, got {type(v).__name__}", reason="type")
        if len(v) > max_len:
            raise DecodeError(f"field {name!r} is longer than {max_len} characters", reason="oversized")
        if choices is not None and v not in choices:
            raise DecodeError(f"field {name!r} = {v!r} is not one of {choices}", reason="range")
        return v

    return check


def _bytes(max_len: int) -> Callable[[str, Any], bytes]:
    def check(name: str, v: Any) -> bytes:
        if not isinstance(v, (bytes, bytearray)):
            raise DecodeError(f"field {name!r} must be bytes, got {type(v).__name__}", reason="type")
        if len(v) > max_len:
            raise DecodeError(f"field {name!r} is larger than {max_len} bytes", reason="oversized")
        return bytes(v)

    return check


def _run_id(name: str, v: Any) -> str:
    if not isinstance(v, str) or len(v) != RUN_ID_HEX or v.strip("0123456789abcdef"):
        raise DecodeError(f"field {name!r} must be {RUN_ID_HEX} lowercase hex digits (a run id)", reason="run_id")
    return v


def _run_id_or_empty(name: str, v: Any) -> str:
    return "" if v == "" else _run_id(name, v)


def _vec(n: int | None, max_len: int = 1024, lo: float = -1e6, hi: float = 1e6) -> Callable[[str, Any], np.ndarray]:
    def check(name: str, v: Any) -> np.ndarray:
        if not isinstance(v, (list, tuple)):
            raise DecodeError(f"field {name!r} must be a list of numbers, got {type(v).__name__}", reason="type")
        if (n is not None and len(v) != n) or len(v) > max_len:
            raise DecodeError(f"field {name!r} has {len(v)} values, expected {n}", reason="shape")
        if not all(type(x) is float or type(x) is int for x in v):  # (bool is not int here: type(True) is bool)
            raise DecodeError(f"field {name!r} must contain only numbers", reason="type")
        a = np.array(v, dtype=np.float64)
        if a.size and not np.isfinite(a).all():
            raise DecodeError(f"field {name!r} contains NaN or inf", reason="nan")
        if a.size and (a.min() < lo or a.max() > hi):
            raise DecodeError(f"field {name!r} has values outside [{lo}, {hi}]", reason="range")
        a.setflags(write=False)
        return a

    return check


def _str_list(max_items: int) -> Callable[[str, Any], tuple[str, ...]]:
    item = _str()

    def check(name: str, v: Any) -> tuple[str, ...]:
        if not isinstance(v, (list, tuple)) or len(v) > max_items:
            raise DecodeError(f"field {name!r} must be a list of at most {max_items} strings", reason="type")
        return tuple(item(name, x) for x in v)

    return check


def _info(name: str, v: Any) -> dict[str, float | int | str]:
    if not isinstance(v, dict) or len(v) > _MAX_INFO_ITEMS:
        raise DecodeError(f"field {name!r} must be a map of at most {_MAX_INFO_ITEMS} items", reason="type")
    out: dict[str, float | int | str] = {}
    for k, x in v.items():
        if not isinstance(k, str) or len(k) > 64:
            raise DecodeError(f"field {name!r} has a key that is not a short string", reason="type")
        if isinstance(x, bool):
            out[k] = int(x)
        elif isinstance(x, int):
            out[k] = _int(-_INT64_MAX, _INT64_MAX)(f"{name}.{k}", x)
        elif isinstance(x, float):
            out[k] = _float()(f"{name}.{k}", x)
        elif isinstance(x, str):
            out[k] = _str()(f"{name}.{k}", x)
        else:
            raise DecodeError(f"field {name}.{k} must be a number or a string", reason="type")
    return out


def _optional(check: Callable[[str, Any], Any]) -> Callable[[str, Any], Any]:
    def opt(name: str, v: Any) -> Any:
        return None if v is None else check(name, v)

    return opt


def _nested(cls: type["_Message"]) -> Callable[[str, Any], Any]:
    def check(name: str, v: Any) -> Any:
        if not isinstance(v, dict):
            raise DecodeError(f"field {name!r} must be a map", reason="type")
        return cls._from_fields(v, context=name)

    return check


def _to_wire(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return [float(x) for x in v.reshape(-1)]
    if isinstance(v, _Message):
        return v._wire_fields()
    if isinstance(v, tuple):
        return list(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, dict):
        return {k: _to_wire(x) for k, x in v.items()}
    return v


def _canonical(v: Any) -> Any:
    if isinstance(v, dict):
        return [[k, int(x) if isinstance(x, bool) else _canonical(x)] for k, x in sorted(v.items())]
    return _to_wire(v)


M = TypeVar("M", bound="_Message")


class _Message:
    """Base of the wire messages: subclasses are frozen dataclasses with a ``SCHEMA`` of field checkers."""

    TYPE: ClassVar[str] = ""
    SCHEMA: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {}

    def _wire_fields(self) -> dict[str, Any]:
        return {f.name: _to_wire(getattr(self, f.name)) for f in fields(self)}  # type: ignore[arg-type]

    def signed_content(self) -> bytes:
        """The bytes a signature covers: version, type and every field but ``signature``, canonically packed
        (maps as sorted key/value pairs, booleans inside maps as 0/1, as the receiver decodes them)."""
        body = [[f.name, _canonical(getattr(self, f.name))] for f in fields(self) if f.name != "signature"]  # type: ignore[arg-type]
        return msgpack.packb([WIRE_VERSION, self.TYPE, body], use_bin_type=True)

    def encode(self) -> bytes:
        """The msgpack payload of this message (checked by decoding rules on the receiving side)."""
        body = {"v": WIRE_VERSION, "type": self.TYPE}
        body.update(self._wire_fields())
        return msgpack.packb(body, use_bin_type=True)

    @classmethod
    def _from_fields(cls: type[M], body: Mapping[str, Any], *, context: str) -> M:
        missing = [k for k in cls.SCHEMA if k not in body]
        if missing:
            raise DecodeError(f"{context}: missing field(s) {missing}", reason="missing")
        unknown = [k for k in body if k not in cls.SCHEMA]
        if unknown:
            raise DecodeError(f"{context}: unknown field(s) {unknown!r}", reason="unknown_field")
        values = {k: check(k, body[k]) for k, check in cls.SCHEMA.items()}
        obj = cls(**values)
        obj._check()
        return obj

    def _check(self) -> None:
        """Cross-field checks of a decoded message (override)."""

    @classmethod
    def decode(cls: type[M], payload: bytes) -> M:
        """Decode a payload that must be of this type; raises DecodeError otherwise."""
        return decode_as(cls, payload)


def _arr(n: int) -> Any:
    return field(default_factory=lambda: np.zeros(n))


# ---------------------------------------------------------------- messages
@dataclass(frozen=True, eq=False)
class Command(_Message):
    """An operator command (operator -> robot), 100 Hz.

    Attributes:
        seq: sequence number, increasing by one per command from the operator's start.
        t_operator_ns: operator clock when the command's values were sampled [ns].
        values: shape (N_CHANNELS,), :data:`shared.channels.CHANNEL_NAMES` order, SI units, robot frame.
        run_id: the operator run that sent it (:func:`new_run_id` at the operator's start; signed): the robot
            executes commands of the current run only (the run whose announcement arrived last).
        channel_set: :data:`CHANNEL_SET_ID` of the sender (a different channel set is refused).
        key_id: identifier of the key that signed the command ("" when unsigned).
        signature: end-to-end signature over the command's content and sequence number (b"" when unsigned).
    """

    TYPE: ClassVar[str] = "command"
    seq: int
    t_operator_ns: int
    values: np.ndarray
    run_id: str
    channel_set: str = CHANNEL_SET_ID
    key_id: str = ""
    signature: bytes = b""

    SCHEMA: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        "seq": _int(),
        "t_operator_ns": _int(-_INT64_MAX, _INT64_MAX),
        "values": _vec(None, max_len=256),
        "run_id": _run_id,
        "channel_set": _str(64),
        "key_id": _str(64),
        "signature": _bytes(512),
    }

    def _check(self) -> None:
        if self.channel_set != CHANNEL_SET_ID or self.values.shape != (N_CHANNELS,):
            raise DecodeError(
                f"command for channel set {self.channel_set!r} with {self.values.shape[0]} values; this robot "
                f"expects {CHANNEL_SET_ID!r} ({N_CHANNELS} channels: {', '.join(CHANNEL_NAMES)}): update the "
                "operator station to the same Prescient version",
                reason="channels",
            )



@dataclass(frozen=True, eq=False)
class ClockPing(_Message):
    """NTP-style request (robot -> operator): ``t1_ns`` is the robot clock at send."""

    TYPE: ClassVar[str] = "clock_ping"
    seq: int
    t1_ns: int
    SCHEMA: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        "seq": _int(),
        "t1_ns": _int(-_INT64_MAX, _INT64_MAX),
    }


@dataclass(frozen=True, eq=False)
class ClockPong(_Message):
    """NTP-style answer (operator -> robot): the ping's ``t1_ns`` echoed, ``t2_ns`` operator clock at receipt,
    ``t3_ns`` operator clock at send. The robot adds ``t4_ns`` (robot clock at receipt). ``run_id``, ``key_id``
    and ``signature`` as for :class:`Command`: a pong that is not signed by a trusted operator key (secure mode)
    or not of the current run never touches the robot's clock estimate."""

    TYPE: ClassVar[str] = "clock_pong"
    seq: int
    t1_ns: int
    t2_ns: int
    t3_ns: int
    run_id: str
    key_id: str = ""
    signature: bytes = b""
    SCHEMA: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        "seq": _int(),
        "t1_ns": _int(-_INT64_MAX, _INT64_MAX),
        "t2_ns": _int(-_INT64_MAX, _INT64_MAX),
        "t3_ns": _int(-_INT64_MAX, _INT64_MAX),
        "run_id": _run_id,
        "key_id": _str(64),
        "signature": _bytes(512),
    }

    def _check(self) -> None:
        if self.t3_ns < self.t2_ns:
            raise DecodeError("clock pong answered before it was received (t3 < t2)", reason="range")


@dataclass(frozen=True, eq=False)
class ClockState(_Message):
    """The robot's clock offset estimate, shared with the operator so both sides convert with one number.

    Attributes:
        theta_ns: operator clock = robot clock + theta [ns].
        theta_std_ns: one-sigma uncertainty of theta [ns] (does not include the unobservable delay asymmetry).
        converged: the estimate is good enough to convert times with.
        t_robot_ns: robot clock when the estimate was made [ns].
        drift_ppm: estimated rate of the operator clock relative to the robot's, minus one [ppm].
    """

    TYPE: ClassVar[str] = "clock_state"
    theta_ns: int = 0
    theta_std_ns: int = 0
    converged: bool = False
    t_robot_ns: int = 0
    drift_ppm: float = 0.0
    SCHEMA: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        "theta_ns": _int(-_INT64_MAX, _INT64_MAX),
        "theta_std_ns": _int(0, _INT64_MAX),
        "converged": _bool,
        "t_robot_ns": _int(-_INT64_MAX, _INT64_MAX),
        "drift_ppm": _float(-1e5, 1e5),
    }


@dataclass(frozen=True, eq=False)
class RobotState(_Message):
    """The robot's state at one instant (robot clock), attached to every video frame.

    Attributes:
        t_robot_ns: robot clock of the simulation state [ns].
        l_hand, r_hand, com: achieved positions, shape (3,) [m], robot frame.
        l_hand_ref, r_hand_ref: hand references being executed, shape (3,) [m].
        reference_seq: sequence number of the newest command held (-1 when none).
        mode: what the robot does (e.g. "idle", "delayed", "compensated", "stopping", "stopped").
    """

    TYPE: ClassVar[str] = "robot_state"
    t_robot_ns: int = 0
    l_hand: np.ndarray = _arr(3)
    r_hand: np.ndarray = _arr(3)
    com: np.ndarray = _arr(3)
    l_hand_ref: np.ndarray = _arr(3)
    r_hand_ref: np.ndarray = _arr(3)
    reference_seq: int = -1
    mode: str = "idle"
    SCHEMA: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        "t_robot_ns": _int(-_INT64_MAX, _INT64_MAX),
        "l_hand": _vec(3, lo=-10, hi=10),
        "r_hand": _vec(3, lo=-10, hi=10),
        "com": _vec(3, lo=-10, hi=10),
        "l_hand_ref": _vec(3, lo=-10, hi=10),
        "r_hand_ref": _vec(3, lo=-10, hi=10),
        "reference_seq": _int(-1),
        "mode": _str(32),
    }


@dataclass(frozen=True, eq=False)
class VideoFrame(_Message):
    """One JPEG camera frame (robot -> operator), 30 Hz per camera.

    Attributes:
        seq: per-camera sequence number.
        camera: camera name (e.g. "head", "external").
        t_capture_ns: robot clock of the simulation state that was rendered, taken before rendering [ns].
        width, height: image size [px].
        jpeg: the JPEG bytes as encoded (no base64).
        state: the robot's state at capture.
        clock: the robot's clock offset estimate when the frame was sent.
    """

    TYPE: ClassVar[str] = "video_frame"
    seq: int
    camera: str
    t_capture_ns: int
    width: int
    height: int
    jpeg: bytes
    state: RobotState = field(default_factory=RobotState)
    clock: ClockState = field(default_factory=ClockState)
    SCHEMA: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        "seq": _int(),
        "camera": _str(32),
        "t_capture_ns": _int(-_INT64_MAX, _INT64_MAX),
        "width": _int(1, 4096),
        "height": _int(1, 4096),
        "jpeg": _bytes(MAX_PAYLOAD_BYTES["video_frame"] - 4096),
        "state": _nested(RobotState),
        "clock": _nested(ClockState),
    }

    def _check(self) -> None:
        if not self.jpeg.startswith(b"\xff\xd8"):
            raise DecodeError("video frame payload is not a JPEG (no SOI marker)", reason="not_jpeg")


@dataclass(frozen=True, eq=False)
class Telemetry(_Message):
    """Robot telemetry (robot -> operator), 100 Hz.

    Attributes:
        seq: sequence number.
        t_robot_ns: robot clock [ns].
        joint_names: names of the joints, matching ``joint_positions``.
        joint_positions: shape (len(joint_names),) [rad].
        l_hand, r_hand, com: achieved positions, shape (3,) [m].
        reference: the command being executed, shape (N_CHANNELS,).
        reference_source: where the reference came from ("delayed", "compensated", "blend", "hold", ...).
        info: per-tick facts (task, blend weight, tau_f_s, tau_b_hat_s, horizon_s, fallback reason, ...).
    """

    TYPE: ClassVar[str] = "telemetry"
    seq: int
    t_robot_ns: int
    joint_names: tuple[str, ...]
    joint_positions: np.ndarray
    l_hand: np.ndarray
    r_hand: np.ndarray
    com: np.ndarray
    reference: np.ndarray
    reference_source: str
    info: dict[str, float | int | str] = field(default_factory=dict)
    SCHEMA: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        "seq": _int(),
        "t_robot_ns": _int(-_INT64_MAX, _INT64_MAX),
        "joint_names": _str_list(_MAX_JOINTS),
        "joint_positions": _vec(None, max_len=_MAX_JOINTS, lo=-100, hi=100),
        "l_hand": _vec(3, lo=-10, hi=10),
        "r_hand": _vec(3, lo=-10, hi=10),
        "com": _vec(3, lo=-10, hi=10),
        "reference": _vec(N_CHANNELS, lo=-100, hi=100),
        "reference_source": _str(32),
        "info": _info,
    }

    def _check(self) -> None:
        if len(self.joint_names) != self.joint_positions.shape[0]:
            raise DecodeError("telemetry joint_names and joint_positions differ in length", reason="shape")


@dataclass(frozen=True, eq=False)
class Announcement(_Message):
    """A station's presence and settings, sent about once a second and on change.

    Attributes:
        station: "operator" or "robot".
        seq: sequence number.
        t_ns: the sender's clock [ns].
        playout_latency_ns: (operator) the fixed video playout latency L [ns], which the robot uses as
            tau_b_hat; None until chosen.
        playout_effective_seq: (operator) first frame sequence number (head camera) shown with this L.
        status: short state ("starting", "running", "stopping", ...).
        info: other facts (versions, profile, ...).
        run_id: the sender's run (a new one at each process start). An operator announcement makes its run
            the robot's current run (commands of other runs are refused from then on).
        robot_run_id: (operator) the run id of the robot process it is addressed to, as learnt from the robot's
            announcements ("" before one arrived). The robot takes an announcement as fresh only when it names
            the robot's own run: an announcement recorded in an earlier robot process's lifetime and replayed
            to a restarted robot cannot make an old operator run current again.
        key_id, signature: (operator) end-to-end signature as for :class:`Command`: the playout latency is a
            timing input of the robot, so a relay must not be able to forge it.
    """

    TYPE: ClassVar[str] = "announcement"
    station: str
    seq: int
    t_ns: int
    run_id: str
    playout_latency_ns: int | None = None
    playout_effective_seq: int | None = None
    status: str = "running"
    info: dict[str, float | int | str] = field(default_factory=dict)
    robot_run_id: str = ""
    key_id: str = ""
    signature: bytes = b""
    SCHEMA: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        "station": _str(16, ("operator", "robot")),
        "seq": _int(),
        "t_ns": _int(-_INT64_MAX, _INT64_MAX),
        "run_id": _run_id,
        "robot_run_id": _run_id_or_empty,
        "playout_latency_ns": _optional(_int(0, 60 * 10**9)),
        "playout_effective_seq": _optional(_int()),
        "status": _str(32),
        "info": _info,
        "key_id": _str(64),
        "signature": _bytes(512),
    }


@dataclass(frozen=True, eq=False)
class EmergencyStop(_Message):
    """Operator emergency stop (engage) or its explicit reset (operator -> robot).

    Attributes:
        seq: sequence number.
        t_operator_ns: operator clock [ns].
        engage: True to stop (category 1), False to reset after a stop.
        run_id: the operator run that sent it. An engaging stop of any run stops the robot (stop always wins);
            a reset is honoured only from the current run.
        key_id, signature: end-to-end signature, as for :class:`Command`.
    """

    TYPE: ClassVar[str] = "estop"
    seq: int
    t_operator_ns: int
    engage: bool
    run_id: str
    key_id: str = ""
    signature: bytes = b""
    SCHEMA: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        "seq": _int(),
        "t_operator_ns": _int(-_INT64_MAX, _INT64_MAX),
        "engage": _bool,
        "run_id": _run_id,
        "key_id": _str(64),
        "signature": _bytes(512),
    }


MESSAGE_TYPES: Mapping[str, type[_Message]] = {
    cls.TYPE: cls
    for cls in (Command, ClockPing, ClockPong, ClockState, RobotState, VideoFrame, Telemetry, Announcement, EmergencyStop)
}
# ClockState and RobotState travel nested; they have no size entry of their own and are not top-level types.
_TOP_LEVEL = {k: v for k, v in MESSAGE_TYPES.items() if k in MAX_PAYLOAD_BYTES}


def decode(payload: bytes | bytearray | memoryview) -> _Message:
    """Decode any top-level message.

    Raises:
        DecodeError: with ``reason`` in {"oversized", "malformed", "version", "unknown_type", "missing",
            "unknown_field", "type", "nan", "range", "shape", "channels", "not_jpeg", "wrong_type", "run_id"}.
    """
    cls, body = _unpack(bytes(payload), None)
    return cls._from_fields(body, context=cls.TYPE)


def _unpack(data: bytes, expected: str | None) -> tuple[type[_Message], dict[str, Any]]:
    """The message class and its raw fields (version and type checked and removed), before field validation."""
    if expected is not None:
        check_payload_size(expected, len(data))
    elif len(data) > _MAX_ANY:
        raise DecodeError(f"payload of {len(data)} bytes exceeds the largest message ({_MAX_ANY})", reason="oversized")
    limit = MAX_PAYLOAD_BYTES[expected] if expected is not None else _MAX_ANY
    arrays = _MAX_ARRAY_ITEMS[expected] if expected is not None else max(_MAX_ARRAY_ITEMS.values())
    try:
        # container and string limits: a declared length beyond them is refused before anything is allocated;
        # nesting deeper than msgpack's fixed stack raises StackError (a ValueError)
        body = msgpack.unpackb(data, raw=False, strict_map_key=True, use_list=True, max_array_len=arrays,
                               max_map_len=_MAX_MAP_ITEMS, max_str_len=min(limit, 4096), max_bin_len=limit,
                               max_ext_len=0)  # fmt: skip
    except (ValueError, msgpack.UnpackException, TypeError, RecursionError) as e:
        if "exceeds max_" in str(e):
            raise DecodeError(f"payload declares a container or string too large: {e}", reason="oversized") from e
        raise DecodeError(f"payload is not valid msgpack: {e}", reason="malformed") from e
    if not isinstance(body, dict):
        raise DecodeError("payload is not a msgpack map", reason="malformed")
    version = body.pop("v", None)
    if version != WIRE_VERSION:
        raise DecodeError(
            f"wire version {version!r} is not supported (this station speaks {WIRE_VERSION}): run the same "
            "Prescient version on both stations",
            reason="version",
        )
    kind = body.pop("type", None)
    cls = _TOP_LEVEL.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise DecodeError(f"unknown message type {kind!r}; known: {sorted(_TOP_LEVEL)}", reason="unknown_type")
    check_payload_size(cls.TYPE, len(data))
    return cls, body


@dataclass(frozen=True, eq=False)
class Envelope:
    """A payload unpacked but not yet validated: enough to refuse it cheaply before the full decode.

    Build it with :func:`open_envelope`; :meth:`message` validates every field (what :func:`decode_as` does).

    Attributes:
        cls: the message type.
        run_id, key_id: the raw values of those fields ("" when absent or not strings).
        signed: a non-empty signature field is present.
        seq: the raw sequence number (-1 when absent or not an integer).
    """

    cls: type[_Message]
    run_id: str
    key_id: str
    signed: bool
    seq: int
    _body: dict = field(repr=False)

    def message(self) -> Any:
        """The validated message (raises :class:`shared.errors.DecodeError` as :func:`decode_as` does)."""
        return self.cls._from_fields(self._body, context=self.cls.TYPE)


def open_envelope(cls: type[M], payload: bytes | bytearray | memoryview) -> Envelope:
    """Unpack a payload that must be of type ``cls`` (limited unpacker, version and type checked) without
    validating its fields: a few microseconds, so that a receiver can refuse a message of another run, an
    unsigned one or one of an unknown key before paying for the full decode and the signature."""
    got, body = _unpack(bytes(payload), cls.TYPE)
    if got is not cls:
        raise DecodeError(f"expected a {cls.TYPE!r} message, got {got.TYPE!r}", reason="wrong_type")
    run_id, key_id, sig, seq = body.get("run_id"), body.get("key_id"), body.get("signature"), body.get("seq")
    return Envelope(cls, run_id if isinstance(run_id, str) else "", key_id if isinstance(key_id, str) else "",
                    isinstance(sig, (bytes, bytearray)) and len(sig) > 0,
                    seq if type(seq) is int else -1, body)  # fmt: skip


def decode_as(cls: type[M], payload: bytes | bytearray | memoryview) -> M:
    """Decode a payload that must be of type ``cls`` (the unpacker limited to that type's sizes)."""
    return open_envelope(cls, payload).message()
