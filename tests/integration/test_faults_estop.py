"""Emergency stop end to end (robot and operator stations as processes on loopback): the operator's stop is
acknowledged, the robot stops and disables its actuators, shows it to the operator, and runs again only after the
explicit reset."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lab.process_group import ProcessGroup
from shared.transport import free_tcp_port


@pytest.mark.slow
def test_estop_acknowledged_disables_and_needs_the_reset(tmp_path: Path) -> None:
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    with ProcessGroup(tmp_path / "logs") as group:
        robot = group.start("robot", "robot_station", ["--listen", ep, "--no-cameras", "--stats-json",
                                                       str(tmp_path / "robot.json")])  # fmt: skip
        robot.wait_for_line("running: scene", timeout_s=90.0)
        op = group.start("operator", "operator_station", ["--connect", ep, "--duration-s", "9", "--estop-at", "3",
                                                          "--estop-reset-at", "6", "--stats-json", str(tmp_path / "op.json")])  # fmt: skip
        assert group.wait_for(op, 60) == 0, op.tail()
        robot.stop()
    ops = json.loads((tmp_path / "op.json").read_text())
    rs = json.loads((tmp_path / "robot.json").read_text())
    stop, reset = ops["estops"]
    assert stop["engage"] and stop["robot_estop"] in ("stopping", "disabled") and stop["ack_ms"] < 500
    assert not reset["engage"] and reset["robot_estop"] == "clear" and reset["ack_ms"] < 500
    assert ops["estop_unacknowledged"] is None
    seen = [(e["mode"], e["estop"]) for e in ops["robot_seen"]]
    i_dis = seen.index(("disabled", "disabled"))
    assert ("estop", "stopping") in seen[:i_dis]
    assert ("running", "clear") in seen[i_dis:]  # running again only after the reset
    t_dis = ops["robot_seen"][i_dis]["t_operator_ns"]
    t_run = next(e["t_operator_ns"] for e in ops["robot_seen"][i_dis:] if e["mode"] == "running")
    assert t_run > reset["t_sent_operator_ns"] > t_dis
    c = rs["counters"]
    assert c["estops"] == 1 and c["estop_resets"] == 1
    # no controlled stop while the operator ran (a loaded machine can take a second to stop the robot after the
    # operator has left, and its watchdog then stops it: that one the operator never saw)
    assert c["stops"] == 0 or not any(e["mode"] in ("stopping", "stopped") for e in ops["robot_seen"]), ops["robot_seen"]


@pytest.mark.slow
def test_a_restarted_operators_estop_stops_the_robot_and_is_acknowledged_for_its_run(tmp_path: Path) -> None:
    """Operator run 1 stops and resets the robot (e-stop seqs 0 and 1); run 2, a new process counting its stops
    from 0 again, presses its e-stop: the robot stops and acknowledges run 2's stop (the robot used to keep run
    1's highest acknowledged seq, ignore run 2's stop as seen, and run 2 took run 1's acknowledgement for its own)."""
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    with ProcessGroup(tmp_path / "logs") as group:
        robot = group.start("robot", "robot_station", ["--listen", ep, "--no-cameras", "--stats-json",
                                                       str(tmp_path / "robot.json")])  # fmt: skip
        robot.wait_for_line("running: scene", timeout_s=90.0)
        for run, args in ((1, ["--duration-s", "7", "--estop-at", "2", "--estop-reset-at", "4.5"]),
                          (2, ["--duration-s", "6", "--estop-at", "3"])):  # fmt: skip
            op = group.start(f"operator{run}", "operator_station", ["--connect", ep, *args, "--stats-json",
                                                                     str(tmp_path / f"op{run}.json")])  # fmt: skip
            assert group.wait_for(op, 60) == 0, op.tail()
        robot.stop()
    op1, op2 = (json.loads((tmp_path / f"op{r}.json").read_text()) for r in (1, 2))
    rs = json.loads((tmp_path / "robot.json").read_text())
    assert [e["engage"] for e in op1["estops"]] == [True, False]
    (stop,) = op2["estops"]
    assert stop["engage"] and stop["ack_ms"] > 0 and stop["robot_estop"] in ("stopping", "disabled")
    assert op2["estop_unacknowledged"] is None
    assert ("disabled", "disabled") in [(e["mode"], e["estop"]) for e in op2["robot_seen"]]
    c = rs["counters"]
    assert c["estops"] == 2 and c["estop_resets"] == 1
    assert rs["link"]["operator_restarts"] == 1
