"""Sessions in Foxglove's schemas: the camera frames are ``foxglove.CompressedImage`` (read back with the ``mcap``
reader and decoded with protobuf from the schema the file carries, then to pixels with cv2), the hands are
``foxglove.FrameTransforms`` and named plot series, recordings of the old format (bare JPEG channels) read the
same, and the live server hands a camera frame to a WebSocket client on loopback."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.errors import ConfigError, DecodeError, TransportError
from shared.foxglove_live import FoxgloveLive, FoxgloveLiveConfig
from shared.foxglove_messages import MAX_TIMESTAMP_NS, decode_compressed_image, encode_compressed_image, hands_message
from shared.session_recorder import SessionRecorder, read_session


def _protobuf_class(schema_name: str, schema_data: bytes):
    """The message class protobuf builds from a FileDescriptorSet: what Foxglove itself does with the schema."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(schema_data).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


def _jpeg(h: int = 48, w: int = 64, seed: int = 0) -> tuple[np.ndarray, bytes]:
    """A smooth colour image and its JPEG bytes (cv2's encoder)."""
    y, x = np.mgrid[0:h, 0:w]
    img = np.stack([x * 255 // w, y * 255 // h, np.full_like(x, 40 + 50 * seed)], axis=-1).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    return img, buf.tobytes()


@settings(max_examples=60, deadline=None)
@given(data=st.binary(max_size=3000), t_ns=st.integers(0, MAX_TIMESTAMP_NS), frame_id=st.text(max_size=20))
def test_our_decoder_reads_what_the_sdk_encodes_as_protobuf_does(data: bytes, t_ns: int, frame_id: str) -> None:
    from foxglove.messages import CompressedImage

    enc = encode_compressed_image(data, t_capture_ns=t_ns, frame_id=frame_id)
    got = decode_compressed_image(enc)
    assert (got.data, got.t_ns, got.frame_id, got.format) == (data, t_ns, frame_id, "jpeg")
    ref = _protobuf_class("foxglove.CompressedImage", bytes(CompressedImage.get_schema().data)).FromString(enc)
    assert (ref.data, ref.timestamp.seconds * 10**9 + ref.timestamp.nanos, ref.frame_id) == (data, t_ns, frame_id)


def test_a_cut_or_corrupt_frame_is_a_decode_error_never_a_crash() -> None:
    enc = encode_compressed_image(_jpeg()[1], t_capture_ns=123, frame_id="head")
    outcomes = set()
    for n in range(len(enc)):
        try:
            decode_compressed_image(enc[:n])
            outcomes.add("decoded")  # a cut between fields is a shorter valid message
        except DecodeError:
            outcomes.add("error")
    assert outcomes == {"decoded", "error"}
    with pytest.raises(DecodeError, match="wire type"):
        decode_compressed_image(b"\x0f\x00")


def test_recording_carries_foxglove_schemas_and_real_jpegs(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    path = tmp_path / "s.mcap"
    img, jpeg = _jpeg()
    l_hand, r_hand, l_ref, r_ref = [0.2, 0.1, 0.8], [0.2, -0.1, 0.8], [0.25, 0.1, 0.8], [0.2, -0.1, 0.9]
    with SessionRecorder(path) as rec:
        for k in range(3):
            rec.write_jpeg("head", 1_000 + k, jpeg, t_capture_ns=5_000_000_000 + k, seq=10 + k)
        rec.write_hands(2_000, 1_500, l_hand=l_hand, r_hand=r_hand, l_hand_ref=l_ref, r_hand_ref=r_ref)
    with open(path, "rb") as f:
        reader = make_reader(f)
        got = {}
        for schema, channel, message in reader.iter_messages():
            got.setdefault(channel.topic, []).append((schema, channel, message))
    schema, channel, message = got["/video/head"][0]
    assert (schema.name, schema.encoding, channel.message_encoding) == ("foxglove.CompressedImage", "protobuf", "protobuf")
    assert [(m.publish_time, m.sequence) for _, _, m in got["/video/head"]] == [(5_000_000_000 + k, 10 + k) for k in range(3)]
    frame = _protobuf_class(schema.name, schema.data).FromString(message.data)
    assert (frame.format, frame.frame_id, frame.timestamp.seconds, frame.timestamp.nanos) == ("jpeg", "head", 5, 0)
    pixels = cv2.imdecode(np.frombuffer(frame.data, np.uint8), cv2.IMREAD_COLOR)
    assert pixels is not None and pixels.shape == img.shape
    assert np.abs(pixels.astype(int) - img).mean() < 3.0  # the same picture, through a JPEG round trip
    # the hands: frames of "world" for the 3D panel, named series for the Plot panel
    schema, _, message = got["/tf"][0]
    tf = _protobuf_class(schema.name, schema.data).FromString(message.data)
    by_child = {t.child_frame_id: t for t in tf.transforms}
    assert set(by_child) == {"l_hand", "r_hand", "l_hand_ref", "r_hand_ref"}
    assert {t.parent_frame_id for t in tf.transforms} == {"world"}
    t = by_child["r_hand_ref"].translation
    assert (t.x, t.y, t.z) == pytest.approx(r_ref)
    assert by_child["l_hand"].rotation.w == 1.0
    schema, channel, message = got["/hands"][0]
    assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
    hands = json.loads(message.data)
    assert hands["l_hand_ref"] == {"x": 0.25, "y": 0.1, "z": 0.8}
    assert hands["l_error_m"] == pytest.approx(0.05) and hands["r_error_m"] == pytest.approx(0.1)
    assert hands["t_robot_ns"] == 1_500
    # and the project's reader gives the JPEG bytes back unchanged
    s = read_session(path)
    assert s.frames["head"][0] == (1_000, 5_000_000_000, 10, jpeg)
    assert s.topic("/hands") == [hands]


def _write_old_format(path: Path, jpegs: list[bytes]) -> None:
    """A recording as the writer made it before the Foxglove schemas: bare JPEG channels without a schema."""
    from mcap.writer import CompressionType, Writer

    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="prescient")
        sid = w.register_schema("session", "jsonschema", b'{"type": "object"}')
        meta = w.register_channel("/session", "json", sid)
        w.add_message(meta, 0, b'{"policy":"delayed"}', 0, sequence=0)
        cid = w.register_channel("/video/head", "jpeg", 0)
        for k, jpeg in enumerate(jpegs):
            w.add_message(cid, 1_000 + k, jpeg, 5_000 + k, sequence=k)
        w.finish()


def test_old_and_new_recordings_read_the_same(tmp_path: Path) -> None:
    jpegs = [_jpeg(seed=k)[1] for k in range(4)]
    _write_old_format(tmp_path / "old.mcap", jpegs)
    with SessionRecorder(tmp_path / "new.mcap") as rec:
        rec.write("/session", 0, {"policy": "delayed"})
        for k, jpeg in enumerate(jpegs):
            rec.write_jpeg("head", 1_000 + k, jpeg, t_capture_ns=5_000 + k, seq=k)
    old, new = read_session(tmp_path / "old.mcap"), read_session(tmp_path / "new.mcap")
    assert old.complete and new.complete
    assert old.frames == new.frames and old.frame_index == new.frame_index
    assert [f[3] for f in new.frames["head"]] == jpegs
    assert old.first("/session") == new.first("/session") == {"policy": "delayed"}


def test_live_config_refuses_what_is_not_loopback_and_a_busy_port() -> None:
    with pytest.raises(ConfigError, match="not loopback"):
        FoxgloveLiveConfig(host="0.0.0.0")
    with pytest.raises(ConfigError, match="0..65535"):
        FoxgloveLiveConfig(port=70000)
    with FoxgloveLive(FoxgloveLiveConfig(port=0)) as first:
        with pytest.raises(TransportError, match="--foxglove-port"):
            FoxgloveLive(FoxgloveLiveConfig(port=first.port))


def test_live_server_sends_a_camera_frame_to_a_websocket_client(foxglove_first_message) -> None:
    img, jpeg = _jpeg()
    live = FoxgloveLive(FoxgloveLiveConfig(port=0))
    with SessionRecorder(None, live=live) as rec:
        rec.write_jpeg("head", 1, jpeg, t_capture_ns=1, seq=0)  # advertises the channel
        stop = threading.Event()

        def stream() -> None:  # frames keep coming, as from a station, until the client has one
            k = 1
            while not stop.wait(0.02):
                rec.write_jpeg("head", 2_000_000_000 + k, jpeg, t_capture_ns=1_000 + k, seq=k)
                k += 1

        t = threading.Thread(target=stream, daemon=True)
        t.start()
        try:
            channel, log_time_ns, payload = foxglove_first_message(live.url, "/video/head")
        finally:
            stop.set()
            t.join()
    assert channel["schemaName"] == "foxglove.CompressedImage" and channel["encoding"] == "protobuf"
    assert log_time_ns > 2_000_000_000
    frame = decode_compressed_image(payload)
    assert frame.format == "jpeg" and frame.data == jpeg and frame.t_ns == log_time_ns - 2_000_000_000 + 1_000
    pixels = cv2.imdecode(np.frombuffer(frame.data, np.uint8), cv2.IMREAD_COLOR)
    assert pixels is not None and pixels.shape == img.shape


def test_hands_message_names_each_coordinate_and_the_errors() -> None:
    m = hands_message(7, l_hand=np.zeros(3), r_hand=[1.0, 2.0, 2.0], l_hand_ref=[0.0, 3.0, 4.0], r_hand_ref=[1.0, 2.0, 2.0])
    assert m["l_error_m"] == pytest.approx(5.0) and m["r_error_m"] == 0.0
    assert m["r_hand"] == {"x": 1.0, "y": 2.0, "z": 2.0} and m["t_robot_ns"] == 7
    with pytest.raises(ValueError, match="3 coordinates"):
        hands_message(0, l_hand=[0.0, 0.0], r_hand=np.zeros(3), l_hand_ref=np.zeros(3), r_hand_ref=np.zeros(3))
