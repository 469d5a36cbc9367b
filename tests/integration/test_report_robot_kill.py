"""``teleop report`` from a session whose robot station was killed with SIGKILL mid-session: both stations
record (real processes, real Zenoh on loopback, the operator's clock 3.2 s off the robot's), the robot's cut
recording reads back, and the report says what the robot measured, what it cannot know (its final statistics
were never written) and agrees with the operator's recording of the same session."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from lab.process_group import ProcessGroup
from shared.transport import free_tcp_port

THETA_TRUE_S = 3.2


@pytest.mark.slow
def test_report_regenerates_from_a_robot_recording_cut_by_kill_9(tmp_path: Path) -> None:
    from lab.report import main
    from lab.report_robot import load_robot_run
    from shared.session_recorder import read_session

    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    run = tmp_path / "session"
    meta = json.dumps({"run": "killed", "theta_true_ns": int(THETA_TRUE_S * 1e9)})
    with ProcessGroup(tmp_path / "logs") as group:
        robot = group.start("robot", "robot_station", ["--listen", ep, "--record-session", str(run / "robot.mcap"),
                                                       "--camera-mode", "thread", "--head-size", "160x120",
                                                       "--external-size", "160x120", "--fps", "10", "--meta", meta])  # fmt: skip
        robot.wait_for_line("running: scene", timeout_s=90.0)
        op = group.start("operator", "operator_station", ["--connect", ep, "--record-session", str(run / "operator.mcap"),
                                                          "--clock-offset-s", str(THETA_TRUE_S), "--meta", meta,
                                                          "--live-view", "none"])  # fmt: skip
        op.wait_for_line("operator: running", timeout_s=90.0)
        time.sleep(8.0)
        t_kill_ns = time.monotonic_ns()  # the robot's clock is this machine's monotonic clock (no offset)
        robot.popen.send_signal(signal.SIGKILL)
        robot.popen.wait(timeout=10)
        assert robot.popen.returncode == -signal.SIGKILL
        time.sleep(1.5)  # the operator goes on sending into the void for a moment
        op.stop(grace_s=15.0)
    rec = read_session(run / "robot.mcap", with_frames=False)
    assert not rec.complete and not rec.topic("/stats")  # cut by the kill: no summary, no final statistics
    robot_data = load_robot_run("killed", rec)
    assert t_kill_ns - int(robot_data.t_robot_ns[-1]) <= 1.2e9  # at most about the last second lost

    assert main([str(run)]) == 0
    rep = json.loads((run / "report.json").read_text())
    (name,) = rep["runs"]
    rb = rep["runs"][name]["robot"]
    assert rb["recording_complete"] is False and rb["policy"] == "delayed"
    # what a killed robot cannot tell, said with the reason (or told from its running counters, when the
    # station records them)
    nc = rep["not_computed"]
    assert "compensation_error_cm" in nc
    if rec.topic("/link_stats"):
        assert rb["commands"]["duplicates"] == 0 and rb["commands"]["counters_from"].startswith("running counters")
    else:
        assert "killed" in nc[f"runs.{name}.robot.commands.duplicates"] and rb["commands"]["duplicates"] is None
        assert rb["commands"]["rejected"] is None
    # loopback without the emulator: the forward delay is small; the robot's clock estimate is close to theta_true
    fd = rb["forward_delay_ms"]
    assert fd["true"]["n"] > 300 and 0 <= fd["true"]["p50"] < 50
    assert fd["measured"]["n"] > 100 and abs(rb["clock"]["error_ms"]["p50"]) < 5.0
    assert abs(fd["measured_minus_true"]["p50"] - rb["clock"]["error_ms"]["p50"]) < 2.0
    # commands: the operator's recording says what was sent; the ones sent after the kill are outside the
    # robot's window, not lost. On an idle machine none is lost on loopback, but a stalled shared one makes
    # Zenoh drop some (up to 6 % seen at load average 20 on 2 cores); whatever the count, the operator's
    # accounting agrees with the robot's own evidence, the gaps in the seqs it received.
    c = rb["commands"]
    op_rec = read_session(run / "operator.mcap", with_frames=False)
    sent = op_rec.topic("/command")
    assert c["sent"] == len(sent) and c["received"] == len(robot_data.received.seq)
    assert c["lost"] + c["in_flight_at_end"] == c["missing_seqs"]
    assert c["lost"] + c["in_flight_at_end"] + c["not_received_outside_window"] == len(sent) - c["received"]
    assert c["lost_fraction"] < 0.2
    assert c["not_received_outside_window"] >= 100  # at least the 1.5 s after the kill at 100 Hz
    # frames: what the operator received is a subset of what the robot rendered (up to the last second lost)
    for cam, fr in rb["frames"].items():
        assert fr["captured"] > 30 and fr["received"] > 30 and fr["lost_in_transit"] <= 2, (cam, fr)
        seq_op = {f[2] for f in op_rec.frame_index[cam]}
        seq_rb = set(robot_data.frames[cam].tolist())
        assert len(seq_op - seq_rb) <= 15  # rendered in the robot's last (lost) second and still received
    assert f"plots/forward_delay_{name}.png" in rep["plots"] and (run / "plots" / f"forward_delay_{name}.png").is_file()
    assert np.isfinite(rb["tau_f_ms"]["p50"])
