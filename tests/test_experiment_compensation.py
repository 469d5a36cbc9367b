"""The compensation experiment's scoring against analytic cases, and a small end-to-end run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lab.experiments.scoring import score_motions, summarise
from lab.experiments.session import Session, SessionSegment, build_session
from lab.experiments.simulated_link import SimulatedRun
from shared.channels import CHANNEL_INDEX, CHANNEL_NAMES, N_CHANNELS
from shared.trajectory import Trajectory

MS = 1_000_000
T0_OP = 10**12
THETA = 3_200 * MS
L = 750 * MS


def _session() -> Session:
    t = np.arange(0, 20, 0.01)
    v = np.zeros((t.shape[0], N_CHANNELS))
    v[:, CHANNEL_INDEX["waist_z"]] = 0.6
    # right hand: a 10 cm sinusoid in x from 5 s to 15 s; left hand still
    ph = np.clip((t - 5.0) / 10.0, 0, 1)
    v[:, CHANNEL_INDEX["r_hand_x"]] = 0.2 + 0.1 * np.sin(2 * np.pi * ph)
    seg = SessionSegment("m", "Task", 4.0, 5.0, 15.0, 16.0)
    return Session(t, v, CHANNEL_NAMES, (seg,))


def _run(session: Session, shift_s: float, theta_est_ns: int, latency_ns: int | None, beta_from_s: float = 0.0) -> SimulatedRun:
    """A run whose reference at robot time t is the operator's command at operator time t + theta_true + shift."""
    ticks = T0_OP - THETA + np.arange(0, 2200) * 10 * MS
    s = (ticks + THETA - T0_OP) * 1e-9 + shift_s
    ex = session.at(np.clip(s, 0, session.t_s[-1]))
    beta = np.where(s - shift_s >= beta_from_s, 1.0, 0.0)
    info = [{"fallback_reason": "" if b else "not_recognized"} for b in beta]
    return SimulatedRun(ticks, ex, beta, info, THETA, theta_est_ns, latency_ns, T0_OP)


def _rms_shift(session: Session, lag_s: float, a: float, b: float) -> float:
    """Independent: RMS over [a, b] of the right-hand distance between x(s) and x(s - lag), halved (two hands)."""
    s = np.arange(a, b, 0.001)
    j = CHANNEL_INDEX["r_hand_x"]
    d = np.abs(np.interp(s, session.t_s, session.values[:, j]) - np.interp(s - lag_s, session.t_s, session.values[:, j]))
    return float(np.sqrt(np.mean((0.5 * d * 100) ** 2)))


def test_perfect_compensation_scores_zero_and_a_lag_scores_the_analytic_value() -> None:
    sess = _session()
    comp = _run(sess, 0.75, THETA, L)  # executes the operator's command L ahead: perfect
    uncomp = _run(sess, -0.75, THETA, None)  # executes what was sent tau_f = 0.75 s ago
    (m,) = score_motions(sess, comp, uncomp, playout_latency_ns=L)
    assert m.reached_after and m.t_after_s == pytest.approx(5.0, abs=0.011)
    assert m.comp_incl["hands"] == pytest.approx(0.0, abs=1e-9)
    assert m.sync_comp_incl["hands"] == pytest.approx(0.0, abs=1e-9)
    assert m.uncomp_incl["hands"] == pytest.approx(_rms_shift(sess, 0.75, 5.0, 15.0), rel=0.02)
    # what the operator sees of the uncompensated run lags by the whole round trip
    assert m.sync_uncomp_incl["hands"] == pytest.approx(_rms_shift(sess, 1.5, 5.0, 15.0), rel=0.02)
    s = summarise([m])
    assert s["compensation_error_cm"]["compensated"]["after_transition"] == pytest.approx(0.0, abs=1e-9)


