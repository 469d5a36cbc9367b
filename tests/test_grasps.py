"""Grasps that hold (real MuJoCo and PlaCo): the operator's own motions, played straight into the robot station.

The first test motions of BottleTable, PickBoxMid and PlaceBoxTable (Multiple Tasks, seed 0: the demo's three)
are one session with rests, its plan setting the scene up before each; every sample goes to
:meth:`robot_station.station.RobotStation.tick` as a command arriving at once (no delay), so what is checked is
the grasp rules of :mod:`robot_station.simulation` with the operator's motion: the bottle is grasped, lifted and
put down standing; the box is picked up and held to the end; the placing motion's box starts held, is put down
at its goal and let go.
"""

from __future__ import annotations

import numpy as np
import pytest

MOTIONS = ("BottleTable_test_000", "PickBoxMid_test_000", "PlaceBoxTable_test_000")


@pytest.fixture(scope="module")
def played():
    try:
        from operator_station.humans.presets import generate_dataset
    except ImportError:
        from operator_station.inputs.presets import generate_dataset
    from lab.experiments.session import build_session
    from robot_station.policy import IncomingCommand
    from robot_station.session_plan import plan_from_segments
    from robot_station.station import RobotStation, StationConfig

    test = {t.name: t for t in generate_dataset("multiple-tasks", 0).test}
    motions = [test[n] for n in MOTIONS]
    session = build_session(motions, rest_s=5.0, bridge_s=2.5, lead_in_s=3.0)
    plan = plan_from_segments(session.segments, {m.name: m.meta.get("goal_m") for m in motions})
    st = RobotStation(StationConfig(cameras=(), telemetry=False, session_plan=plan))
    keys = ("bottle_x_m", "bottle_y_m", "bottle_z_m", "bottle_tilt_deg", "box_x_m", "box_y_m", "box_z_m", "box_tilt_deg",
            "grasped", "bottle_grasped")  # fmt: skip
    rows = []
    for k in range(session.t_s.shape[0]):
        now = k * 10_000_000
        res = st.tick(now, [IncomingCommand(k, now, session.values[k].copy(), now, "run")])
        rows.append([float(res.info[key]) for key in keys])
    return session, {m.name: m.meta["goal_m"] for m in motions}, dict(zip(keys, np.array(rows).T))


def _window(session, name):
    s = next(s for s in session.segments if s.name == name)
    return slice(int(round(s.t_start_s * 100)), int(round(s.t_end_s * 100)) + 1)


def test_the_bottle_is_grasped_lifted_and_put_down_standing(played):
    session, _, r = played
    w = _window(session, MOTIONS[0])
    z, tilt = r["bottle_z_m"][w], r["bottle_tilt_deg"][w]
    xy = np.stack([r["bottle_x_m"][w], r["bottle_y_m"][w]], axis=1)
    assert r["bottle_grasped"][w].max() == 1 and r["bottle_grasped"][w][-1] == 0, "grasped, then let go"
    assert z.max() - z[0] >= 0.03, f"lifted only {100 * (z.max() - z[0]):.1f} cm"
    assert tilt[-1] < 5.0 and abs(z[-1] - z[0]) < 0.005, "standing on the table again"
    assert np.linalg.norm(xy[-1] - xy[0]) < 0.03


def test_the_box_is_picked_up_and_held_to_the_motions_end(played):
    session, _, r = played
    w = _window(session, MOTIONS[1])
    z = r["box_z_m"][w]
    assert r["grasped"][w][-1] == 1
    assert z[-1] - z[0] >= 0.05, f"lifted only {100 * (z[-1] - z[0]):.1f} cm"
    assert r["box_tilt_deg"][w][-1] < 10.0


def test_the_placing_motions_box_starts_held_and_is_put_down_at_its_goal(played):
    session, goals, r = played
    w = _window(session, MOTIONS[2])
    assert r["grasped"][w][0] == 1 and r["grasped"][w][-1] == 0
    end = np.array([r["box_x_m"][w][-1], r["box_y_m"][w][-1]])
    assert np.linalg.norm(end - np.asarray(goals[MOTIONS[2]][:2])) < 0.04, end
    assert r["box_tilt_deg"][w][-1] < 5.0
