"""Foxglove's message schemas for a session: camera frames, hand frames and the hands' plot series.

Pure functions (no I/O): they turn what a station records into the bytes of Foxglove's well-known messages,
encoded by the maintained ``foxglove-sdk`` package (protobuf, with the schemas it publishes), and read a camera
frame back without a protobuf runtime.

* a camera frame is a ``foxglove.CompressedImage`` (``format="jpeg"``, ``timestamp`` = capture time on the
  robot clock, ``frame_id`` = the camera's name): Foxglove's Image panel shows it;
* the hands are a ``foxglove.FrameTransforms`` from :data:`WORLD_FRAME` (the robot frame: origin on the floor
  between the feet, x forward, y left, z up, metres) to ``l_hand``, ``r_hand`` (measured) and ``l_hand_ref``,
  ``r_hand_ref`` (the references being executed), identity rotations: the 3D panel draws them as frames;
* the same positions as a JSON object with named fields (:func:`hands_message`) for the Plot panel
  (message paths such as ``/hands.l_hand.x`` or ``/hands.l_error_m``).

The SDK is imported on first use, so a station that records nothing never loads it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from shared.errors import DecodeError, MissingDependencyError, ValidationError

__all__ = [
    "WORLD_FRAME",
    "MAX_TIMESTAMP_NS",
    "HAND_FRAMES",
    "IMAGE_SCHEMA_NAME",
    "TRANSFORMS_SCHEMA_NAME",
    "ChannelSpec",
    "ProtobufSchema",
    "image_schema",
    "transforms_schema",
    "encode_compressed_image",
    "decode_compressed_image",
    "CompressedImageFields",
    "encode_hand_transforms",
    "hands_message",
    "HANDS_JSON_SCHEMA",
]

#: the parent frame of every transform: the robot frame (floor between the feet, x forward, y left, z up)
WORLD_FRAME = "world"
#: child frames of the hand transforms, in the order :func:`encode_hand_transforms` writes them
HAND_FRAMES: tuple[str, ...] = ("l_hand", "r_hand", "l_hand_ref", "r_hand_ref")
IMAGE_SCHEMA_NAME = "foxglove.CompressedImage"
TRANSFORMS_SCHEMA_NAME = "foxglove.FrameTransforms"

_XYZ = {"type": "object", "properties": {a: {"type": "number"} for a in "xyz"}}
#: JSON schema of :func:`hands_message` (positions [m] in the robot frame, errors [m])
HANDS_JSON_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {"t_robot_ns": {"type": "integer"}, **{f: _XYZ for f in HAND_FRAMES},
                   "l_error_m": {"type": "number"}, "r_error_m": {"type": "number"}},
    "required": ["t_robot_ns", *HAND_FRAMES],
}  # fmt: skip


@dataclass(frozen=True)
class ChannelSpec:
    """A channel as recorded and served: topic, message encoding and schema (name, encoding, bytes)."""

    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes


@dataclass(frozen=True)
class ProtobufSchema:
    """A protobuf schema as an MCAP file or a Foxglove server carries it.

    Attributes:
        name: the message's full name (e.g. ``foxglove.CompressedImage``).
        data: the serialized ``google.protobuf.FileDescriptorSet`` defining it.
    """

    name: str
    data: bytes
    encoding: str = "protobuf"


def _sdk_messages() -> Any:
    try:
        import foxglove.messages as m
    except ImportError as e:
        raise MissingDependencyError(
            "recording or serving a session needs the Foxglove SDK: pip install -c deploy/constraints.txt foxglove-sdk"
        ) from e
    return m


def _schema(cls: Any) -> ProtobufSchema:
    s = cls.get_schema()
    if s.encoding != "protobuf":  # the SDK's well-known types are protobuf; anything else is not what we record
        raise MissingDependencyError(f"foxglove-sdk gave a {s.encoding!r} schema for {s.name}; install the "
                                     "version pinned in deploy/constraints.txt")  # fmt: skip
    return ProtobufSchema(name=str(s.name), data=bytes(s.data))


def image_schema() -> ProtobufSchema:
    """The ``foxglove.CompressedImage`` schema (as published by the SDK)."""
    return _schema(_sdk_messages().CompressedImage)


def transforms_schema() -> ProtobufSchema:
    """The ``foxglove.FrameTransforms`` schema (as published by the SDK)."""
    return _schema(_sdk_messages().FrameTransforms)


#: the latest time a Foxglove timestamp holds (unsigned 32-bit seconds) [ns]
MAX_TIMESTAMP_NS = (2**32 - 1) * 1_000_000_000 + 999_999_999


def _timestamp(m: Any, t_ns: int) -> Any:
    # Foxglove timestamps are unsigned 32-bit seconds: our clocks are monotonic and positive, far inside
    t = min(max(0, int(t_ns)), MAX_TIMESTAMP_NS)
    return m.Timestamp(sec=t // 1_000_000_000, nsec=t % 1_000_000_000)


def encode_compressed_image(jpeg: bytes, *, t_capture_ns: int, frame_id: str) -> bytes:
    """A camera frame as an encoded ``foxglove.CompressedImage``.

    Args:
        jpeg: the frame's JPEG bytes, as rendered (not re-encoded).
        t_capture_ns: capture time [ns, robot clock]; outside [0, :data:`MAX_TIMESTAMP_NS`] it is clamped.
        frame_id: the camera's name (``head``, ``external``).
    """
    m = _sdk_messages()
    return bytes(m.CompressedImage(timestamp=_timestamp(m, t_capture_ns), frame_id=frame_id, data=bytes(jpeg),
                                   format="jpeg").encode())  # fmt: skip


@dataclass(frozen=True)
class CompressedImageFields:
    """The fields of a decoded ``foxglove.CompressedImage`` (``t_ns`` [ns] from its timestamp)."""

    t_ns: int
    frame_id: str
    format: str
    data: bytes


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    shift = value = 0
    while True:
        if i >= len(buf) or shift > 63:
            raise DecodeError("truncated or overlong varint in a foxglove.CompressedImage", reason="protobuf")
        b = buf[i]
        i += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return value, i


def _fields(buf: bytes) -> list[tuple[int, int, Any]]:
    """(field number, wire type, value) of a protobuf message: ints for varints, bytes for length-delimited."""
    out: list[tuple[int, int, Any]] = []
    i = 0
    while i < len(buf):
        key, i = _varint(buf, i)
        num, wire = key >> 3, key & 7
        value: Any
        if wire == 0:
            value, i = _varint(buf, i)
        elif wire == 2:
            n, i = _varint(buf, i)
            if i + n > len(buf):
                raise DecodeError(f"field {num} of a foxglove.CompressedImage runs past its end", reason="protobuf")
            value, i = bytes(buf[i:i + n]), i + n
        elif wire in (1, 5):
            i += 8 if wire == 1 else 4
            value = None
        else:
            raise DecodeError(f"unsupported protobuf wire type {wire} in a foxglove.CompressedImage", reason="protobuf")
        out.append((num, wire, value))
    if i != len(buf):
        raise DecodeError("a foxglove.CompressedImage ends inside a field", reason="protobuf")
    return out


def decode_compressed_image(data: bytes) -> CompressedImageFields:
    """Read an encoded ``foxglove.CompressedImage`` (timestamp = 1, data = 2, format = 3, frame_id = 4).

    Raises:
        shared.errors.DecodeError: the bytes are not a well-formed message.
    """
    t_ns, frame_id, fmt, payload = 0, "", "", b""
    for num, wire, value in _fields(bytes(data)):
        if num == 1 and wire == 2:
            ts = {n: v for n, w, v in _fields(value) if w == 0}  # google.protobuf.Timestamp: seconds = 1, nanos = 2
            t_ns = int(ts.get(1, 0)) * 1_000_000_000 + int(ts.get(2, 0))
        elif num == 2 and wire == 2:
            payload = value
        elif num == 3 and wire == 2:
            fmt = value.decode("utf-8", "replace")
        elif num == 4 and wire == 2:
            frame_id = value.decode("utf-8", "replace")
    return CompressedImageFields(t_ns=t_ns, frame_id=frame_id, format=fmt, data=payload)


def _xyz(v: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    """A position (3,) [m] as three Python floats (cheap: this runs for four positions every tick)."""
    seq = v.tolist() if isinstance(v, np.ndarray) else v
    if len(seq) != 3 or isinstance(seq[0], list):
        shape = np.shape(v)
        raise ValidationError(f"a hand position must have 3 coordinates [m], got shape {shape}", reason="shape")
    x, y, z = seq
    return float(x), float(y), float(z)


def encode_hand_transforms(t_ns: int, hands: Mapping[str, Sequence[float] | np.ndarray]) -> bytes:
    """The hands as an encoded ``foxglove.FrameTransforms`` (module docstring).

    Args:
        t_ns: the transforms' timestamp [ns, the recording station's clock]; outside
            [0, :data:`MAX_TIMESTAMP_NS`] it is clamped.
        hands: frame name (one of :data:`HAND_FRAMES`) -> position (3,) [m] in :data:`WORLD_FRAME`.
    """
    m = _sdk_messages()
    ts, identity = _timestamp(m, t_ns), m.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
    transforms = []
    for name in HAND_FRAMES:
        if name in hands:
            x, y, z = _xyz(hands[name])
            transforms.append(m.FrameTransform(timestamp=ts, parent_frame_id=WORLD_FRAME, child_frame_id=name,
                                               translation=m.Vector3(x=x, y=y, z=z), rotation=identity))  # fmt: skip
    return bytes(m.FrameTransforms(transforms=transforms).encode())


def hands_message(t_robot_ns: int, *, l_hand: Sequence[float] | np.ndarray, r_hand: Sequence[float] | np.ndarray,
                  l_hand_ref: Sequence[float] | np.ndarray, r_hand_ref: Sequence[float] | np.ndarray) -> dict[str, Any]:
    """The ``/hands`` plot message: each hand's measured and reference position [m] and the distance between them.

    Args:
        t_robot_ns: the tick's time [ns, robot clock].
        l_hand, r_hand: measured hand positions (3,) [m, robot frame].
        l_hand_ref, r_hand_ref: the references executed (3,) [m, robot frame].
    """
    pos = {"l_hand": _xyz(l_hand), "r_hand": _xyz(r_hand), "l_hand_ref": _xyz(l_hand_ref), "r_hand_ref": _xyz(r_hand_ref)}
    out: dict[str, Any] = {"t_robot_ns": int(t_robot_ns)}
    out.update({k: {"x": v[0], "y": v[1], "z": v[2]} for k, v in pos.items()})
    out["l_error_m"] = math.dist(pos["l_hand"], pos["l_hand_ref"])
    out["r_error_m"] = math.dist(pos["r_hand"], pos["r_hand_ref"])
    return out
