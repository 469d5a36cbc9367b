"""Record a teleoperation session to an MCAP file, and read it back (for ``teleop report``).

One file per station run. Every message is logged at the station's own clock (``log_time`` [ns]; for the
operator's recording, the operator clock). Topics:

* JSON topics (``message_encoding="json"``, one JSON schema each, :data:`SCHEMAS`): ``/session`` (what was
  run: policy, injected clock offset, the operator session's segments), ``/source_start`` (operator time of the
  stream's first sample), ``/command`` (every command sent), ``/telemetry`` (every robot telemetry message
  received, with its arrival time), ``/display`` (every display event: the frame's robot state, capture and
  display times, L), ``/clock`` (the robot's clock estimate whenever it changes), ``/announce`` (the
  announcements sent), ``/stats`` (final statistics), ``/link_stats`` (a link's running counters, robot
  station);
* ``/hands`` (JSON, :data:`shared.foxglove_messages.HANDS_JSON_SCHEMA`): each hand's measured and reference
  position by name and their distance, for Foxglove's Plot panel (``/hands.l_hand.x``, ``/hands.r_error_m``);
* ``/tf`` (``foxglove.FrameTransforms``, protobuf): the hands as frames of the robot frame ``world`` for the 3D
  panel (``l_hand``, ``r_hand``, ``l_hand_ref``, ``r_hand_ref``);
* ``/video/<camera>``: each frame as a ``foxglove.CompressedImage`` (protobuf; ``format="jpeg"``, the JPEG bytes
  exactly as received, ``timestamp`` = capture time on the robot clock, ``frame_id`` = the camera), with
  ``publish_time`` = capture time and ``sequence`` = the frame's seq. Recordings made before this format wrote
  the bare JPEG bytes (``message_encoding="jpeg"``, no schema); :func:`read_session` reads both.

Every schema travels in the file, so Foxglove opens a recording as it is (``docs/operations.md``). With a
:class:`shared.foxglove_live.FoxgloveLive` the same messages are also served live to the Foxglove app; a
recorder may then have no file (``path=None``).

Chunks are zstd-compressed and the file is flushed at least every ``flush_period_s`` (1 s), so killing the
process loses at most the last second; :func:`read_session` reads such a truncated file up to its last whole
chunk.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, Mapping, Sequence

import numpy as np

from shared.errors import ConfigError, DecodeError
from shared.foxglove_messages import (
    HAND_FRAMES,
    HANDS_JSON_SCHEMA,
    IMAGE_SCHEMA_NAME,
    ChannelSpec,
    decode_compressed_image,
    encode_compressed_image,
    encode_hand_transforms,
    hands_message,
    image_schema,
    transforms_schema,
)

if TYPE_CHECKING:
    from shared.foxglove_live import FoxgloveLive

__all__ = ["SCHEMAS", "TF_TOPIC", "SessionRecorder", "RecordedSession", "channel_spec", "read_session"]

log = logging.getLogger(__name__)

_VEC = {"type": "array", "items": {"type": "number"}}
_NS = {"type": "integer"}

#: JSON schema of every JSON topic (the file carries them, so a generic MCAP viewer can decode the messages)
SCHEMAS: Mapping[str, dict[str, Any]] = {
    "/session": {"type": "object", "properties": {"policy": {"type": "string"}, "theta_true_ns": _NS,
                                                  "segments": {"type": "array"}}},
    "/source_start": {"type": "object", "properties": {"t0_operator_ns": _NS}, "required": ["t0_operator_ns"]},
    "/command": {"type": "object", "properties": {"seq": _NS, "t_operator_ns": _NS, "values": _VEC},
                 "required": ["seq", "t_operator_ns", "values"]},
    "/telemetry": {"type": "object", "properties": {
        "seq": _NS, "t_robot_ns": _NS, "t_arrival_ns": _NS, "reference": _VEC, "l_hand": _VEC, "r_hand": _VEC,
        "com": _VEC, "reference_source": {"type": "string"}, "info": {"type": "object"}},
        "required": ["t_robot_ns", "t_arrival_ns", "reference"]},
    "/display": {"type": "object", "properties": {
        "t_display_ns": _NS, "camera": {"type": "string"}, "kind": {"enum": ["frame", "freeze"]},
        "frame_seq": _NS, "t_capture_ns": _NS, "scheduled_ns": _NS, "latency_ns": {"type": ["integer", "null"]},
        "state": {"type": "object"}}, "required": ["t_display_ns", "camera", "kind", "state"]},
    "/clock": {"type": "object", "properties": {"theta_ns": _NS, "theta_std_ns": _NS, "converged": {"type": "boolean"},
                                                "t_robot_ns": _NS}},
    "/announce": {"type": "object"},
    "/stats": {"type": "object"},
    # the robot link's counters (duplicates, rejections by reason, ...) while running, so that a recording cut
    # by a kill still has them up to its last second
    "/link_stats": {"type": "object"},
    "/hands": HANDS_JSON_SCHEMA,
}
#: the topic of the hands' frame transforms (``foxglove.FrameTransforms``)
TF_TOPIC = "/tf"


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    if isinstance(o, (set, tuple)):
        return list(o)
    return str(o)


def channel_spec(topic: str) -> ChannelSpec:
    """How ``topic`` is recorded and served: JSON with its schema, or one of Foxglove's protobuf messages.

    Raises:
        shared.errors.ConfigError: an unknown topic (the message lists the valid ones).
    """
    if topic.startswith("/video/") and len(topic) > len("/video/"):
        s = image_schema()
        return ChannelSpec(topic, "protobuf", s.name, s.encoding, s.data)
    if topic == TF_TOPIC:
        s = transforms_schema()
        return ChannelSpec(topic, "protobuf", s.name, s.encoding, s.data)
    schema = SCHEMAS.get(topic)
    if schema is None:
        raise ConfigError(f"unknown topic {topic!r}; valid: {', '.join(SCHEMAS)}, {TF_TOPIC} and /video/<camera>")
    return ChannelSpec(topic, "json", topic.strip("/"), "jsonschema", json.dumps(schema).encode())


class SessionRecorder:
    """Thread-safe MCAP writer of one station's session (module docstring). Use as a context manager.

    Args:
        path: the .mcap file (parent directories are created), or None to write no file (``live`` only).
        flush_period_s: longest time between two flushes to disk [s].
        monotonic_ns: clock pacing the flushes (default :func:`time.monotonic_ns`; injected in tests).
        chunk_size: uncompressed bytes per chunk before a chunk is closed early [bytes].
        live: a Foxglove live server that gets every message too; the recorder owns it (:meth:`close` stops it).
    """

    def __init__(self, path: str | Path | None, *, flush_period_s: float = 1.0,
                 monotonic_ns: Callable[[], int] = time.monotonic_ns, chunk_size: int = 1 << 20,
                 live: "FoxgloveLive | None" = None) -> None:  # fmt: skip
        if not 0 < flush_period_s <= 60:
            raise ConfigError(f"flush_period_s = {flush_period_s!r} must be in (0, 60] s")
        if path is None and live is None:
            raise ConfigError("a session recorder needs a file (path) or a live server (live), or both")
        self.path = None if path is None else Path(path)
        self._file: Any = None
        self._writer: Any = None
        if self.path is not None:
            try:
                self._open(self.path, chunk_size)
            except BaseException:
                if live is not None:  # the recorder owns the server, also when it cannot start
                    live.close()
                raise
        self._live = live
        self._lock = threading.Lock()
        self._specs: dict[str, ChannelSpec] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self._flush_ns = int(flush_period_s * 1e9)
        self._mono = monotonic_ns
        self._last_flush = monotonic_ns()
        self._closed = False
        self.counts: dict[str, int] = {}
        #: messages the live server could not take (the file still has them)
        self.live_errors = 0

    def _open(self, path: Path, chunk_size: int) -> None:
        from mcap.writer import CompressionType, Writer

        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(path, "wb")
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="prescient")
        self._writer.flush()  # the header is on disk at once: an early kill leaves a readable, empty file

    def __enter__(self) -> "SessionRecorder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _spec(self, topic: str) -> ChannelSpec:
        spec = self._specs.get(topic)
        if spec is None:
            spec = self._specs[topic] = channel_spec(topic)
        return spec

    def _channel(self, spec: ChannelSpec) -> int:
        cid = self._channels.get(spec.topic)
        if cid is None:
            sid = self._writer.register_schema(spec.schema_name, spec.schema_encoding, spec.schema_data)
            cid = self._channels[spec.topic] = self._writer.register_channel(spec.topic, spec.message_encoding, sid)
        return cid

    def _add(self, topic: str, log_time_ns: int, data: bytes, publish_time_ns: int | None = None,
             sequence: int | None = None) -> None:  # fmt: skip
        with self._lock:
            if self._closed:
                return
            spec = self._spec(topic)
            seq = self._seq.get(topic, 0) if sequence is None else int(sequence)
            self._seq[topic] = seq + 1
            t = max(0, int(log_time_ns))
            if self._writer is not None:
                self._writer.add_message(self._channel(spec), t, data,
                                         max(0, int(publish_time_ns if publish_time_ns is not None else t)),
                                         sequence=seq & 0xFFFFFFFF)  # fmt: skip
                now = self._mono()
                if now - self._last_flush >= self._flush_ns:
                    self._writer.flush()
                    self._last_flush = now
            self.counts[topic] = self.counts.get(topic, 0) + 1
        if self._live is not None:
            try:
                self._live.log(spec, data, t)
            except Exception as e:  # a viewer's trouble must never cost the recording: counted, logged sparingly
                self.live_errors += 1
                if self.live_errors == 1 or self.live_errors % 1000 == 0:
                    log.warning("Foxglove live %s: %r (%d messages not served so far)", topic, e, self.live_errors)

    def write(self, topic: str, log_time_ns: int, message: Mapping[str, Any]) -> None:
        """Log a JSON message on ``topic`` (one of :data:`SCHEMAS`) at ``log_time_ns`` [ns, this station's clock]."""
        self._add(topic, log_time_ns, json.dumps(message, default=_jsonable, separators=(",", ":")).encode())

    def write_jpeg(self, camera: str, log_time_ns: int, jpeg: bytes, *, t_capture_ns: int, seq: int) -> None:
        """Log a frame's JPEG bytes as received, as a ``foxglove.CompressedImage`` on ``/video/<camera>``.

        Args:
            camera: the camera's name (also the image's ``frame_id``).
            log_time_ns: when this station had it [ns, this station's clock].
            jpeg: the JPEG bytes, not re-encoded.
            t_capture_ns: capture time [ns, robot clock]: the image's timestamp and the record's publish time.
            seq: the frame's seq (the record's sequence).
        """
        data = encode_compressed_image(jpeg, t_capture_ns=t_capture_ns, frame_id=camera)
        self._add(f"/video/{camera}", log_time_ns, data, publish_time_ns=t_capture_ns, sequence=seq)

    def write_hands(self, log_time_ns: int, t_robot_ns: int, *, l_hand: Sequence[float] | np.ndarray,
                    r_hand: Sequence[float] | np.ndarray, l_hand_ref: Sequence[float] | np.ndarray,
                    r_hand_ref: Sequence[float] | np.ndarray) -> None:  # fmt: skip
        """Log the hands (measured and reference positions (3,) [m, robot frame]) on ``/tf`` and ``/hands``.

        Args:
            log_time_ns: this station's time of the sample [ns]; also the transforms' timestamp, so that the 3D
                panel finds them at the recording's own times.
            t_robot_ns: the tick's time [ns, robot clock] (in ``/hands``).
        """
        msg = hands_message(t_robot_ns, l_hand=l_hand, r_hand=r_hand, l_hand_ref=l_hand_ref, r_hand_ref=r_hand_ref)
        hands = {name: (msg[name]["x"], msg[name]["y"], msg[name]["z"]) for name in HAND_FRAMES}
        self._add(TF_TOPIC, log_time_ns, encode_hand_transforms(log_time_ns, hands))
        self._add("/hands", log_time_ns, json.dumps(msg, separators=(",", ":")).encode())

    def flush(self) -> None:
        with self._lock:
            if not self._closed and self._writer is not None:
                self._writer.flush()
                self._last_flush = self._mono()

    def close(self) -> None:
        """Write the summary, close the file and stop the live server (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                if self._writer is not None:
                    try:
                        self._writer.finish()
                    finally:
                        self._file.close()
            finally:
                if self._live is not None:
                    self._live.close()


@dataclass
class RecordedSession:
    """What :func:`read_session` found.

    Attributes:
        messages: JSON topic -> list of (log_time_ns, message), in file order.
        frames: camera -> list of (log_time_ns, t_capture_ns, seq, jpeg bytes).
        complete: the file ended with its summary (False: it was cut, e.g. the process was killed).
        frame_index: camera -> list of (log_time_ns, t_capture_ns, seq, JPEG size [bytes]) of every frame,
            filled also with ``with_frames=False`` (counting frames without holding their bytes).
    """

    messages: dict[str, list[tuple[int, dict[str, Any]]]] = field(default_factory=dict)
    frames: dict[str, list[tuple[int, int, int, bytes]]] = field(default_factory=dict)
    complete: bool = False
    frame_index: dict[str, list[tuple[int, int, int, int]]] = field(default_factory=dict)

    def topic(self, name: str) -> list[dict[str, Any]]:
        """The messages of one JSON topic (empty when none)."""
        return [m for _, m in self.messages.get(name, [])]

    def first(self, name: str) -> dict[str, Any] | None:
        xs = self.messages.get(name)
        return xs[0][1] if xs else None


def _records(path: Path) -> Iterator[Any]:
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as f:
        reader = StreamReader(f, skip_magic=False)
        it = iter(reader.records)
        while True:
            try:
                yield next(it)
            except StopIteration:
                return
            except Exception as e:  # a cut file ends inside a record: keep what was whole
                log.info("%s ends early (%s): read up to the last whole record", path, e)
                return


def _frame_bytes(path: Path, topic: str, encoding: str, schema_name: str | None, data: bytes) -> bytes | None:
    """The JPEG bytes of a ``/video/<camera>`` record of either format, or None when it is not a frame."""
    if encoding == "jpeg":  # recordings before the Foxglove schemas: the bare JPEG bytes
        return bytes(data)
    if encoding == "protobuf" and schema_name == IMAGE_SCHEMA_NAME:
        try:
            return decode_compressed_image(data).data
        except DecodeError as e:
            log.warning("%s: a malformed frame on %s is skipped (%s)", path, topic, e)
    return None


def read_session(path: str | Path, *, with_frames: bool = True) -> RecordedSession:
    """Read a recording of either format (module docstring), also one cut by a kill: up to its last whole chunk.

    Raises:
        shared.errors.DecodeError: the file is not an MCAP recording.
    """
    from mcap.records import Channel, DataEnd, Footer, Message, Schema

    p = Path(path)
    try:
        head = p.read_bytes()[:8]
    except OSError as e:
        raise DecodeError(f"cannot read recording {p}: {e}", reason="io") from e
    if not head.startswith(b"\x89MCAP"):
        raise DecodeError(f"{p} is not an MCAP file (bad magic {head!r})", reason="magic")
    out = RecordedSession()
    channels: dict[int, Channel] = {}
    schema_names: dict[int, str] = {}
    for rec in _records(p):
        if isinstance(rec, Schema):
            schema_names[rec.id] = rec.name
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message):
            ch = channels.get(rec.channel_id)
            if ch is None:
                continue
            if ch.message_encoding == "json":
                out.messages.setdefault(ch.topic, []).append((rec.log_time, json.loads(rec.data)))
            elif ch.topic.startswith("/video/"):
                jpeg = _frame_bytes(p, ch.topic, ch.message_encoding, schema_names.get(ch.schema_id), rec.data)
                if jpeg is None:
                    continue
                camera = ch.topic[len("/video/"):]
                out.frame_index.setdefault(camera, []).append((rec.log_time, rec.publish_time, rec.sequence, len(jpeg)))
                if with_frames:
                    out.frames.setdefault(camera, []).append((rec.log_time, rec.publish_time, rec.sequence, jpeg))
        elif isinstance(rec, (DataEnd, Footer)):
            out.complete = True
    return out
