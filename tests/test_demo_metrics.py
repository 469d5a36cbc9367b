"""The demo's figures on hand-made cases whose answer is known analytically."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lab.experiments.session import SessionSegment
from shared.channels import CHANNEL_INDEX, CHANNEL_NAMES, LEFT_HAND, RIGHT_HAND
from lab.demo_metrics import (
    CommandStream,
    DisplayStream,
    ExecutedStream,
    display_errors_cm,
    reference_errors_cm,
    score_demo,
    summarise_demo,
)

C = len(CHANNEL_NAMES)
HANDS = [CHANNEL_INDEX[n] for n in LEFT_HAND + RIGHT_HAND]
LX, RX = CHANNEL_INDEX["l_hand_x"], CHANNEL_INDEX["r_hand_x"]
V = 0.05  # hand speed [m/s]
THETA = 3_200_000_000
L = 750_000_000
T0 = 10_000_000_000  # operator time of session time 0 [ns]
DT = 10_000_000


def operator_values(s: np.ndarray) -> np.ndarray:
    """Both hands move along x at V [m/s] the whole session; the other channels are still."""
    v = np.full((s.shape[0], C), 0.1)
    v[:, LX] = v[:, RX] = V * s
    return v


def commands(duration_s: float = 10.0, t0: int = T0) -> CommandStream:
    t = t0 + np.arange(int(duration_s * 100) + 1) * DT
    return CommandStream(t, operator_values((t - t0) * 1e-9), t0)


def executed(shift_ns: int, *, extra_cm=None, beta_at_s: float | None = None, t0: int = T0, theta: int = THETA,
             shift_for_beta_ns: int = L, duration_s: float = 12.0) -> ExecutedStream:  # fmt: skip
    """Robot ticks whose reference equals the operator's command at operator time t + theta + shift_ns, plus
    ``extra_cm(session time of the comparison) [cm]`` added on both hands' x."""
    t_robot = (t0 - theta) + np.arange(int(duration_s * 100)) * DT
    s = (t_robot + theta + shift_ns - t0) * 1e-9
    ref = operator_values(s)
    if extra_cm is not None:
        s_cmp = s  # the caller's shift is the one it will be scored with
        ref[:, LX] += extra_cm(s_cmp) / 100
        ref[:, RX] += extra_cm(s_cmp) / 100
    beta = np.zeros(t_robot.shape[0])
    if beta_at_s is not None:
        beta[(t_robot + theta + shift_for_beta_ns - t0) * 1e-9 >= beta_at_s] = 1.0
    return ExecutedStream(t_robot, ref, beta, [{} for _ in t_robot])


SEG = (SessionSegment("m0", "BottleTable", 1.0, 2.0, 6.0, 7.0),)


def test_exact_lead_gives_zero_and_a_lag_gives_speed_times_lag() -> None:
    cmd = commands()
    tau_f = 800_000_000
    comp = executed(L, beta_at_s=2.5)
    uncomp = executed(-tau_f)  # executes what the operator did tau_f ago
    s, e = reference_errors_cm(comp, cmd, THETA + L)
    assert np.nanmax(e) < 1e-9
    s, e = reference_errors_cm(uncomp, cmd, THETA)
    inside = np.isfinite(e) & (s > 1.0)
    np.testing.assert_allclose(e[inside], 100 * V * tau_f * 1e-9, rtol=1e-9)
    disp = DisplayStream(np.array([T0 + 3 * 10**9]), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1, bool))
    scores = score_demo(SEG, (cmd, cmd), (comp, uncomp), (disp, disp), theta_true_ns=THETA,
                        theta_est_ns=(THETA, THETA), playout_latency_ns=L)  # fmt: skip
    (m,) = scores
    assert m.reached_after and m.t_after_s == pytest.approx(2.5, abs=0.011)
    assert m.compensation_cm["compensated"]["including_transition"] == pytest.approx(0.0, abs=1e-9)
    assert m.compensation_cm["uncompensated"]["after_transition"] == pytest.approx(4.0, rel=1e-9)  # 5 cm/s * 0.8 s
    assert m.compensation_cm["uncompensated"]["including_transition"] == pytest.approx(4.0, rel=1e-9)