def test_a_theta_error_shows_in_the_compensation_error_but_not_in_the_sync_error() -> None:
    sess = _session()
    theta_est = THETA + 50 * MS
    # the robot executes its (perfect) prediction for operator time t + theta_est + L
    comp = _run(sess, 0.75 + 0.05, theta_est, L)
    uncomp = _run(sess, -0.75, theta_est, None)
    (m,) = score_motions(sess, comp, uncomp, playout_latency_ns=L)
    assert m.sync_comp_incl["hands"] == pytest.approx(0.0, abs=1e-9)
    assert m.comp_incl["hands"] == pytest.approx(_rms_shift(sess, 0.05, 5.0, 15.0), rel=0.03)


def test_after_window_starts_where_the_blend_reaches_095_and_applies_to_both_runs() -> None:
    sess = _session()
    comp = _run(sess, 0.75, THETA, L, beta_from_s=8.0)
    uncomp = _run(sess, -0.75, THETA, None)
    (m,) = score_motions(sess, comp, uncomp, playout_latency_ns=L)
    assert m.t_after_s == pytest.approx(8.75, abs=0.011)  # operator time of the tick where beta reached 0.95
    assert m.uncomp_after["hands"] == pytest.approx(_rms_shift(sess, 0.75, 8.75, 15.0), rel=0.02)
    never = _run(sess, 0.75, THETA, L, beta_from_s=1e9)
    (m2,) = score_motions(sess, never, uncomp, playout_latency_ns=L)
    assert not m2.reached_after and np.isnan(m2.comp_after["hands"])
    assert summarise([m2])["n_never_reached_transition"] == 1


def test_session_concatenates_with_rest_and_keeps_each_recording() -> None:
    t = np.arange(0, 3, 0.01)
    a = np.tile(np.linspace(0, 1, N_CHANNELS), (t.shape[0], 1))
    b = a + 0.05
    ta = Trajectory(t, a, CHANNEL_NAMES, task="A", name="a", meta={"motion_start_s": 0.5, "motion_end_s": 2.5})
    tb = Trajectory(t, b, CHANNEL_NAMES, task="B", name="b")
    s = build_session([ta, tb], rest_s=4.0, bridge_s=2.0, lead_in_s=1.0)
    sa, sb = s.segments
    assert sa.t_motion_start_s == pytest.approx(1.5) and sa.t_motion_end_s == pytest.approx(3.5)
    assert sb.t_start_s == pytest.approx(sa.t_end_s + 4.0 + 0.01)
    np.testing.assert_allclose(s.at(np.array([sb.t_start_s]))[0], b[0], atol=1e-12)
    # the bridge is continuous and never faster than a 5 cm min-jerk move in 2 s (peak 1.875 * 0.05 / 2 m/s)
    v = np.abs(np.diff(s.values, axis=0)).max(axis=1) / 0.01
    assert v.max() <= 1.875 * 0.05 / 2.0 + 1e-9 + np.abs(np.diff(a, axis=0)).max() / 0.01


@pytest.mark.slow
def test_fast_mode_end_to_end_on_two_motions(tmp_path) -> None:
    from lab.experiments.compensation import CompensationExperimentConfig, run_experiment

    cfg = CompensationExperimentConfig(seeds=(0,), max_motions=2, sweep_rtts_s=(0.0, 1.5), sweep_presets=("goals",))
    res = run_experiment(cfg, tmp_path, sweep=True)
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["n_motions"] == 2
    for k in ("compensation_error_cm", "sync_error_cm"):
        for run in ("compensated", "uncompensated"):
            assert set(saved[k][run]) == {"including_transition", "after_transition"}
    assert (tmp_path / "fig7_delay_sweep.png").stat().st_size > 10_000
    assert (tmp_path / "table_s2.csv").read_text().startswith("scenario,reference")
    # with no delay, compensation has nothing to compensate: both runs execute (nearly) the same thing
    z = saved["fig7"]["goals"]["0"]["right_hand_cm"]
    assert z["uncompensated"]["including_transition"] < 0.5
    assert res["max_executed_hand_speed_m_s"] <= np.sqrt(3) * cfg.policy.limits.v_max.max() + 1e-9


def test_cli_help_explains_units(capsys) -> None:
    from lab.experiment_compensation import main

    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "[s]" in out and "cm" in out
