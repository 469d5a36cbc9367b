"""The prescient policy in the real robot station process, through the emulator (paper profile), with the
operator station replaying a session: the robot estimates theta, compensates once L is announced, and the
executed references lead the operator's commands by L."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("placo")


@pytest.mark.slow
def test_prescient_robot_station_through_the_emulator(tmp_path) -> None:
    from operator_station.humans.presets import generate_dataset
    from lab.experiments.compensation import CompensationExperimentConfig, train_library
    from lab.experiments.online import run_online
    from lab.experiments.scoring import score_motions
    from lab.experiments.session import build_session

    cfg = CompensationExperimentConfig()
    ds = generate_dataset("multiple-tasks", 0, tasks=("BottleTable",))
    lib = train_library(ds.train, cfg.policy)
    lib.save(str(tmp_path / "library.npz"))
    session = build_session([ds.test[0]], lead_in_s=8.0)
    r = run_online(session, tmp_path, policy="prescient", library_path=tmp_path / "library.npz", profile="paper", seed=3,
                   theta_true_s=3.2, playout_latency_ms=750.0)  # fmt: skip
    run = r.run
    # telemetry of every tick reached the operator (some loss through the emulator is fine); the robot held at
    # least half its 100 Hz (late ticks on a loaded machine skip periods: the robot bench judges the rate)
    ticks = int(r.robot_stats["ticks"])
    assert ticks > 0.5 * session.t_s[-1] * 100, r.robot_stats
    assert r.n_telemetry > 0.7 * ticks, (r.n_telemetry, ticks)
    # the robot's own offset estimate: window mean of four-timestamp exchanges, unbiased on this profile
    assert r.theta_est_ns is not None and abs(r.theta_est_ns * 1e-9 - 3.2) < 0.03
    comp = [i for i in run.info if int(i.get("compensated", 0))]
    assert comp, "the robot never compensated"
    # eq. 4 published every tick: horizon = tau_f + tau_b_hat, tau_b_hat = L, tau_f around the forward delay
    h = np.array([i["horizon_s"] for i in comp])
    tf = np.array([i["tau_f_s"] for i in comp])
    np.testing.assert_allclose(h, tf + 0.75, atol=1e-6)
    assert 0.5 < float(np.median(tf)) < 1.1
    assert run.blend_weight.max() >= 0.95
    (m,) = score_motions(session, run, run, playout_latency_ns=750_000_000)
    assert m.reached_after
    # after the transition the reference leads the operator by L within a few centimetres (the fast mode gives
    # about 1.3 cm on this motion), far from what the same motion lags over the round trip
    assert m.comp_after["hands"] < 3.5
