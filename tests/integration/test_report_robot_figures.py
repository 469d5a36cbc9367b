"""The report's robot-side figures on a short real session: emulator (the paper's profile), robot station with
the prescient policy and operator station as processes on loopback, one test motion; ``teleop report`` on the
run's directory. The figures are checked against what the recordings say, computed here another way: the
predicted reference beats the delayed command at the instant it was meant for, the tau_f the policy reported
is the one the arrivals imply, and the forward delay is the profile's."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from shared.channels import CHANNEL_INDEX, RIGHT_HAND

R = [CHANNEL_INDEX[n] for n in RIGHT_HAND]


@pytest.mark.slow
def test_robot_figures_of_a_short_prescient_session(tmp_path: Path) -> None:
    import matplotlib.image as mpimg

    from operator_station.humans.presets import generate_dataset
    from shared.dataset import save_dataset
    from lab.demo import DemoConfig, pick_motions, prepare_model, run_once
    from shared.errors import DecodeError
    from lab.report import load_run, regenerate
    from lab.report_robot import info_array, load_robot_run
    from shared.session_recorder import read_session

    from lab.machine_floor import FloorConfig, delay_bound_ms, measure_floor

    floor = measure_floor(FloorConfig(duration_s=1.0))  # this machine's floor, before the processes start
    ds_dir = tmp_path / "dataset"
    # generator 1.0.0: on 2.0.0 the prediction of a one-motion session is not yet reliably better than the delayed
    # command (the predictor and headline issues' subject; 9.5 against 6.7 cm once); this test is the report's
    save_dataset(generate_dataset("multiple-tasks", 0, tasks=("PickBoxMid",), generator="1.0.0"), ds_dir)
    logs: list[str] = []
    model = prepare_model(tmp_path, ds_dir, logs.append)
    motions = pick_motions(ds_dir, ("PickBoxMid",), 1)
    cfg = DemoConfig(tasks=("PickBoxMid",), live_view="none", policies=(("compensated", "prescient"),))
    r = run_once(cfg, "compensated", "prescient", out=tmp_path, dataset_dir=ds_dir, model=model, motions=motions,
                 video=tmp_path / "view.mp4", log=logs.append)  # fmt: skip
    assert r.exit_codes["robot"] == 0 and r.exit_codes["operator"] == 0, (r.exit_codes, logs)
    run_dir = tmp_path / "runs" / "compensated"

    with pytest.raises(DecodeError, match="both runs"):  # the demo's figures need both runs
        regenerate(run_dir)
    rep = regenerate(run_dir, strict=False)
    assert json.loads((run_dir / "report.json").read_text())["plots"] == rep["plots"]
    for kind in ("predicted_vs_actual", "forward_delay", "blend_fallback"):
        p = f"plots/{kind}_compensated.png"
        assert p in rep["plots"], rep["plots"]
        img = mpimg.imread(run_dir / p)
        assert img.shape[0] > 350 and img.shape[1] > 900 and float(img[..., :3].std()) > 0.05  # drawn, not blank
    assert "compensation_error_cm" in rep["not_computed"]  # one run only: the demo's two figures need both
    rb = rep["runs"]["compensated"]["robot"]

    # the predicted reference against the delayed command, at the operator instant it was meant for, computed
    # here from the two recordings with a plain loop for the delayed command
    op = load_run("compensated", read_session(run_dir / "operator.mcap", with_frames=False))
    robot = load_robot_run("compensated", read_session(run_dir / "robot.mcap", with_frames=False))
    L = op.playout_latency_ns
    assert L is not None
    beta = info_array(robot.info, "blend_weight")
    t_meant = robot.t_robot_ns + op.theta_true_ns + L
    seg = op.segments[0]
    s_meant = (t_meant - op.commands.t0_operator_ns) * 1e-9
    use = (beta >= 0.95) & (s_meant >= seg.t_motion_start_s) & (s_meant <= seg.t_motion_end_s)
    assert use.sum() > 100, "the prediction was never in use during the motion"
    s_cmd = op.commands.session_t_s
    actual = np.stack([np.interp(s_meant[use], s_cmd, op.commands.values[:, j]) for j in R], axis=1)
    by_arrival = sorted(zip(robot.received.t_arrival_ns.tolist(), robot.received.seq.tolist(), range(robot.received.seq.size)))
    delayed = []
    k, best = 0, None
    for t in robot.t_robot_ns[use]:
        while k < len(by_arrival) and by_arrival[k][0] <= t:
            if best is None or by_arrival[k][1] > best[1]:
                best = by_arrival[k]
            k += 1
        delayed.append(robot.received.values[best[2], R])
    e_pred = np.linalg.norm(robot.reference[use][:, R] - actual, axis=1)
    e_delayed = np.linalg.norm(np.array(delayed) - actual, axis=1)
    assert np.median(e_pred) < np.median(e_delayed), (np.median(e_pred), np.median(e_delayed))

    # tau_f: the policy's per-tick value is the age of the newest command the arrivals say it held
    assert rb["tau_f_ms"]["from_arrivals_minus_policy_p50_abs"] < 1.0
    # the paper's forward delay Normal(750 ms, 100 ms) (p95 915 ms), as the robot measured it with its own clock
    # estimate; a stalled shared machine only adds to it
    fd = rb["forward_delay_ms"]["measured"]
    assert fd["n"] > 1000 and 700 < fd["p50"] < 850 and fd["p95"] > 850, fd
    # within 20 ms on a quiet machine; each station's late wake-ups make its direction look longer (the floor's
    # excess per wake-up, as the delay bounds of the other process tests)
    assert abs(rb["clock"]["error_ms"]["p50"]) < delay_bound_ms(20.0, 0.0, floor), (rb["clock"]["error_ms"], floor)
    # horizon = tau_f + tau_b_hat (eq. 4), tau_b_hat = the L the operator announced
    assert rb["tau_b_hat_ms"] == [L / 1e6]
    assert rb["horizon_ms"]["p50"] == pytest.approx(rb["tau_f_ms"]["p50"] + L / 1e6, abs=50.0)
    fb = rb["fallback"]
    assert sum(fb["counts"].values()) == fb["ticks"] == rb["ticks"] and fb["counts"].get("none", 0) > 100
    c = rb["commands"]
    assert c["lost"] + c["in_flight_at_end"] == c["missing_seqs"] and c["out_of_order_fraction"] > 0.3
    for cam, fr in rb["frames"].items():
        assert fr["displayed"] <= fr["received"] <= fr["captured"], (cam, fr)