def test_after_window_starts_at_beta_095_and_is_applied_to_the_uncompensated_run() -> None:
    cmd = commands()
    step = lambda s: np.where(s < 4.0, 2.0, 1.0)  # noqa: E731  [cm]: 2 cm before session time 4 s, 1 cm after
    comp = executed(L, extra_cm=step, beta_at_s=4.0)
    uncomp = executed(0, extra_cm=lambda s: np.where(s < 4.0, 6.0, 3.0))
    disp = DisplayStream(np.array([T0 + 3 * 10**9]), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1, bool))
    (m,) = score_demo(SEG, (cmd, cmd), (comp, uncomp), (disp, disp), theta_true_ns=THETA,
                      theta_est_ns=(THETA, THETA), playout_latency_ns=L)  # fmt: skip
    assert m.t_after_s == pytest.approx(4.0, abs=0.011)
    # window [2, 6] s: half the ticks at 2 cm, half at 1 cm -> RMS sqrt((4 + 1) / 2); after: 1 cm exactly
    assert m.compensation_cm["compensated"]["after_transition"] == pytest.approx(1.0, rel=1e-9)
    assert m.compensation_cm["compensated"]["including_transition"] == pytest.approx(np.sqrt(2.5), rel=0.01)
    assert m.compensation_cm["uncompensated"]["after_transition"] == pytest.approx(3.0, rel=1e-9)
    assert m.compensation_cm["uncompensated"]["including_transition"] == pytest.approx(np.sqrt(22.5), rel=0.01)


def test_a_motion_that_never_reaches_095_counts_only_in_including() -> None:
    cmd = commands()
    comp = executed(L, extra_cm=lambda s: np.full_like(s, 1.0))
    comp.blend_weight[:] = 0.94
    uncomp = executed(0, extra_cm=lambda s: np.full_like(s, 3.0))
    disp = DisplayStream(np.array([T0 + 3 * 10**9]), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1, bool))
    scores = score_demo(SEG, (cmd, cmd), (comp, uncomp), (disp, disp), theta_true_ns=THETA,
                        theta_est_ns=(THETA, THETA), playout_latency_ns=L)  # fmt: skip
    summary = summarise_demo(scores)["overall"]
    assert summary["never_reached_transition"] == ["m0"]
    assert summary["compensation_error_cm"]["compensated"]["after_transition"] is None
    assert summary["compensation_error_cm"]["compensated"]["including_transition"] == pytest.approx(1.0)
    assert summary["compensation_error_cm"]["uncompensated"]["including_transition"] == pytest.approx(3.0)


def test_the_last_L_without_a_command_is_left_out() -> None:
    """Ticks whose comparison instant lies after the last command sent do not count, whatever they hold."""
    cmd = commands(duration_s=6.5)
    seg = (SessionSegment("m0", "BottleTable", 1.0, 2.0, 6.4, 6.5),)
    garbage = lambda s: np.where(s > 6.5, 1000.0, 0.5)  # noqa: E731
    comp = executed(L, extra_cm=garbage, beta_at_s=3.0)
    s, e = reference_errors_cm(comp, cmd, THETA + L)
    assert np.all(np.isnan(e[s > 6.5 + 1e-9]))
    disp = DisplayStream(np.array([T0 + 3 * 10**9]), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1, bool))
    (m,) = score_demo(seg, (cmd, cmd), (comp, comp), (disp, disp), theta_true_ns=THETA,
                      theta_est_ns=(THETA, THETA), playout_latency_ns=L)  # fmt: skip
    assert m.compensation_cm["compensated"]["including_transition"] == pytest.approx(0.5, rel=1e-9)


def test_sync_error_uses_the_shown_hands_and_the_command_in_force() -> None:
    cmd = commands()
    # display halfway between two commands: the command in force is the earlier one (not an interpolation)
    t_disp = T0 + np.array([3_000_000_000 + 5_000_000, 4_000_000_000, 5_000_000_000, 20_000_000_000])
    in_force = cmd.in_force_at(t_disp)
    np.testing.assert_allclose(in_force[0, LX], V * 3.0)
    off = np.array([0.03, 0.0, 0.04])  # |off| = 5 cm
    lh = in_force[:, [CHANNEL_INDEX[n] for n in LEFT_HAND]] + off
    rh = in_force[:, [CHANNEL_INDEX[n] for n in RIGHT_HAND]] - off
    disp = DisplayStream(t_disp, np.nan_to_num(lh), np.nan_to_num(rh), np.array([False, True, False, False]))
    s, e = display_errors_cm(disp, cmd)
    np.testing.assert_allclose(e[:3], 5.0, rtol=1e-9)
    assert np.isnan(e[3])  # after the last command: left out
    comp = executed(L, beta_at_s=3.5)
    (m,) = score_demo(SEG, (cmd, cmd), (comp, comp), (disp, disp), theta_true_ns=THETA,
                      theta_est_ns=(THETA, THETA), playout_latency_ns=L)  # fmt: skip
    assert m.sync_cm["compensated"]["including_transition"] == pytest.approx(5.0)  # the freeze counts
    assert m.display_events["compensated"] == 3


