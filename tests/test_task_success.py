"""Task success figures (pure) on hand-made object and hand trajectories with known outcomes."""

from __future__ import annotations

import numpy as np
import pytest

from lab.experiments.task_success import ObjectTrack, score_tasks, summarise_tasks, track_from_ticks
from robot_station.session_plan import PlannedMotion, SessionPlan
from robot_station.session_scene import motion_layouts

DT = 0.01
PLAN = SessionPlan((PlannedMotion("bottle", "BottleTable", (0.27, -0.11, 0.60), 1.0, 2.0, 6.0, 7.0),
                    PlannedMotion("pick", "PickBoxMid", (0.27, 0.0, 0.49), 10.0, 11.0, 15.0, 16.0),
                    PlannedMotion("place", "PlaceBoxTable", (0.34, 0.0, 0.56), 20.0, 21.0, 25.0, 26.0)))  # fmt: skip
LAY = motion_layouts(PLAN)
BOTTLE0 = np.array(LAY[0].bottle.position_m)
BOX0 = np.array(LAY[1].box.position_m)
CARRY = np.array([0.17, 0.0, 0.64])
PARK = np.array([-0.45, 0.55, 0.06])


def _ramp(t, t0, t1):
    return np.clip((t - t0) / (t1 - t0), 0.0, 1.0)[:, None]


def _track(*, bottle_end_dxy=(0.0, 0.0), bottle_end_tilt=0.0, bottle_onset_dx=0.0, drop_box=False,
           place_end=(0.34, 0.0, 0.56), lift_box_m=0.10):  # fmt: skip
    """A session in which the hands do every task: the bottle is lifted 6 cm and put back, the box picked and
    lifted to the chest, then carried and put down at ``place_end``."""
    t = np.arange(0.0, 27.0, DT)
    n = t.size
    rest_l, rest_r = np.array([0.14, 0.16, 0.56]), np.array([0.14, -0.16, 0.56])
    lh, rh = np.tile(rest_l, (n, 1)), np.tile(rest_r, (n, 1))
    bottle = np.tile(BOTTLE0 + [bottle_onset_dx, 0, 0], (n, 1))
    btilt, bheld = np.zeros(n), np.zeros(n, bool)
    grasp = BOTTLE0 - [0.03, 0.01, 0.0]
    # bottle motion: reach (2-3 s), lift 6 cm (3-4 s), put down (4-5 s), let go and return (5-6 s)
    rh += _ramp(t, 2, 3) * (grasp - rest_r) - _ramp(t, 5, 6) * (grasp - rest_r)
    up = (_ramp(t, 3, 4) - _ramp(t, 4, 5)) * [0, 0, 0.06]
    end = BOTTLE0 + [*bottle_end_dxy, 0]
    moved = BOTTLE0 + [bottle_onset_dx, 0, 0] + _ramp(t, 3, 5) * (end - BOTTLE0 - [bottle_onset_dx, 0, 0]) + up
    w = (t >= 3) & (t <= 5)
    bottle[t >= 3] = moved[t >= 3]
    bheld[w] = True
    btilt[t >= 5] = bottle_end_tilt
    bottle[t >= 10] = [-0.45, -0.55, 0.1]
    # box: parked, then on its stand (reset at 10 s), picked at 12 s and lifted to the chest by 14 s
    box = np.tile(PARK, (n, 1))
    boxheld = np.zeros(n, bool)
    box[t >= 10] = BOX0
    side = np.array([0, 0.115, 0])
    for h, s in ((lh, side), (rh, -side)):
        h[(t >= 12) & (t < 20)] = (BOX0 + s)
    lift = BOX0 + _ramp(t, 12.5, 14) * [0, 0, lift_box_m]
    box[t >= 12.5] = lift[t >= 12.5]
    boxheld[(t >= 12) & (t < (15.5 if drop_box else 20))] = True
    if drop_box:
        box[t >= 15.5] = BOX0
    # place: held at the chest from 20 s, carried to place_end by 24 s, let go at 24.5 s
    place = CARRY + _ramp(t, 21.5, 24) * (np.asarray(place_end) - CARRY)
    box[t >= 20] = place[t >= 20]
    lh[t >= 20] = place[t >= 20] + side
    rh[t >= 20] = place[t >= 20] - side
    boxheld[(t >= 20) & (t < 24.5)] = True
    return ObjectTrack(np.round(t * 1e9).astype(np.int64) + 5 * 10**9, t, lh, rh,
                       {"bottle": (bottle, btilt, bheld), "box": (box, np.zeros(n), boxheld)})  # fmt: skip


REF = {"bottle": tuple(BOTTLE0), "place": (0.34, 0.0, 0.56)}


