"""Emergency stop end to end (robot and operator stations as processes on loopback): the operator's stop is
acknowledged, the robot stops and disables its actuators, shows it to the operator, and runs again only after the
explicit reset."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from shared.process_group import ProcessGroup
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
    assert c["estops"] == 1 and c["estop_resets"] == 1 and c["stops"] == 0
