"""The robot's side of ``teleop report``: its figures on hand-made cases whose answer is known, a second
implementation of the tick's delayed command, and a recording written by the robot station's recorder read back
and reported (also from a single .mcap file, saying what it could not compute)."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.channels import CHANNEL_NAMES
from lab.demo_metrics import (
    ClockTrack,
    ReceivedStream,
    clock_errors_ms,
    command_accounting,
    fallback_summary,
    forward_delays_ms,
    frame_accounting,
    newest_held,
    theta_at,
)

C = len(CHANNEL_NAMES)
THETA = 3_200_000_000  # operator clock - robot clock [ns]
DT = 10_000_000


def received(seq, t_op, t_arr, ooo=None) -> ReceivedStream:
    seq = np.asarray(seq, dtype=np.int64)
    return ReceivedStream(seq, np.asarray(t_op, dtype=np.int64), np.asarray(t_arr, dtype=np.int64),
                          np.zeros(seq.shape, bool) if ooo is None else np.asarray(ooo, bool),
                          np.tile(seq[:, None].astype(float), (1, C)))  # fmt: skip


def test_theta_at_takes_the_newest_record_and_nan_before_convergence() -> None:
    tr = ClockTrack(np.array([100, 200, 300]), np.array([5, 7, 9]), np.array([False, True, True]))
    got = theta_at(tr, np.array([50, 100, 199, 200, 250, 10_000]))
    assert np.isnan(got[:3]).all()  # before any record, and while the record in force had not converged
    assert got[3:].tolist() == [7.0, 7.0, 9.0]


def test_forward_delay_is_arrival_minus_send_converted_and_its_error_is_the_clock_error() -> None:
    rng = np.random.default_rng(0)
    n = 500
    t_op = 50_000_000_000 + np.arange(n) * DT  # operator clock
    delay = rng.normal(750e6, 100e6, n).astype(np.int64)  # true one-way delays [ns]
    t_arr = t_op - THETA + delay  # robot clock
    est_err = 2_000_000  # the robot's estimate is 2 ms high
    tr = ClockTrack(np.array([0]), np.array([THETA + est_err]), np.array([True]))
    measured, true = forward_delays_ms(received(np.arange(n), t_op, t_arr), tr, THETA)
    assert true == pytest.approx(delay * 1e-6)
    assert measured - true == pytest.approx(np.full(n, est_err * 1e-6))
    assert clock_errors_ms(tr, t_arr, THETA) == pytest.approx(np.full(n, 2.0))
    _, unknown = forward_delays_ms(received(np.arange(n), t_op, t_arr), tr, None)
    assert np.isnan(unknown).all()


def _newest_held_brute(seq, t_arr, t_ticks) -> list[int]:
    """Second implementation: scan every arrival for every tick."""
    out = []
    for t in t_ticks:
        best = -1
        for i in range(len(seq)):
            if t_arr[i] <= t and (best < 0 or seq[i] > seq[best] or (seq[i] == seq[best] and t_arr[i] >= t_arr[best])):
                best = i
        out.append(best)
    return out


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 40), st.integers(0, 1000)), min_size=1, max_size=40, unique_by=lambda x: x[0]),
       st.lists(st.integers(-10, 1100), min_size=1, max_size=20))  # fmt: skip
def test_newest_held_matches_a_brute_force_scan(cmds, ticks) -> None:
    seq = np.array([c[0] for c in cmds])
    t_arr = np.array([c[1] for c in cmds])
    r = received(seq, t_arr, t_arr)
    got = newest_held(r, np.array(ticks))
    want = _newest_held_brute(seq, t_arr, ticks)
    # the same command (ties in arrival time between different seqs cannot change the max seq held)
    assert [seq[g] if g >= 0 else -1 for g in got] == [seq[w] if w >= 0 else -1 for w in want]


def test_command_accounting_separates_loss_from_the_end_of_the_robots_window() -> None:
    n = 200
    sent_seq = np.arange(n)
    sent_t = 1_000_000_000 + sent_seq * DT
    delay = np.full(n, 300_000_000)
    delay[::2] += 100_000_000  # delays 300 or 400 ms: spread 100 ms = 10 commands
    keep = np.ones(n, bool)
    keep[[20, 21, 90]] = False  # lost in the network
    keep[:5] = False  # sent before the robot was up
    keep[185:] = False  # the robot stopped receiving: 183/184 are the last received
    keep[180] = False  # ... and 180 was still on its way then (within the 100 ms spread)
    keep[[181, 182]] = False
    idx = np.flatnonzero(keep)
    t_arr = sent_t[idx] - THETA + delay[idx]
    order = np.argsort(t_arr, kind="stable")
    r = received(sent_seq[idx][order], sent_t[idx][order], t_arr[order])
    a = command_accounting(r, sent_seq=sent_seq, sent_t_operator_ns=sent_t,
                           link_stats={"commands_duplicates": 4, "commands_rejected": {"bad_signature": 2},
                                       "commands_rejected_total": 2, "commands_queue_overflow": 0})  # fmt: skip
    assert a["received"] == idx.size and a["sent"] == n
    assert a["lost"] == 3 and a["in_flight_at_end"] == 3 and a["not_received_outside_window"] == 5 + 15
    assert a["delay_spread_ms"] == pytest.approx(100.0)
    assert a["missing_seqs"] == 3 + 3  # the robot's own evidence: gaps between its lowest and highest seq
    assert a["duplicates"] == 4 and a["rejected"] == {"bad_signature": 2}
    alone = command_accounting(r)  # the robot's recording alone, cut before its statistics
    assert alone["lost"] is None and alone["duplicates"] is None and alone["missing_seqs"] == 6


def test_out_of_order_count_is_the_flags_count() -> None:
    r = received([0, 2, 1, 3], [0, 20, 10, 30], [5, 25, 26, 35], ooo=[False, False, True, False])
    a = command_accounting(r)
    assert a["out_of_order"] == 1 and a["out_of_order_fraction"] == 0.25 and a["missing_seqs"] == 0


def test_fallback_summary_counts_reasons_and_ignores_policies_without_them() -> None:
    infos = [{"fallback_reason": "rest", "in_motion": 0}] * 6 + [{"fallback_reason": "not_recognized", "in_motion": 1}] * 2 \
        + [{"fallback_reason": "", "in_motion": 1}] * 12 + [{"blend_weight": 0.0}] * 5  # fmt: skip
    f = fallback_summary(infos)
    assert f["ticks"] == 20 and f["counts"] == {"rest": 6, "not_recognized": 2, "none": 12}
    assert f["fraction"]["none"] == pytest.approx(0.6) and f["in_motion_ticks"] == 14
    assert fallback_summary([{"blend_weight": 0.0}])["ticks"] == 0


def test_frame_accounting() -> None:
    cap = np.arange(100)
    rec = np.setdiff1d(np.arange(10, 90), [30, 31])  # the operator joined at 10, left after 89; 30, 31 lost
    disp = np.setdiff1d(rec, [50])  # 50 came too late to be shown
    f = frame_accounting(cap, rec, disp)
    assert (f["captured"], f["received"], f["displayed"]) == (100, 78, 77)
    assert f["lost_in_transit"] == 2 and f["captured_outside_operator"] == 20 and f["received_not_displayed"] == 1
    assert f["displayed_fraction_of_captured"] == pytest.approx(77 / 80)
    assert frame_accounting(cap)["received"] is None


# --------------------------------------------------------------------------------- a recording, end to end
N_TICKS = 600  # 6 s at 100 Hz
T_R0 = 20_000_000_000  # robot clock at the first tick [ns]
DELAY_NS = 700_000_000
EST_ERR_NS = 3_000_000


def _write_robot_recording(path: Path, *, stats: bool, lost=(40, 41, 42), watch_link: bool = False) -> dict:
    """A session as the robot station's recorder writes it: commands every 10 ms arriving 700 ms later, the
    clock estimate 3 ms off once converged at 1 s, the prescient policy's info, one camera at 10 Hz; with
    ``watch_link``, running link counters (5 duplicates) recorded every 50 ms from the start."""
    import time

    from robot_station.recorder import RobotRecorder

    rec = RobotRecorder(str(path), {"policy": "prescient", "theta_true_ns": THETA, "run": "hand_made"})
    if watch_link:
        rec.watch_link(lambda: {"commands_duplicates": 5, "commands_rejected": {"bad_signature": 3},
                                "commands_rejected_total": 3}, lambda: T_R0 + N_TICKS * DT - 200_000_000,
                       period_s=0.05)  # fmt: skip
        time.sleep(0.3)
    sent = []
    for k in range(N_TICKS):
        t = T_R0 + k * DT
        seq = k
        t_op = t + THETA  # sent now (operator clock)
        sent.append((seq, t_op))
        if k >= 70:  # arrives 700 ms later: command k - 70 lands at this tick
            s = k - 70
            if s not in lost:
                rec.on_commands([SimpleNamespace(seq=s, t_operator_ns=T_R0 + s * DT + THETA, values=np.full(C, 0.1),
                                                 t_arrival_ns=t, out_of_order=False)])  # fmt: skip
        conv = k >= 100
        rec.on_clock(t, THETA + (EST_ERR_NS if conv else 50_000_000), 1_000_000, conv)
        moving = 200 <= k < 400
        info = {"blend_weight": 1.0 if 300 <= k < 400 else 0.0, "tau_f_s": 0.7 if k >= 100 else "",
                "tau_b_hat_s": 0.8, "horizon_s": 1.5 if k >= 100 else 0.0, "compensated": int(k >= 100),
                "in_motion": int(moving), "fallback_reason": ("" if 300 <= k < 400 else ("not_recognized" if moving else "rest")),
                "mode": "running", "task": "PickBoxMid" if k >= 300 else ""}  # fmt: skip
        rec.on_tick(SimpleNamespace(reference_seq=max(-1, k - 70), t_robot_ns=t, reference=np.full(C, 0.1),
                                    l_hand=np.zeros(3), r_hand=np.zeros(3), com=np.zeros(3), q=np.zeros(32),
                                    source="blend", info=info))  # fmt: skip
        if k % 10 == 0:
            rec.on_frame(SimpleNamespace(camera="head", t_capture_ns=t, jpeg=b"\xff\xd8fake\xff\xd9", seq=k // 10))
    if stats:
        rec.on_stats(T_R0 + N_TICKS * DT, {"link": {"commands_duplicates": 7, "commands_rejected": {"too_old": 1},
                                                     "commands_rejected_total": 1, "commands_queue_overflow": 0}})  # fmt: skip
    rec.close()
    return {"sent": sent}


def test_recorder_to_report_block_gives_the_hand_made_figures(tmp_path: Path) -> None:
    from lab.report_robot import load_robot_run, robot_section
    from shared.session_recorder import read_session

    _write_robot_recording(tmp_path / "robot.mcap", stats=True)
    rec = read_session(tmp_path / "robot.mcap", with_frames=False)
    assert not rec.frames and len(rec.frame_index["head"]) == N_TICKS // 10  # counted without the bytes
    robot = load_robot_run("hand_made", rec)
    sec, missing = robot_section(robot)
    fd = sec["forward_delay_ms"]
    assert fd["true"]["p50"] == pytest.approx(DELAY_NS * 1e-6) and fd["true"]["max"] == pytest.approx(700.0)
    assert fd["measured"]["p50"] == pytest.approx((DELAY_NS + EST_ERR_NS) * 1e-6)  # only once converged
    assert sec["clock"]["error_ms"]["p50"] == pytest.approx(3.0) and sec["clock"]["error_ms"]["n"] == N_TICKS - 100
    assert sec["clock"]["first_converged_after_s"] == pytest.approx(1.0)
    c = sec["commands"]
    assert c["received"] == N_TICKS - 70 - 3 and c["missing_seqs"] == 3 and c["lost"] is None
    assert c["duplicates"] == 7 and c["rejected"] == {"too_old": 1}
    assert sec["horizon_ms"]["p50"] == pytest.approx(1500.0) and sec["tau_b_hat_ms"] == [800.0]
    fb = sec["fallback"]
    assert fb["counts"] == {"rest": 400, "not_recognized": 100, "none": 100}
    assert fb["fraction"]["none"] == pytest.approx(1 / 6)
    assert sec["frames"]["head"]["captured"] == N_TICKS // 10
    assert "robot.commands.lost" in missing and "robot.commands.duplicates" not in missing
    # the per-tick tau_f the policy reported (0.7 s) vs the one found from the arrivals: the newest held was
    # sent 700 ms + the estimate's 3 ms error ago
    assert sec["tau_f_ms"]["from_arrivals_minus_policy_p50_abs"] == pytest.approx(3.0, abs=1e-6)


def test_teleop_report_on_one_robot_file_says_what_it_cannot_compute(tmp_path: Path, capsys) -> None:
    from lab.report import main

    _write_robot_recording(tmp_path / "robot.mcap", stats=False)
    assert main([str(tmp_path / "robot.mcap")]) == 0
    out = capsys.readouterr().out
    rep = json.loads((tmp_path / "robot_report" / "report.json").read_text())
    assert set(rep["runs"]) == {"hand_made"}
    nc = rep["not_computed"]
    assert "compensation_error_cm" in nc and "runs.hand_made.operator" in nc
    assert "killed" in nc["runs.hand_made.robot.commands.duplicates"]
    assert "not computed: compensation_error_cm" in out
    assert rep["runs"]["hand_made"]["robot"]["commands"]["duplicates"] is None
    assert sorted(rep["plots"]) == ["plots/blend_fallback_hand_made.png", "plots/forward_delay_hand_made.png",
                                    "plots/predicted_vs_actual_hand_made.png"]  # fmt: skip
    for p in rep["plots"]:
        assert (tmp_path / "robot_report" / p).stat().st_size > 10_000


def test_teleop_report_refuses_a_directory_without_recordings(tmp_path: Path, capsys) -> None:
    from lab.report import main

    assert main([str(tmp_path)]) == 1
    assert "no recordings" in capsys.readouterr().err


def test_running_link_counters_stand_in_for_the_final_statistics_of_a_cut_recording(tmp_path: Path) -> None:
    from lab.report_robot import load_robot_run, robot_section
    from shared.session_recorder import read_session

    _write_robot_recording(tmp_path / "robot.mcap", stats=False, watch_link=True)
    rec = read_session(tmp_path / "robot.mcap", with_frames=False)
    assert len(rec.topic("/link_stats")) >= 2 and not rec.topic("/stats")
    sec, missing = robot_section(load_robot_run("hand_made", rec))
    c = sec["commands"]
    assert c["duplicates"] == 5 and c["rejected"] == {"bad_signature": 3} and "robot.commands.duplicates" not in missing
    # stamped 200 ms before the end of the recording: the report says how old the counters are
    assert c["counters_from"].startswith("running counters 0.19 s before the last tick")


def test_watch_link_rejects_a_period_out_of_range(tmp_path: Path) -> None:
    from robot_station.recorder import RobotRecorder
    from shared.errors import ConfigError

    with RobotRecorder(str(tmp_path / "r.mcap"), {"policy": "delayed"}) as rec:
        with pytest.raises(ConfigError, match="period_s"):
            rec.watch_link(dict, lambda: 0, period_s=0.0)


def _as_old_format(src: Path, dst: Path) -> None:
    """``src`` rewritten as recordings were before the Foxglove schemas: each frame's bare JPEG bytes on a
    ``jpeg`` channel without a schema (the old writer's ``register_channel(topic, "jpeg", 0)``), no /tf, no /hands."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    from shared.foxglove_messages import decode_compressed_image

    with open(src, "rb") as f, open(dst, "wb") as g:
        w = Writer(g, compression=CompressionType.ZSTD)
        w.start(profile="", library="prescient")
        ids: dict[str, int] = {}
        for schema, channel, m in make_reader(f).iter_messages(log_time_order=False):
            topic = channel.topic
            if topic in ("/tf", "/hands"):
                continue
            if topic not in ids:
                if topic.startswith("/video/"):
                    ids[topic] = w.register_channel(topic, "jpeg", 0)
                else:
                    ids[topic] = w.register_channel(topic, "json", w.register_schema(schema.name, schema.encoding, schema.data))
            data = decode_compressed_image(m.data).data if topic.startswith("/video/") else m.data
            w.add_message(ids[topic], m.log_time, data, m.publish_time, sequence=m.sequence)
        w.finish()


def test_teleop_report_reads_old_and_new_recordings_alike(tmp_path: Path) -> None:
    from lab.report import main
    from shared.session_recorder import read_session

    (tmp_path / "new").mkdir()
    (tmp_path / "old").mkdir()
    _write_robot_recording(tmp_path / "new" / "robot.mcap", stats=True)
    _as_old_format(tmp_path / "new" / "robot.mcap", tmp_path / "old" / "robot.mcap")
    old, new = (read_session(tmp_path / d / "robot.mcap") for d in ("old", "new"))
    assert "/hands" in new.messages and "/hands" not in old.messages
    assert old.frames == new.frames and len(new.frames["head"]) == N_TICKS // 10
    reports = {}
    for d in ("old", "new"):
        assert main([str(tmp_path / d / "robot.mcap")]) == 0
        reports[d] = json.loads((tmp_path / d / "robot_report" / "report.json").read_text())
    assert reports["old"]["runs"] == reports["new"]["runs"]
    assert reports["new"]["runs"]["hand_made"]["robot"]["frames"]["head"]["captured"] == N_TICKS // 10