@settings(max_examples=25, deadline=None)
@given(theta_s=st.floats(-50.0, 50.0), lag_ms=st.integers(0, 1500))
def test_figures_do_not_depend_on_the_clock_offset(theta_s: float, lag_ms: int) -> None:
    """Moving the robot clock by theta (and telling the scorer) changes nothing: the error is V * lag."""
    theta = int(theta_s * 1e9)
    cmd = commands()
    comp = executed(L, theta=theta, beta_at_s=2.5)
    uncomp = executed(-lag_ms * 1_000_000, theta=theta)
    disp = DisplayStream(np.array([T0 + 3 * 10**9]), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1, bool))
    (m,) = score_demo(SEG, (cmd, cmd), (comp, uncomp), (disp, disp), theta_true_ns=theta,
                      theta_est_ns=(theta, theta), playout_latency_ns=L)  # fmt: skip
    assert m.compensation_cm["compensated"]["after_transition"] == pytest.approx(0.0, abs=1e-6)
    assert m.compensation_cm["uncompensated"]["after_transition"] == pytest.approx(100 * V * lag_ms / 1000, abs=1e-6)


def _record(path, *, shift_ns: int, beta_at_s: float | None, latency_ns: int | None) -> None:
    """A recording as the operator station writes it, for the hand-made case above."""
    from shared.session_recorder import SessionRecorder

    cmd = commands()
    ex = executed(shift_ns, beta_at_s=beta_at_s)
    with SessionRecorder(path) as rec:
        seg = SEG[0]
        rec.write("/session", T0, {"theta_true_ns": THETA, "motions": ["m0"], "segments": [
            {"name": seg.name, "task": seg.task, "t_start_s": seg.t_start_s, "t_end_s": seg.t_end_s,
             "motion_start_s": seg.t_motion_start_s, "motion_end_s": seg.t_motion_end_s}]})  # fmt: skip
        rec.write("/source_start", T0, {"t0_operator_ns": T0})
        rec.write("/announce", T0, {"playout_latency_ns": latency_ns, "playout_effective_seq": 0})
        rec.write("/clock", T0, {"theta_ns": THETA + 2_000_000, "theta_std_ns": 1, "converged": True, "t_robot_ns": 0})
        for i, (t, v) in enumerate(zip(cmd.t_operator_ns, cmd.values)):
            rec.write("/command", int(t), {"seq": i, "t_operator_ns": int(t), "values": v})
        for i, (t, r, b) in enumerate(zip(ex.t_robot_ns, ex.reference, ex.blend_weight)):
            rec.write("/telemetry", int(t) + THETA + 750_000_000, {"seq": i, "t_robot_ns": int(t),
                      "t_arrival_ns": int(t) + THETA + 750_000_000, "reference": r, "info": {"blend_weight": float(b)}})  # fmt: skip
        # frames show the executed reference exactly, at capture + L (operator clock)
        for t, r in list(zip(ex.t_robot_ns, ex.reference))[::3]:
            t_disp = int(t) + THETA + (latency_ns or L)
            rec.write("/display", t_disp, {"t_display_ns": t_disp, "camera": "head", "kind": "frame",
                                           "latency_ns": latency_ns or L, "state": {
                                               "l_hand": r[[CHANNEL_INDEX[n] for n in LEFT_HAND]],
                                               "r_hand": r[[CHANNEL_INDEX[n] for n in RIGHT_HAND]]}})  # fmt: skip


def test_report_from_recordings_matches_the_analytic_case(tmp_path) -> None:
    """Recording -> load_run -> build_report gives the same figures as the analytic case: a perfect lead of L
    scores 0 in both figures; a lag of 800 ms scores V * 0.8 s in the compensation error."""
    from lab.report import build_report, load_run
    from shared.session_recorder import read_session

    _record(tmp_path / "c.mcap", shift_ns=L, beta_at_s=2.5, latency_ns=L)
    _record(tmp_path / "u.mcap", shift_ns=-800_000_000, beta_at_s=None, latency_ns=L)
    comp = load_run("compensated", read_session(tmp_path / "c.mcap"))
    uncomp = load_run("uncompensated", read_session(tmp_path / "u.mcap"))
    assert comp.playout_latency_ns == L and comp.theta_est_ns - comp.theta_true_ns == 2_000_000
    rep = build_report(comp, uncomp)
    ce, se = rep["compensation_error_cm"], rep["sync_error_cm"]
    assert ce["compensated"]["after_transition"] == pytest.approx(0.0, abs=1e-9)
    assert ce["uncompensated"]["after_transition"] == pytest.approx(4.0, rel=1e-9)
    # shown at capture + L: the compensated frames show the operator's present (up to the 10 ms command step)
    assert se["compensated"]["after_transition"] < 100 * V * 0.0101
    # the uncompensated frames show the command of L + 0.8 s ago
    assert se["uncompensated"]["after_transition"] == pytest.approx(100 * V * (0.8 + L * 1e-9), abs=100 * V * 0.0101)
    assert rep["runs"]["compensated"]["clock"]["error_final_ms"] == pytest.approx(2.0)
    assert rep["targets"]["compensation_after_le_1cm"] and rep["targets"]["compensation_ratio"] is None