def test_every_task_done_succeeds_with_its_figures():
    r = {x.motion: x for x in score_tasks(PLAN, _track(), REF)}
    assert all(x.scored and x.object_in_place_at_onset and x.reached and x.grasped and x.task_success for x in r.values())
    assert r["bottle"].lifted_cm == pytest.approx(6.0, abs=0.1)
    assert r["pick"].lifted_cm == pytest.approx(10.0, abs=0.1) and r["pick"].held_at_end
    assert r["place"].placed_error_cm == pytest.approx(0.0, abs=1e-6) and r["pick"].placed_error_cm is None
    s = summarise_tasks(list(r.values()))
    assert s["task_success"] == 3 and s["per_task"]["PickBoxMid"]["task_success"] == 1


def test_a_bottle_left_lying_or_too_far_fails_and_says_why_and_when():
    r = score_tasks(PLAN, _track(bottle_end_tilt=80.0), REF)[0]
    assert not r.task_success and r.failure == "not_upright_at_end" and r.t_failure_s == pytest.approx(7.0, abs=DT)
    r = score_tasks(PLAN, _track(bottle_end_dxy=(0.03, 0.0)), REF)[0]
    assert not r.task_success and r.failure == "not_where_the_reference_leaves_it"
    assert r.final_error_cm == pytest.approx(3.0, abs=1e-6)
    r = score_tasks(PLAN, _track(bottle_end_dxy=(0.015, 0.0)), REF)[0]
    assert r.task_success and r.final_error_cm == pytest.approx(1.5, abs=1e-6)


def test_an_object_off_its_start_pose_at_onset_is_not_in_place():
    r = score_tasks(PLAN, _track(bottle_onset_dx=0.02), REF)[0]
    assert not r.object_in_place_at_onset and r.onset_error_cm == pytest.approx(2.0, abs=1e-6)
    assert r.task_success and r.failure == ""  # put down where the reference leaves it all the same
    r = score_tasks(PLAN, _track(bottle_onset_dx=0.02, bottle_end_tilt=80.0), REF)[0]
    assert r.failure == "not_upright_at_end" and r.t_failure_s == pytest.approx(7.0, abs=DT)
    assert [name for name, _ in r.failed_rules] == ["object_not_in_place_at_onset", "not_upright_at_end"]
    assert r.failed_rules[0][1] == pytest.approx(2.0, abs=DT)
    assert score_tasks(PLAN, _track(bottle_onset_dx=0.009), REF)[0].object_in_place_at_onset


def test_a_box_dropped_or_lifted_too_little_fails_the_pick():
    r = score_tasks(PLAN, _track(drop_box=True), REF)[1]
    assert not r.task_success and r.failure == "dropped_before_the_end" and r.grasped
    r = score_tasks(PLAN, _track(lift_box_m=0.04), REF)[1]
    assert not r.task_success and r.failure == "not_lifted" and r.lifted_cm == pytest.approx(4.0, abs=0.1)


def test_a_box_placed_more_than_3_cm_from_the_reference_fails_the_place():
    r = score_tasks(PLAN, _track(place_end=(0.38, 0.0, 0.56)), REF)[2]
    assert not r.task_success and r.placed_error_cm == pytest.approx(4.0, abs=1e-6) and r.reference == "no_delay"
    r = score_tasks(PLAN, _track(place_end=(0.36, 0.0, 0.56)), None)[2]
    assert r.task_success and r.reference == "goal" and r.placed_error_cm == pytest.approx(2.0, abs=1e-6)


def test_a_motion_the_robot_never_executed_is_unscored_and_not_a_success():
    tr = _track()
    short = ObjectTrack(tr.t_robot_ns[:1500], tr.session_t_s[:1500], tr.l_hand[:1500], tr.r_hand[:1500],
                        {k: tuple(a[:1500] for a in v) for k, v in tr.objects.items()})  # fmt: skip
    r = score_tasks(PLAN, short, REF)
    assert r[0].scored and not r[2].scored and not r[2].task_success and "no tick" in r[2].failure


def test_a_track_read_from_recorded_ticks_scores_the_same():
    tr = _track()
    ticks = []
    for i in range(tr.t_robot_ns.size):
        info = {"session_t_s": float(tr.session_t_s[i])}
        for name, held in (("bottle", "bottle_grasped"), ("box", "grasped")):
            p, tilt, h = (a[i] for a in tr.objects[name])
            info.update({f"{name}_x_m": p[0], f"{name}_y_m": p[1], f"{name}_z_m": p[2], f"{name}_tilt_deg": tilt,
                         held: int(h)})  # fmt: skip
        ticks.append({"t_robot_ns": int(tr.t_robot_ns[i]), "l_hand": tr.l_hand[i].tolist(), "r_hand": tr.r_hand[i].tolist(),
                      "info": info})  # fmt: skip
    assert score_tasks(PLAN, track_from_ticks(ticks), REF) == score_tasks(PLAN, tr, REF)
