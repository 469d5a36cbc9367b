"""The robot station as a person opens it in Foxglove: ``teleop robot --record-session FILE --foxglove-live`` serves
its rendered camera frames to a WebSocket client on loopback while recording; stopped with SIGTERM, its
recording is whole (summary written, nothing lost), and so is an operator's (``--record-session --foxglove-live``,
its hands' plot series received live, stopped with SIGINT); the robot's camera channels carry ``foxglove.CompressedImage``
(read back with the ``mcap`` reader, decoded with protobuf from the file's own schema and to pixels with cv2),
and ``teleop report`` reads it."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from lab.process_group import ProcessGroup
from shared.transport import free_tcp_port


def _protobuf_class(schema):
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


@pytest.mark.slow
def test_live_and_recorded_session_in_foxglove_schemas(tmp_path: Path, foxglove_first_message) -> None:
    from mcap.reader import make_reader

    from lab.report import main as report_main
    from shared.foxglove_messages import decode_compressed_image
    from shared.session_recorder import read_session

    ep, port, op_port = f"tcp/127.0.0.1:{free_tcp_port()}", free_tcp_port(), free_tcp_port()
    rec, op_rec = tmp_path / "robot.mcap", tmp_path / "operator.mcap"
    with ProcessGroup(tmp_path / "logs") as group:
        robot = group.start("robot", "robot_station", [
            "--listen", ep, "--record-session", str(rec), "--foxglove-live", "--foxglove-port", str(port),
            "--camera-mode", "thread", "--head-size", "160x120", "--external-size", "160x120", "--fps", "10"])  # fmt: skip
        robot.wait_for_line("running: scene", timeout_s=90.0)
        assert f"ws://127.0.0.1:{port}" in robot.tail(400)
        channel, log_time_ns, payload = foxglove_first_message(f"ws://127.0.0.1:{port}", "/video/head", timeout_s=30.0)
        live = decode_compressed_image(payload)
        op = group.start("operator", "operator_station", ["--connect", ep, "--record-session", str(op_rec),
                                                          "--foxglove-live", "--foxglove-port", str(op_port)])  # fmt: skip
        op.wait_for_line("operator: running", timeout_s=60.0)
        assert f"operator: Foxglove live session at ws://127.0.0.1:{op_port}" in op.tail(400)
        _, _, hands_payload = foxglove_first_message(f"ws://127.0.0.1:{op_port}", "/hands", timeout_s=30.0)
        op.popen.send_signal(signal.SIGINT)
        assert op.popen.wait(timeout=30) == 0, op.tail()
        t_stop_ns = time.monotonic_ns()  # the robot's clock is this machine's monotonic clock (no offset)
        robot.popen.send_signal(signal.SIGTERM)
        assert robot.popen.wait(timeout=30) == 0, robot.tail()
    # the operator's live plot series and its recording, whole after SIGINT
    hands = json.loads(hands_payload)
    assert set(hands) >= {"l_hand", "r_hand", "l_hand_ref", "r_hand_ref", "l_error_m", "r_error_m"}
    o = read_session(op_rec)
    assert o.complete and o.topic("/stats") and o.topic("/hands") and o.frame_index.get("head")
    assert len(o.topic("/hands")) == len(o.topic("/telemetry"))  # one per telemetry message received
    # live: a real rendered frame, stamped with its capture time
    assert channel["schemaName"] == "foxglove.CompressedImage"
    assert live.format == "jpeg" and live.frame_id == "head" and 0 < live.t_ns <= log_time_ns
    img = cv2.imdecode(np.frombuffer(live.data, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and img.shape == (120, 160, 3) and img.std() > 1.0  # a picture, not a blank
    # recorded: whole after SIGTERM, up to the stop
    s = read_session(rec)
    assert s.complete and s.topic("/stats"), "SIGTERM must leave the summary and the final statistics"
    assert s.topic("/stats")[-1]["recording_dropped"] == 0
    ticks = s.messages["/telemetry"]
    assert t_stop_ns - ticks[-1][0] < 0.5e9
    assert s.frame_index["head"] and s.frame_index["external"]
    with open(rec, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        video = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values() if c.topic.startswith("/video/")}
        assert {t: (sc.name, sc.encoding) for t, sc in video.items()} == {
            "/video/head": ("foxglove.CompressedImage", "protobuf"),
            "/video/external": ("foxglove.CompressedImage", "protobuf")}  # fmt: skip
        n, tf = 0, None
        for schema, ch, m in reader.iter_messages(topics=["/video/external", "/tf"]):
            msg = _protobuf_class(schema).FromString(m.data)
            if ch.topic == "/tf":
                tf = msg
                continue
            n += 1
            assert msg.format == "jpeg" and msg.timestamp.seconds * 10**9 + msg.timestamp.nanos == m.publish_time
            frame = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
            assert frame is not None and frame.shape == (120, 160, 3)
    assert n == len(s.frame_index["external"])
    assert tf is not None and {t.child_frame_id for t in tf.transforms} == {"l_hand", "r_hand", "l_hand_ref", "r_hand_ref"}
    hand = next(t.translation for t in tf.transforms if t.child_frame_id == "l_hand")
    assert 0.0 < hand.z < 1.4  # the iCub's left hand, in metres above the floor
    # teleop report reads it
    assert report_main([str(rec)]) == 0
    rep = json.loads((tmp_path / "robot_report" / "report.json").read_text())
    (run,) = rep["runs"].values()
    assert run["robot"]["frames"]["head"]["captured"] == len(s.frame_index["head"])
