"""The CI subset of the fault campaign (``teleop bench faults --ci``): robot station (with its two cameras),
emulator (paper profile) and operator station (video jitter buffer, session recording) as real processes on
loopback; a 2 s outage, a flood of malformed messages and a robot station restart. Nothing crashes, nothing
malformed is executed, the outage ends in a safe stop within the documented bound and the robot runs again after
every fault; the outage froze the operator's video for about its length, and the per-window video figures taken
from the operator's recording agree with its jitter buffer's own counters over the whole run."""

from __future__ import annotations

from pathlib import Path

import pytest

from lab.bench_faults import CI_SUBSET, FaultCampaignConfig, run_campaign


@pytest.mark.slow
def test_ci_fault_subset(tmp_path: Path) -> None:
    fig = run_campaign(FaultCampaignConfig(faults=CI_SUBSET, settle_s=3.0), tmp_path, log=lambda s: None,
                       progress=False)  # fmt: skip
    assert fig["crashes"] == 0, fig["crashed"]
    assert fig["bad_commands_executed"] == 0
    assert fig["robot_ticks_observed"] > 1000 and fig["stats_complete"]
    by = {r["fault"]: r for r in fig["faults"]}

    out = by["outage_2s"]
    # the link is cut at the fault's start; commands already in flight (paper profile: Normal(750, 100) ms)
    # still arrive, then the watchdog fires period + 200 ms after the last one and the deadman continues
    # 0.5 s: the safe stop comes between 0.75 - 0.4 + 0.71 s and 0.75 + 0.5 + 0.71 s (+ ticks and scheduling)
    assert out["time_to_safe_stop_ms"] is not None, out
    assert 1050 <= out["time_to_safe_stop_ms"] <= 2300, out
    # the deadman's 0.5 s continuation between the decision and the stop; both ticks are stamped on arrival at
    # the probe, which with the cameras running on 2 cores can lag a tick by tens of ms (469 ms seen once)
    assert out["time_to_stop_decision_ms"] <= out["time_to_safe_stop_ms"] - 440
    assert "continuing" in out["modes"] and "stopped" in out["modes"]
    assert out["time_to_resume_s"] is not None and out["time_to_resume_s"] < 2.5, out
    assert out["longest_freeze_s"] >= 1.8  # the operator saw the telemetry freeze for the outage
    assert any(e.get("mode") == "stopped" for e in out["operator_saw"]), out["operator_saw"]
    # nothing captured in the 2 s reaches the operator: the screen keeps the last frame about that long
    assert out["video_longest_freeze_s"] >= 1.5, out["video"]
    assert any(e.get("video") == "frozen" and e["for_s"] >= 1.5 for e in out["operator_saw"]), out["operator_saw"]
    assert 0.0 <= out["late_dropped_fraction"] <= 1.0 and out["frames_lost"] >= 0

    # the recording-based figures against the jitter buffer's final counters (operator process 1: whole run)
    (chk,) = fig["video_check"]
    rec, buf = chk["from_recording"], chk["jitter_buffer"]
    assert rec["received"] == buf["received"] > 100, chk
    for k in ("lost", "duplicates", "freezes", "unscheduled_dropped"):
        assert rec[k] == buf[k], (k, chk)
    # frames newer than the last one shown were queued or dropped when the operator stopped: the recording
    # cannot tell which
    assert rec["dropped"] <= buf["dropped"] <= rec["dropped"] + rec["unresolved_at_end"], chk
    assert abs(rec["longest_freeze_ms"] - buf["longest_freeze_ms"]) < 50.0, chk

    g = by["garbage_flood"]
    # the robot never stopped for the garbage (a bridged continuation of a late tick on a loaded machine is no stop)
    assert "running" in g["modes"] and not {"stopping", "stopped"} & set(g["modes"]), g
    n_command_garbage = 5 * 2000 // 8  # five of the eight kinds go to the command key
    assert sum(fig["commands_rejected"].values()) >= n_command_garbage, fig["commands_rejected"]

    rr = by["robot_restart"]
    # a restarted robot executes the operator's commands only once an operator announcement naming the new
    # robot process has come back (so that nothing recorded before the restart can be replayed into it): one
    # round trip of the paper profile (1.5 s) more than when it executed whatever arrived
    assert rr["time_to_resume_s"] is not None and rr["time_to_resume_s"] < 2.5 + 1.5, rr
    assert any(e.get("presence") in ("stopped", "silent") for e in rr["operator_saw"]), rr["operator_saw"]
