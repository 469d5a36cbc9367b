"""A robot station killed with SIGKILL mid-session leaves a readable recording: everything up to about the last
second is there (commands received, every tick with joints and mode, camera JPEGs), and the standard MCAP
reader opens it."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import numpy as np
import pytest

from lab.process_group import ProcessGroup
from shared.transport import free_tcp_port


@pytest.mark.slow
def test_kill_9_mid_session_loses_at_most_the_last_second(tmp_path: Path) -> None:
    from mcap.stream_reader import StreamReader

    from shared.session_recorder import read_session

    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    rec = tmp_path / "robot.mcap"
    with ProcessGroup(tmp_path / "logs") as group:
        robot = group.start("robot", "robot_station", ["--listen", ep, "--record-session", str(rec), "--camera-mode",
                                                       "thread", "--head-size", "160x120", "--external-size", "160x120",
                                                       "--fps", "10"])  # fmt: skip
        robot.wait_for_line("running: scene", timeout_s=90.0)
        op = group.start("operator", "operator_station", ["--connect", ep])
        op.wait_for_line("operator: running", timeout_s=90.0)
        time.sleep(6.0)
        t_kill_ns = time.monotonic_ns()  # the robot's clock is this machine's monotonic clock (no offset)
        robot.popen.send_signal(signal.SIGKILL)
        robot.popen.wait(timeout=10)
        assert robot.popen.returncode == -signal.SIGKILL
    s = read_session(rec)
    assert not s.complete  # cut: no summary
    meta = s.first("/session")
    assert meta is not None and meta["station"] == "robot" and meta["policy"] == "delayed"
    ticks = s.messages["/telemetry"]
    t_last = ticks[-1][0]
    assert t_kill_ns - t_last <= 1.2e9, (t_kill_ns - t_last) * 1e-9  # at most about the last second lost
    t = np.array([m["t_robot_ns"] for _, m in ticks])
    assert np.all(np.diff(t) > 0) and np.median(np.diff(t)) == pytest.approx(1e7, rel=0.05)  # every 10 ms tick
    assert len(ticks[-1][1]["q"]) == 32 and "mode" in ticks[-1][1]["info"]
    modes = {m["info"]["mode"] for _, m in ticks}
    assert "running" in modes
    cmds = s.topic("/command")
    assert len(cmds) > 300 and all(c["t_arrival_ns"] >= 0 for c in cmds)
    assert s.frames.get("head") and s.frames["head"][0][3][:2] == b"\xff\xd8"  # JPEG bytes as they were sent
    # the standard MCAP stream reader reads the cut file up to its last whole record
    n = 0
    with open(rec, "rb") as f:
        try:
            for _ in StreamReader(f).records:
                n += 1
        except Exception:
            pass
    assert n > len(ticks)
