"""Both real stations through the emulator: ``python -m robot_station`` (simulated iCub, cameras) listens,
``python -m netem`` connects to it and listens for ``python -m operator_station`` (clock offset +3.2 s,
drifting 50 ppm), exactly as deploy/README.md's loopback commands. Checks the forward delays the robot measured,
the video that reached the operator, the offset the robot estimated and shared, and L reaching the robot.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

pytest.importorskip("placo")
pytest.importorskip("mujoco")

from lab.bench_clock import truth_theta_ns  # noqa: E402
from lab.machine_floor import FloorConfig, delay_bound_ms, measure_floor  # noqa: E402

PROFILE = {
    "name": "itest_rs",
    "forward": {"delay": {"kind": "normal", "mean_ms": 200.0, "std_ms": 20.0}},
    "backward": {"delay": {"kind": "constant", "delay_ms": 200.0}},
}


@pytest.mark.slow
def test_real_stations_through_the_emulator(tmp_path: Path, spawn, loopback_endpoint, wait_line) -> None:  # type: ignore[no-untyped-def]
    floor = measure_floor(FloorConfig(duration_s=1.0))  # this machine's floor, before the processes start
    (tmp_path / "p.json").write_text(json.dumps(PROFILE))
    e_robot, e_op = loopback_endpoint(), loopback_endpoint()
    robot = spawn("robot", "robot_station", ["--listen", e_robot, "--robot-id", "itest", "--duration-s", "14",
                                             "--stats-json", str(tmp_path / "robot.json")])
    em = spawn("netem", "netem", ["--operator-listen", e_op, "--robot-connect", e_robot, "--robot-id", "itest",
                                  "--profile", str(tmp_path / "p.json"), "--stats-json", str(tmp_path / "netem.json")])
    wait_line(em, "netem: ready")
    op = spawn("operator", "operator_station", ["--connect", e_op, "--robot-id", "itest", "--clock-offset-s", "3.2",
                                                "--clock-drift-ppm", "50", "--playout-latency-ms", "450", "--motions", "1",
                                                "--stats-json", str(tmp_path / "op.json"), "--realtime"])
    deadline = time.monotonic() + 90
    while robot.popen.poll() is None and time.monotonic() < deadline:
        assert op.running and em.running, f"{op.tail()}\n{em.tail()}"
        time.sleep(0.2)
    assert robot.popen.poll() == 0, robot.tail()
    t_end_mono = time.monotonic_ns()
    assert op.stop() == 0, op.tail()
    assert em.stop() == 0, em.tail()

    link = json.loads((tmp_path / "robot.json").read_text())["link"]
    op_out = json.loads((tmp_path / "op.json").read_text())
    assert link["commands_received"] > 300
    # end to end: the stations' own latency adds a little, more on a loaded machine
    # (a quiet machine: within 25 ms above; a slower one: each wake-up later by its floor's excess)
    tau_f_bound = delay_bound_ms(200.0, 25.0, floor)
    assert 194.0 < link["tau_f_ms"]["p50"] < tau_f_bound, (tau_f_bound, floor, link["tau_f_ms"])
    assert link["playout_latency_ns"] == 450_000_000
    assert link["clock"]["converged"]
    # the robot's final estimate against the true offset (the robot clock is the machine's monotonic clock;
    # the estimate was taken within a few seconds before t_end_mono: 50 ppm of that is well under 1 ms)
    truth = float(truth_theta_ns([t_end_mono], op_out["operator_clock"])[0])
    # two-way timestamps are unbiased only when both stations take as long to receive: a busy robot process
    # (cameras, 100 Hz loop) hands its pongs and commands to Python later than the operator its pings, its
    # direction looks longer and the estimate is off by half the difference (within 8 ms on a quiet machine;
    # 10.8 ms on a slower CI machine and under a 1.5-CPU quota, both low): 15 ms, plus the floor's excess per
    # wake-up (the accuracy itself is `teleop bench clock`'s)
    theta_bound_ns = delay_bound_ms(15.0, 0.0, floor) * 1e6
    assert abs(link["clock"]["theta_ns"] - truth) < theta_bound_ns, (theta_bound_ns, floor)
    # video reached the operator with the robot's estimate inside, about 200 ms after capture
    assert op_out["frames_received"] > 50 and op_out["telemetry_received"] > 100
    assert op_out["clock"] is not None and abs(op_out["clock"]["theta_ns"] - truth) < theta_bound_ns
    assert 195.0 < op_out["frame_age_ms"]["p50"] < 300.0
    assert op_out["rejected"] == {} and link["commands_rejected_total"] == 0
