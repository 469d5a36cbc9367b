"""``teleop operator`` run by hand as in deploy/README.md gets the video path and the recording with one set of
options: the real robot station (cameras on) and ``python -m operator_station`` with --record, --record-session
and the web live view. Checks the L it chose reached the robot, the live page serves the view, the MP4 holds
the view, and the MCAP holds the display events with the robot state of the frame on screen."""

from __future__ import annotations

import json
import time
import urllib.request
from pathlib import Path

import pytest

pytest.importorskip("placo")
pytest.importorskip("mujoco")


@pytest.mark.slow
def _first_view(url: str, *, timeout_s: float) -> bytes:
    """The first JPEG view the console's WebSocket sends (b"" if none came within ``timeout_s`` [s])."""
    from urllib.parse import urlsplit

    from websockets.sync.client import connect
    from websockets.typing import Origin

    u = urlsplit(url)
    deadline = time.monotonic() + timeout_s
    with connect(f"ws://{u.netloc}/ws?{u.query}", origin=Origin(f"http://{u.netloc}"), open_timeout=10) as ws:
        while time.monotonic() < deadline:
            try:
                msg = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
            except TimeoutError:
                break
            if isinstance(msg, bytes) and msg[:2] == b"\xff\xd8":
                return msg
    return b""


def test_teleop_operator_runs_the_video_pipeline_and_the_recorder(tmp_path: Path, spawn, loopback_endpoint, wait_line) -> None:  # type: ignore[no-untyped-def]
    ep = loopback_endpoint()
    robot = spawn("robot", "robot_station", ["--listen", ep, "--robot-id", "vtest", "--duration-s", "40",
                                             "--scene", "PickBoxMid", "--stats-json", str(tmp_path / "robot.json")])
    wait_line(robot, "running: scene", 60)
    mp4, mcap = tmp_path / "view.mp4", tmp_path / "session.mcap"
    op = spawn("operator", "operator_station", ["--connect", ep, "--robot-id", "vtest", "--task", "PickBoxMid",
                                                "--motions", "1", "--duration-s", "12", "--live-view", "web",
                                                "--record", str(mp4), "--record-session", str(mcap),
                                                "--latency-measure-s", "1", "--meta", '{"run": "by hand"}',
                                                "--stats-json", str(tmp_path / "op.json")])
    wait_line(op, "operator: live view at", 30)
    url = next(ln.split(" at ", 1)[1].strip() for ln in op.tail(50).splitlines() if "live view at" in ln)
    assert url.startswith("http://127.0.0.1:") and "token=" in url
    assert b"Prescient operator console" in urllib.request.urlopen(url, timeout=5).read()  # the live page is the console
    page = _first_view(url, timeout_s=20.0)  # the view appears once L is chosen and frames are displayed
    assert page[:2] == b"\xff\xd8", "the live page never served a view"
    deadline = time.monotonic() + 40
    while op.popen.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert op.popen.poll() == 0, op.tail()
    robot.stop()

    st = json.loads((tmp_path / "op.json").read_text())
    v = st["video"]
    assert v["playout_latency_ms"] is not None and v["playout_latency_ms"] > 0
    link = json.loads((tmp_path / "robot.json").read_text())["link"]
    assert link["playout_latency_ns"] == round(v["playout_latency_ms"] * 1e6)  # the L chosen reached the robot
    assert v["recording"] is not None and v["recording"]["frames_written"] > 30 and mp4.stat().st_size > 10_000
    rec = st["recorded"]
    for topic in ("/session", "/source_start", "/command", "/telemetry", "/display", "/announce", "/stats"):
        assert rec.get(topic, 0) >= 1, (topic, rec)
    assert rec["/command"] == st["commands_sent"]
    assert mcap.stat().st_size > 10_000
    from shared.session_recorder import read_session

    s = read_session(mcap)
    assert s.complete and s.first("/session")["run"] == "by hand"
    shown = [m for m in s.topic("/display") if m["kind"] == "frame" and m["latency_ns"] is not None]
    assert shown, s.topic("/display")[:3]
    # each display event carries the robot state of the frame shown, and a frame recorded as received
    seqs = {seq for _, _, seq, _ in s.frames.get("head", [])}
    assert all(len(m["state"]["r_hand"]) == 3 for m in shown)
    assert {m["frame_seq"] for m in shown if m["camera"] == "head"} <= seqs
