"""Session recorder: what is written is read back unchanged; a killed writer loses at most the last second."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from shared.errors import ConfigError, DecodeError
from shared.session_recorder import SCHEMAS, SessionRecorder, read_session


def test_round_trip_of_json_topics_and_jpeg_bytes(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    rng = np.random.default_rng(0)
    values = rng.normal(size=(50, 20))
    jpeg = bytes(rng.integers(0, 256, 4000, dtype=np.uint8))
    with SessionRecorder(path) as rec:
        rec.write("/session", 1, {"policy": "prescient", "theta_true_ns": 3_200_000_000, "segments": []})
        for i, v in enumerate(values):
            rec.write("/command", 10_000_000 * i, {"seq": i, "t_operator_ns": 10_000_000 * i, "values": v})
        rec.write_jpeg("head", 123, jpeg, t_capture_ns=99, seq=7)
    s = read_session(path)
    assert s.complete
    cmds = s.topic("/command")
    assert [c["seq"] for c in cmds] == list(range(50))
    np.testing.assert_array_equal(np.array([c["values"] for c in cmds]), values)  # JSON floats round-trip exactly
    assert s.first("/session")["theta_true_ns"] == 3_200_000_000
    assert s.frames["head"] == [(123, 99, 7, jpeg)]
    # the file is real MCAP: chunks are zstd, channels carry their JSON schema
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        schemas = {sc.name: json.loads(sc.data) for sc in summary.schemas.values() if sc.encoding == "jsonschema"}
        assert schemas["command"] == SCHEMAS["/command"]
        video = [c for c in summary.channels.values() if c.topic == "/video/head"]
        assert len(video) == 1 and video[0].message_encoding == "protobuf"
        assert summary.schemas[video[0].schema_id].name == "foxglove.CompressedImage"


def test_unknown_topic_and_non_mcap_file_are_refused(tmp_path: Path) -> None:
    with SessionRecorder(tmp_path / "a.mcap") as rec:
        with pytest.raises(ConfigError, match="unknown topic"):
            rec.write("/nope", 0, {})
    bad = tmp_path / "b.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(DecodeError):
        read_session(bad)


def test_flushes_on_the_injected_clock(tmp_path: Path) -> None:
    """Before the flush period passes nothing needs to be on disk; once it has, every message so far is."""
    now = [0]
    path = tmp_path / "f.mcap"
    rec = SessionRecorder(path, flush_period_s=1.0, monotonic_ns=lambda: now[0])
    for i in range(10):
        rec.write("/command", i, {"seq": i, "t_operator_ns": i, "values": [0.0]})
    assert len(read_session(path).topic("/command")) == 0  # one open chunk, still in memory
    now[0] = 1_000_000_000
    rec.write("/command", 10, {"seq": 10, "t_operator_ns": 10, "values": [0.0]})
    cut = read_session(path)  # read while the writer is still open: as after a kill
    assert not cut.complete
    assert [c["seq"] for c in cut.topic("/command")] == list(range(11))
    rec.close()


WRITER = textwrap.dedent(
    """
    import sys, time
    from shared.session_recorder import SessionRecorder
    rec = SessionRecorder(sys.argv[1], flush_period_s=1.0)
    i = 0
    print("writing", flush=True)
    while True:
        rec.write("/command", time.monotonic_ns(), {"seq": i, "t_operator_ns": time.monotonic_ns(), "values": [1.0] * 20})
        i += 1
        time.sleep(0.01)
    """
)


def test_sigkill_loses_at_most_the_last_second(tmp_path: Path) -> None:
    path = tmp_path / "k.mcap"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == b"writing"
        time.sleep(2.6)
        t_kill = time.monotonic_ns()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
    s = read_session(path)
    assert not s.complete
    cmds = s.topic("/command")
    assert len(cmds) > 100
    assert [c["seq"] for c in cmds] == list(range(len(cmds)))
    lost_s = (t_kill - cmds[-1]["t_operator_ns"]) * 1e-9
    assert lost_s <= 1.1, f"the last {lost_s:.2f} s were lost"
