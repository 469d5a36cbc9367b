"""The real robot station process on loopback Zenoh: frames and telemetry reach a subscriber in another process,
commands are executed, invalid ones rejected and counted.

The station runs as ``python -m robot_station`` (what ``teleop robot`` runs) for 2 s of control loop, listening
on tcp/127.0.0.1 with a free port, multicast scouting and shared memory off (the TransportConfig defaults). This
test process is the other side: it connects, subscribes to video and telemetry and publishes commands.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("placo")
pytest.importorskip("mujoco")
zenoh = pytest.importorskip("zenoh")
cv2 = pytest.importorskip("cv2")

from shared.keys import Keys  # noqa: E402
from shared.messages import Announcement, Command, Telemetry, VideoFrame, decode, new_run_id  # noqa: E402
from shared.transport import TransportConfig, free_tcp_port, open_session  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_station_process_publishes_frames_and_telemetry_and_counts_rejected_commands(tmp_path):
    port = free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    stats_path = tmp_path / "stats.json"
    keys = Keys("ci_robot")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "robot_station", "--robot-id", keys.robot_id, "--duration-s", "4.0",
         "--listen", endpoint, "--stats-json", str(stats_path), "--scene", "bottle_table"],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    frames: dict[str, list[VideoFrame]] = {"head": [], "external": []}
    telemetry: list[Telemetry] = []
    lock = threading.Lock()

    def on_video(sample) -> None:
        msg = decode(sample.payload.to_bytes())
        with lock:
            frames[msg.camera].append(msg)

    def on_telemetry(sample) -> None:
        msg = decode(sample.payload.to_bytes())
        with lock:
            telemetry.append(msg)

    try:
        with open_session(TransportConfig(connect=(endpoint,))) as session:
            announced: list[str] = []
            subs = [session.declare_subscriber(keys.video_all, on_video),
                    session.declare_subscriber(keys.telemetry, on_telemetry),
                    session.declare_subscriber(keys.announce_robot,
                                               lambda smp: announced.append(decode(smp.payload.to_bytes()).run_id))]  # fmt: skip
            pub = session.declare_publisher(keys.command)
            # wait for the station's first telemetry (it has started its loop), at most 90 s on a busy machine
            t_end = time.monotonic() + 90.0
            while time.monotonic() < t_end and proc.poll() is None:
                with lock:
                    if telemetry:
                        break
                time.sleep(0.05)
            assert telemetry, "no telemetry from the station"
            rest = telemetry[-1].reference
            seq = 0
            absurd = rest.copy()
            absurd[3] = 5.0  # l_hand_x 5 m ahead
            # the robot executes commands of the announced operator run only (announced to this robot process)
            run_id = new_run_id()
            robot_run = ""
            t_end = time.monotonic() + 10.0
            while not robot_run and time.monotonic() < t_end:
                with lock:
                    robot_run = announced[-1] if announced else ""
                time.sleep(0.05)
            session.put(keys.announce_operator, Announcement(station="operator", seq=0, t_ns=time.monotonic_ns(),
                                                             run_id=run_id, robot_run_id=robot_run).encode())  # fmt: skip
            time.sleep(0.5)
            pub.put(Command(seq=10_000, t_operator_ns=time.monotonic_ns(), values=absurd, run_id=run_id).encode())
            pub.put(b"not a command")
            while proc.poll() is None and seq < 300:
                v = rest.copy()
                v[6] += 0.03 * np.sin(seq / 20)  # r_hand_x moves gently
                pub.put(Command(seq=seq, t_operator_ns=time.monotonic_ns(), values=v, run_id=run_id).encode())
                seq += 1
                time.sleep(0.01)
            out, _ = proc.communicate(timeout=60)
            time.sleep(0.2)
            for s in subs:
                s.undeclare()
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=20)
    assert proc.returncode == 0, out
    stats = json.loads(stats_path.read_text())

    # frames arrived from both cameras, decodable, the announced size, captured in order
    for cam, fs in frames.items():
        assert len(fs) >= 10, (cam, len(fs), out)  # about 90 in 4 s on an idle machine (the render process starts beside the running loop)
        img = cv2.imdecode(np.frombuffer(fs[-1].jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert img.shape == (fs[-1].height, fs[-1].width, 3) == (240, 320, 3)
        t = [f.t_capture_ns for f in fs]
        assert all(b > a for a, b in zip(t, t[1:]))
        assert np.all(np.isfinite(fs[-1].state.r_hand))
    assert len(telemetry) >= 100
    assert telemetry[-1].joint_positions.shape == (32,)
    # commands were executed (source "delayed" in telemetry), the bad ones counted by reason
    assert any(m.reference_source in ("delayed", "resume") for m in telemetry)
    assert stats["link"]["commands_received"] >= 50
    rejected = stats["link"]["commands_rejected"]
    assert rejected.get("range", 0) == 1 and sum(rejected.values()) == 2, rejected
    assert stats["ticks"] >= 390 and stats["late_tick_fraction"] < 0.25  # (a loaded CI machine is late more often)
