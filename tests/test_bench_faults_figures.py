"""Per-fault figures of the campaign (lab/bench_faults.py fault_figures) on hand-made tick streams."""

from __future__ import annotations

import numpy as np
import pytest

from lab.bench_faults import FaultCampaignConfig, fault_figures
from shared.errors import ConfigError

S = 1_000_000_000


def _ticks(n_s: float) -> np.ndarray:
    return np.arange(int(n_s * 100)) * (S // 100)


def test_stop_resume_and_compensation_times() -> None:
    t = _ticks(10.0)
    # fault 2..4 s; running, then continuing 3.0-3.5, stopped 3.5-4.5, resuming 4.5-5, running after
    modes = np.where(t < 3.0 * S, "running", np.where(t < 3.5 * S, "continuing", np.where(
        t < 4.5 * S, "stopped", np.where(t < 5.0 * S, "resuming", "running"))))  # fmt: skip
    # blend back at 1 from 6.5 s; a motion recognised from 6.0 s; "rest" until 5.5, "not_recognized" until 6.0,
    # the sigmoid transition ("") from 6.0
    blend = np.where(t >= 6.5 * S, 1.0, 0.0)
    tasks = np.where(t >= 6.0 * S, "BottleTable", "")
    reasons = np.where(t < 5.5 * S, "rest", np.where(t < 6.0 * S, "not_recognized", ""))
    f = fault_figures(t, list(modes), blend, 2 * S, 4 * S, 10 * S, np.arange(0, 10 * S, S // 10),
                      tasks=list(tasks), reasons=list(reasons))  # fmt: skip
    assert f["time_to_stop_decision_ms"] == pytest.approx(1000.0)
    assert f["time_to_safe_stop_ms"] == pytest.approx(1500.0)
    assert f["time_to_resume_s"] == pytest.approx(1.0)
    assert f["time_to_resume_compensation_s"] == pytest.approx(2.5)
    assert f["time_to_recognition_s"] == pytest.approx(2.0)
    # running ticks between the fault's end (4 s) and compensating again (6.5 s): 5.0-5.5 rest, 5.5-6.0 not
    # recognised, 6.0-6.5 compensating (the transition); 4.0-5.0 were stopped or resuming
    assert f["fallback_ticks_after_fault"] == {"compensating": 50, "not_recognized": 50, "rest": 50}
    assert f["longest_freeze_s"] == pytest.approx(0.1)


def test_novel_motion_never_compensates() -> None:
    t = _ticks(8.0)
    modes = ["running"] * t.size
    f = fault_figures(t, modes, np.zeros(t.size), 1 * S, 2 * S, 8 * S, t.copy(),
                      tasks=["BottleTable"] * t.size, reasons=["novelty"] * t.size)  # fmt: skip
    assert f["time_to_resume_compensation_s"] is None
    assert f["time_to_recognition_s"] == pytest.approx(0.0)
    assert f["fallback_ticks_after_fault"] == {"novelty": 600}
    assert "fallback_ticks_after_fault" not in fault_figures(t, modes, np.zeros(t.size), 1 * S, 2 * S, 8 * S, t.copy())


def test_operator_rest_must_outlast_the_end_of_motion_rule() -> None:
    with pytest.raises(ConfigError, match="end-of-motion"):
        FaultCampaignConfig(operator_rest_s=2.0)
    assert FaultCampaignConfig().operator_rest_s > 2.0 and FaultCampaignConfig().cameras
