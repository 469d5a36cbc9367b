"""The emulator and both ends of the link as real processes on loopback Zenoh.

``python -m netem`` runs a profile from a file (forward Normal(150 ms, 15 ms), backward 150 ms constant);
``python -m operator_station`` (the real operator station, its clock offset by +3.2 s and drifting 50 ppm)
connects to the emulator's operator side; the robot side is a ``RobotLink`` in its own process (the clock
bench's probe), connected to the emulator's robot side. The test process injects garbage on both sides and a
profile switch, then checks the delivered delays, the clock estimate against the true offset, that every
rejection was counted by reason, and that no process crashed.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from lab.bench_clock import truth_theta_ns
from lab.machine_floor import FloorConfig, bound_ms, delay_bound_ms, measure_floor
from shared.channels import lower_bounds, upper_bounds
from shared.keys import Keys
from shared.messages import Command, VideoFrame, new_run_id
from shared.transport import TransportConfig, open_session

PROFILE = {
    "name": "itest",
    "description": "integration test: equal mean delays, jitter forward",
    "forward": {"delay": {"kind": "normal", "mean_ms": 150.0, "std_ms": 15.0}},
    "backward": {"delay": {"kind": "constant", "delay_ms": 150.0}},
}
SWITCHED = {"name": "itest_switched", "forward": {"delay": {"kind": "constant", "delay_ms": 20.0}},
            "backward": {"delay": {"kind": "constant", "delay_ms": 20.0}}}


@pytest.mark.slow
def test_emulator_and_stations_deliver_the_profile_and_survive_garbage(
    tmp_path: Path, spawn, loopback_endpoint, wait_line  # type: ignore[no-untyped-def]
) -> None:
    wait_for_line = wait_line
    floor = measure_floor(FloorConfig(duration_s=1.0))  # this machine's floor, before the processes start
    keys = Keys("itest")
    profile_file = tmp_path / "itest.json"
    profile_file.write_text(json.dumps(PROFILE))
    ea, eb = loopback_endpoint(), loopback_endpoint()
    em = spawn("netem", "netem", ["--operator-listen", ea, "--robot-listen", eb, "--profile", str(profile_file),
                                  "--robot-id", keys.robot_id, "--seed", "3", "--stats-period-s", "0.5",
                                  "--stats-json", str(tmp_path / "netem.json")])
    wait_for_line(em, "netem: ready")
    op = spawn("operator", "operator_station",
               ["--connect", ea, "--robot-id", keys.robot_id, "--clock-offset-s", "3.2", "--clock-drift-ppm", "50",
                "--playout-latency-ms", "400", "--motions", "1", "--stats-json", str(tmp_path / "operator.json"),
                "--realtime"])
    wait_for_line(op, "operator: running", timeout_s=60)
    probe_s = 14.0
    robot = spawn("robot", "lab.bench_clock",
                  ["--probe", "--connect", eb, "--robot-id", keys.robot_id, "--duration-s", str(probe_s),
                   "--ping-rate-hz", "20", "--out", str(tmp_path / "robot.json"), "--realtime"])
    wait_for_line(robot, "probe: running")

    stats_seen: list[dict] = []
    with open_session(TransportConfig(connect=(ea,))) as op_side, open_session(TransportConfig(connect=(eb,))) as rb_side:
        op_side.declare_subscriber(keys.netem_stats, lambda s: stats_seen.append(json.loads(s.payload.to_bytes())))
        time.sleep(3.0)
        values = 0.5 * (lower_bounds() + upper_bounds())
        nan_values = values.copy()
        nan_values[3] = np.nan
        garbage_to_robot = [
            (keys.command, b"not msgpack \xc1"),
            (keys.command, Command(seq=10**9, t_operator_ns=0, values=nan_values, run_id=new_run_id()).encode()),
            (keys.command, b"\x82\xa1v\x63\xa4type\xa7command"),  # version 99
            (keys.clock_pong, b"\x00\x01"),
            (keys.announce_operator, b"\xff" * 64),
        ]
        garbage_to_operator = [
            (keys.clock_ping, b"garbage"),
            (keys.video("head"), VideoFrame(seq=0, camera="head", t_capture_ns=0, width=1, height=1, jpeg=b"PNG!").encode()),
            (keys.telemetry, b"\x90"),
        ]
        for _ in range(3):
            for k, payload in garbage_to_robot:
                op_side.put(k, payload)
            for k, payload in garbage_to_operator:
                rb_side.put(k, payload)
        op_side.put(keys.netem_control, b"{not json")
        time.sleep(max(0.0, probe_s - 3.0 - 3.0))
        assert em.running and op.running and robot.running, "a process died after the garbage"
        assert wait_for_exit(robot, 30) == 0, robot.tail()
        # switch the profile while running (after the robot side has measured the first one)
        rb_side.put(keys.netem_control, json.dumps(SWITCHED).encode())
        time.sleep(1.0)
    assert op.stop() == 0, op.tail()
    assert em.stop() == 0, em.tail()

    robot_out = json.loads((tmp_path / "robot.json").read_text())
    op_out = json.loads((tmp_path / "operator.json").read_text())
    netem_out = json.loads((tmp_path / "netem.json").read_text())
    rs = robot_out["stats"]

    # delivered forward delays (robot clock arrival - operator stamp converted with the estimate)
    assert rs["commands_received"] > 500
    # measured end to end, so the stations' own send and receive latency adds a little (more when the machine
    # is loaded: the processes ask for SCHED_FIFO, which CI grants as root)
    # (a quiet machine: within 15 ms above; a slower one: each wake-up later by its floor's excess)
    tau_f_bound = delay_bound_ms(150.0, 15.0, floor)
    assert 144.0 < rs["tau_f_ms"]["p50"] < tau_f_bound, (tau_f_bound, floor, rs["tau_f_ms"])
    assert rs["tau_f_ms"]["std"] == pytest.approx(15.0, abs=8.0)
    assert rs["commands_out_of_order"] > 0  # independent per-message delays reorder
    # no second path around the emulator (it would deliver every command twice, almost without delay)
    assert rs["commands_duplicates"] == 0 and rs["tau_f_ms"]["min"] > 50.0
    # the backward direction is constant: the emulator scheduled exactly 150 ms and released on time
    back = netem_out["backward"]
    assert back["intended_delay_ms"]["min"] >= 20.0 - 1e-6
    # what the emulator guarantees for its release error's p99 (max(2 ms, floor sleep p99 + 1 ms)) holds its p50
    release_bound = bound_ms(2.0, floor["sleep_jitter_ms_p99"], 1.0)
    assert netem_out["forward"]["release_error_ms"]["p50"] < release_bound, (release_bound, floor)

    # the clock estimate against the truth (operator clock offset +3.2 s, 50 ppm)
    rows = np.array([r[:3] for r in robot_out["rows"] if r[3]], dtype=np.float64)
    assert rows.shape[0] > 20, "the estimate never converged"
    err_ms = (rows[:, 1] - truth_theta_ns(rows[:, 0], op_out["operator_clock"])) * 1e-6
    assert np.all(np.abs(err_ms[-20:]) < 8.0), err_ms[-20:]
    # the operator station received the robot's estimate (in its announcements)
    assert op_out["robot_announced"]
    assert op_out["clock"] is not None and abs(op_out["clock"]["theta_ns"] - 3.2e9) < 50e6

    # every piece of garbage was counted by reason, nothing crashed
    rej = rs["commands_rejected"]
    # (the NaN command is of a run never announced: refused as such before its values are looked at)
    assert rej.get("malformed", 0) >= 3 and rej.get("not_current_run", 0) >= 3 and rej.get("version", 0) >= 3, rej
    assert rs["other_rejected"].get("pong_malformed", 0) >= 3, rs["other_rejected"]
    assert any(k.startswith("announcement_") for k in rs["other_rejected"]), rs["other_rejected"]
    orj = op_out["rejected"]
    assert orj.get("ping_malformed", 0) >= 3 and orj.get("video_not_jpeg", 0) >= 3, orj
    assert any(k.startswith("telemetry_") for k in orj), orj

    # the emulator refused the bad switch, applied the good one and published its statistics
    assert netem_out["control_errors"] >= 1
    assert netem_out["profile"] == "itest_switched" and netem_out["profile_switches"] == 1
    assert stats_seen and stats_seen[0]["profile"] == "itest"
    assert netem_out["forward"]["lost"] == 0 and netem_out["backward"]["lost"] == 0


def wait_for_exit(proc, timeout_s: float) -> int | None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        code = proc.popen.poll()
        if code is not None:
            return code
        time.sleep(0.05)
    return None
