"""The demo's three processes (emulator, robot station with the prescient policy, operator station with its
video pipeline and recording) on loopback for a short session, with two faults: the emulator is stopped and
restarted during the lead-in, and garbage is published on the command key. Afterwards compensation resumes
(the blend weight reaches 0.95 during the motion that follows), the robot kept running, the garbage was counted
and never executed, and the recording yields a report."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from shared.keys import Keys
from shared.messages import Command, new_run_id
from lab.process_group import ProcessGroup
from shared.transport import TransportConfig, open_session

OUTAGE_AT_S, OUTAGE_S = 6.0, 2.0


@pytest.mark.slow
def test_compensation_resumes_after_an_emulator_restart_and_garbage_is_not_executed(tmp_path: Path) -> None:
    from operator_station.humans.presets import generate_dataset
    from shared.channels import lower_bounds, upper_bounds
    from shared.dataset import save_dataset
    from lab.demo import DemoConfig, pick_motions, prepare_model, run_once
    from lab.report import load_run
    from shared.session_recorder import read_session

    ds_dir = tmp_path / "dataset"
    save_dataset(generate_dataset("multiple-tasks", 0, tasks=("PickBoxMid",)), ds_dir)
    logs: list[str] = []
    model = prepare_model(tmp_path, ds_dir, logs.append)
    motions = pick_motions(ds_dir, ("PickBoxMid",), 1)
    cfg = DemoConfig(tasks=("PickBoxMid",), lead_in_s=13.0, live_view="none",
                     policies=(("compensated", "prescient"),))  # fmt: skip
    events: dict[str, float] = {}
    garbage_sent: list[int] = []
    errors: list[BaseException] = []

    def faults(group: ProcessGroup) -> None:
        netem = next(p for p in group.processes if p.name == "netem")
        args = list(netem.popen.args)[3:]  # [python, -m, netem, *args]
        ep_op = args[args.index("--operator-listen") + 1]

        def act() -> None:
            try:
                time.sleep(OUTAGE_AT_S)
                events["stop"] = time.monotonic()
                netem.stop()
                time.sleep(OUTAGE_S)
                group.start("netem_restarted", "netem", args)
                events["restart"] = time.monotonic()
                time.sleep(2.0)
                keys = Keys("icub")
                nan = 0.5 * (lower_bounds() + upper_bounds())
                nan[4] = np.nan
                far = 0.5 * (lower_bounds() + upper_bounds())
                far[4] = 1e3  # 1 km: outside every channel's range
                with open_session(TransportConfig(connect=(ep_op,))) as s:
                    time.sleep(1.0)
                    for _ in range(5):
                        run_id = new_run_id()  # garbage of a run never announced (refused however good its values)
                        for payload in (b"not msgpack \xc1", Command(seq=10**9, t_operator_ns=0, values=nan, run_id=run_id).encode(),
                                        Command(seq=10**9 + 1, t_operator_ns=0, values=far, run_id=run_id).encode()):  # fmt: skip
                            s.put(keys.command, payload)
                            garbage_sent.append(1)
                        time.sleep(0.1)
                    events["garbage_done"] = time.monotonic()
                    time.sleep(1.0)
            except BaseException as e:  # reported by the test below
                errors.append(e)

        threading.Thread(target=act, daemon=True).start()

    r = run_once(cfg, "compensated", "prescient", out=tmp_path, dataset_dir=ds_dir, model=model, motions=motions,
                 video=tmp_path / "view.mp4", log=logs.append, on_running=faults)  # fmt: skip
    assert not errors, errors
    assert "stop" in events and "restart" in events
    assert r.exit_codes["robot"] == 0 and r.exit_codes["operator"] == 0, (r.exit_codes, logs)
    robot = r.stats["robot"]
    assert robot is not None
    c = robot["counters"]
    # the outage was seen (a controlled stop) and the robot resumed
    assert c["watchdog_trips"] >= 1 and c["resumes"] >= 1, c
    # garbage: counted by reason, never executed (15 payloads sent; every one refused somewhere on the robot side)
    rejected = sum(c["commands_rejected"].values()) + robot["link"]["commands_rejected_total"]
    assert rejected >= len(garbage_sent) == 15, (c, robot["link"]["commands_rejected"])
    run = load_run("compensated", read_session(r.recording, with_frames=False))
    assert run.playout_latency_ns is not None
    # compensation resumes: after the restart, during the motion, the blend weight reaches 0.95
    seg = run.segments[0]
    s_tick = (run.executed.t_robot_ns + run.theta_true_ns - run.commands.t0_operator_ns) * 1e-9
    in_motion = (s_tick >= seg.t_motion_start_s) & (s_tick <= seg.t_motion_end_s)
    assert in_motion.sum() > 100
    assert np.max(run.executed.blend_weight[in_motion]) >= 0.95, "compensation did not resume after the restart"
    # the garbage did not stop the robot: from 1 s after it (robot clock = this machine's monotonic clock, no
    # offset injected on the robot) no tick stopped (the deadman's bridge of commands late on a loaded machine,
    # "continuing", is no stop)
    after_garbage = run.executed.t_robot_ns > (events["garbage_done"] + 1.0) * 1e9
    modes = {str(i.get("mode")) for i, a in zip(run.executed.info, after_garbage) if a}
    assert after_garbage.sum() > 300 and modes <= {"running", "resuming", "continuing"}, modes
    # no executed reference ever took the garbage's 1 km value
    assert np.all(np.abs(run.executed.reference[:, 4]) < 10.0)
    assert abs(run.theta_est_ns - run.theta_true_ns) < 50e6  # clock sync survived the outage (< 50 ms)
