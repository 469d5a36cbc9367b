"""The session plan and its follower (pure): when the robot's scene is set up for each motion."""

from __future__ import annotations

import pytest

from robot_station.session_plan import PlanFollower, PlannedMotion, SessionPlan, load_session_plan, plan_from_segments
from shared.errors import ConfigError

S = 1_000_000_000


def _plan(lead_s: float = 0.5) -> SessionPlan:
    return SessionPlan((PlannedMotion("a", "BottleTable", (0.27, -0.11, 0.60), 8.0, 8.5, 11.0, 12.0),
                        PlannedMotion("b", "PickBoxMid", (0.27, 0.0, 0.49), 17.0, 17.4, 21.0, 22.0),
                        PlannedMotion("c", "PlaceBoxTable", (0.34, 0.0, 0.56), 27.0, 27.2, 30.0, 31.0)),
                       reset_lead_s=lead_s)  # fmt: skip


def test_a_reset_is_due_once_when_the_executed_time_passes_the_rest_before_each_motion():
    f = PlanFollower(_plan(0.5))
    t0 = 1234 * S
    f.on_command(t0 + 10_000_000, "run")
    f.on_command(t0, "run")  # reordered: the earliest stamp is the session's start
    due = {}
    for k in range(0, 3000):  # 30 s executed at 100 Hz
        for i in f.update(t0 + k * 10_000_000):
            due[i] = k * 0.01
    assert sorted(due) == [0, 1, 2]
    assert due[0] == pytest.approx(7.5, abs=0.011) and due[1] == pytest.approx(16.5, abs=0.011) and due[2] == pytest.approx(26.5, abs=0.011)


def test_a_jump_of_the_executed_time_over_two_resets_reports_both_in_order():
    f = PlanFollower(_plan())
    f.on_command(0, "run")
    assert f.update(5 * S) == []
    assert f.update(40 * S) == [0, 1, 2]
    assert f.update(41 * S) == []


def test_a_new_operator_run_starts_the_session_again():
    f = PlanFollower(_plan())
    f.on_command(0, "r1")
    f.update(20 * S)
    assert f.current == 1
    f.on_command(100 * S, "r2")
    assert f.current == -1 and f.t0_operator_ns == 100 * S
    assert f.update(110 * S) == [0]
    assert f.update(116.4 * S) == []
    assert f.update(117 * S) == [1]


def test_no_reset_before_any_command():
    f = PlanFollower(_plan())
    assert f.update(50 * S) == [] and f.current == -1


def test_the_plan_round_trips_through_its_json_file(tmp_path):
    p = _plan(0.7)
    p.write(tmp_path / "plan.json")
    assert load_session_plan(tmp_path / "plan.json") == p


@pytest.mark.parametrize("bad", [
    {"motions": []},
    {"motions": [{"name": "a", "task": "NoSuchTask", "t_start_s": 0, "t_motion_start_s": 0, "t_motion_end_s": 1, "t_end_s": 1}]},
    {"motions": [{"name": "a", "task": "BottleTable", "t_start_s": 2, "t_motion_start_s": 1, "t_motion_end_s": 3, "t_end_s": 4}]},
    {"motions": [{"name": "a", "task": "BottleTable"}]},
    {"version": 99, "motions": []},
])  # fmt: skip
def test_a_bad_plan_is_refused_with_a_config_error(tmp_path, bad):
    import json

    (tmp_path / "p.json").write_text(json.dumps(bad))
    with pytest.raises(ConfigError):
        load_session_plan(tmp_path / "p.json")


def test_motions_without_a_rest_between_them_are_refused():
    with pytest.raises(ConfigError, match="rest"):
        SessionPlan((PlannedMotion("a", "BottleTable", (0.27, -0.11, 0.6), 0, 1, 2, 3),
                     PlannedMotion("b", "PickBoxMid", (0.27, 0, 0.49), 2.8, 4, 5, 6)))  # fmt: skip


def test_a_plan_from_session_segments_keeps_their_times_and_goals():
    from lab.experiments.session import SessionSegment

    segs = [SessionSegment("a", "BottleTable", 1.0, 1.5, 3.0, 4.0), SessionSegment("b", "PickBoxLow", 9.0, 9.2, 11.0, 12.0)]
    p = plan_from_segments(segs, {"a": (0.25, -0.2, 0.6), "b": None})
    assert p.motions[0].goal_m == (0.25, -0.2, 0.6) and p.motions[1].goal_m == (0.27, 0.0, 0.42)
    assert (p.motions[1].t_start_s, p.motions[1].t_motion_start_s, p.motions[1].t_end_s) == (9.0, 9.2, 12.0)
