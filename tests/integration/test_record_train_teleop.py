"""The paper's workflow end to end with real processes: a simulated MVN suit (``teleop tools mvn-send``) performs
demonstrations of two tasks, ``teleop record`` cuts them into a dataset, ``teleop train`` fits the library, and a
prescient robot station (its own process, Zenoh on loopback) recognises each task when the suit performs it."""

from __future__ import annotations

import json
import socket
import threading
import time
from collections import Counter
from pathlib import Path

import pytest

pytest.importorskip("mujoco")
pytest.importorskip("placo")

TASKS = ("BottleTable", "PickBoxLow")
N_DEMOS = 3


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_for(proc, text: str, timeout_s: float) -> None:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if text in Path(proc.log_path).read_text(errors="replace"):
            return
        assert proc.running, f"{proc.name} exited before printing {text!r}:\n{proc.tail()}"
        time.sleep(0.1)
    raise AssertionError(f"{proc.name} did not print {text!r} within {timeout_s} s:\n{proc.tail()}")


def _episodes(telemetry: list[tuple[int, dict]]) -> list[Counter]:
    """Recognised tasks (counted over ticks) in each stretch of ``in_motion`` telemetry, in time order."""
    out: list[Counter] = []
    was = False
    for _t, info in sorted(telemetry, key=lambda x: x[0]):
        now = bool(info.get("in_motion"))
        if now and not was:
            out.append(Counter())
        if now and info.get("task"):
            out[-1][info["task"]] += 1
        was = now
    return out


@pytest.mark.slow
def test_record_then_train_then_prescient_session_recognises_each_task(tmp_path: Path) -> None:
    from lab.process_group import ProcessGroup
    from operator_station.humans import generate_dataset
    from operator_station.inputs.mvn import MvnSource
    from operator_station.station import OperatorStationConfig, run as run_operator
    from shared.dataset import load_dataset, save_dataset
    from shared.transport import TransportConfig, free_tcp_port

    source_ds = tmp_path / "performed"
    save_dataset(generate_dataset("multiple-tasks", 0, tasks=TASKS), source_ds)
    demos, library = tmp_path / "demos", tmp_path / "library.npz"
    with ProcessGroup(tmp_path / "logs") as group:
        # 1. record N_DEMOS demonstrations of each task, without delay (no robot needed to record)
        for task in TASKS:
            port = _free_udp_port()
            rec = group.start(f"record_{task}", "lab.cli", ["record", "--task", task, "--input", f"mvn:{port}", "--out",
                              str(demos), "--demos", str(N_DEMOS), "--robot-wait-s", "0", "--live-view", "none",
                              "--duration-s", "200"])  # fmt: skip
            _wait_for(rec, "operator: running", 60)
            send = group.start(f"send_{task}", "lab.cli", ["tools", "mvn-send", str(source_ds), "--port", str(port),
                               "--task", task, "--split", "train", "--limit", str(N_DEMOS)])  # fmt: skip
            assert rec.popen.wait(timeout=240) == 0, rec.tail()
            send.stop(2.0)
            assert f"{N_DEMOS} demonstrations of {task} written" in Path(rec.log_path).read_text()
        ds = load_dataset(demos)
        assert ds.tasks == TASKS and len(ds.train) == 2 * N_DEMOS
        assert set(ds.human) == {t.name for t in ds.train}  # the human-space motion is kept beside each
        assert all(t.meta["input"].startswith("mvn:") and t.meta["motion_end_s"] > t.meta["motion_start_s"] for t in ds.train)
        # 2. train on the recorded demonstrations
        tr = group.start("train", "lab.cli", ["train", str(demos), "--out", str(library)])
        assert tr.popen.wait(timeout=300) == 0, tr.tail()
        # 3. teleoperate the prescient robot with the suit performing one unseen motion of each task
        endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        robot = group.start("robot", "robot_station", ["--listen", endpoint, "--robot-id", "rtt", "--no-cameras",
                            "--policy", "prescient", "--library", str(library), "--duration-s", "400"])  # fmt: skip
        _wait_for(robot, "running", 120)
        port = _free_udp_port()
        src = MvnSource(port)
        telemetry: list[tuple[int, dict]] = []
        lock = threading.Lock()

        def on_telemetry(tel, _t_arrival_ns: int) -> None:
            with lock:
                telemetry.append((int(tel.t_robot_ns), dict(tel.info)))

        cfg = OperatorStationConfig(transport=TransportConfig(connect=(endpoint,)), robot_id="rtt",
                                    playout_latency_ms=750.0, warmup_s=1.0)  # fmt: skip
        motions = [t for t in load_dataset(source_ds, with_human=False).test if t.task in TASKS]
        first = {task: next(t for t in motions if t.task == task) for task in TASKS}
        duration_s = 8.0 + sum(m.duration_s for m in first.values()) + 5.0 + 4.0
        send = group.start("send_live", "lab.cli", ["tools", "mvn-send", str(source_ds), "--port", str(port), "--split",
                           "test", "--limit", "1", "--lead-in-s", "8", "--tail-s", "4"])  # fmt: skip
        with src:
            stats = run_operator(cfg, src, duration_s=duration_s, on_telemetry=on_telemetry)
        send.stop(2.0)
    (tmp_path / "telemetry_tasks.json").write_text(json.dumps([[t, i.get("task"), i.get("in_motion")] for t, i in telemetry]))
    assert stats["commands_sent"] > 0.8 * 100 * (duration_s - 10), stats["commands_sent"]
    episodes = [e for e in _episodes(telemetry) if sum(e.values()) >= 20]
    print("recognised tasks per motion (ticks):", [dict(e) for e in episodes])
    assert len(episodes) >= 2, episodes
    assert episodes[0].most_common(1)[0][0] == "BottleTable", episodes
    assert episodes[-1].most_common(1)[0][0] == "PickBoxLow", episodes
