"""Whether each motion did its task, from the recorded object and hand trajectories (pure: arrays in, figures out).

The robot station reports, every tick of a session with a plan (:mod:`robot_station.session_plan`), the session
time it executes (``session_t_s``), the objects' centres and tilts and the grasps; the recording keeps them with
the hands' achieved positions. Per motion of the plan, over its window (from the operator's motion start to the
motion's last sample, in the robot's executed session time):

- ``object_in_place_at_onset``: at the first tick of the window, the motion's object (the bottle for the bottle
  tasks, the box otherwise) within :data:`IN_PLACE_CM` of its start pose and its axis within
  :data:`IN_PLACE_DEG` of its start tilt (upright); a placing motion's box must be held, centred between the
  hands (its start pose);
- ``reached``: some tick puts the hand (the right one for a bottle) within :data:`REACH_CM` of the object's grasp
  point: the bottle's near side at mid-height (:data:`shared.task_objects.GRASP_TO_BOTTLE_M` from its axis), the
  box's two sides (each hand :data:`BOX_HALF_WIDTH_M` from the box's centre, both within reach on one tick);
- ``grasped``: the object held on some tick of the window (a placing motion: held at the onset);
- ``lifted_cm``: highest rise of the object's centre over its height at the onset [cm];
- ``placed_error_cm`` (boxes): distance of where the box ends to where the reference run (the same motion with no
  delay) leaves it [cm]; ``final_error_cm`` the same for any object;
- ``task_success``: BottleTable and BottleBox: the bottle lifted at least :data:`BOTTLE_LIFT_CM`, standing
  upright at the end (tilt at most :data:`IN_PLACE_DEG`) within :data:`BOTTLE_FINAL_CM` of where the reference
  leaves it; PickBox*: the box lifted at least :data:`BOX_LIFT_CM` and held at the motion's end; PlaceBox*:
  ``placed_error_cm`` at most :data:`PLACED_CM`. Without a reference, the end position is compared with the
  object's start (bottles) or the motion's goal (placed boxes), and ``reference`` says so.

A failed motion names the first of its task's rules it failed (``failure``) and the tick where that shows
(``t_failure_s``, session time, and ``t_failure_robot_ns``): the highest point for a lift too low, the end for a
bottle left lying or too far, a box dropped or put down too far. ``failed_rules`` lists every rule not met, the
descriptive ones too, each with its tick's session time: an object out of place at the onset (the onset), a
reach or grasp missed (the closest approach).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from robot_station.session_plan import SessionPlan
from robot_station.session_scene import motion_layouts
from shared.errors import ValidationError
from shared.task_objects import GRASP_TO_BOTTLE_M

__all__ = ["ObjectTrack", "MotionTaskResult", "score_tasks", "summarise_tasks", "track_from_ticks",
           "IN_PLACE_CM", "IN_PLACE_DEG", "REACH_CM", "BOTTLE_LIFT_CM", "BOTTLE_FINAL_CM", "BOX_LIFT_CM", "PLACED_CM",
           "BOX_HALF_WIDTH_M"]  # fmt: skip

IN_PLACE_CM = 1.0
IN_PLACE_DEG = 5.0
REACH_CM = 3.0
BOTTLE_LIFT_CM = 3.0
BOTTLE_FINAL_CM = 2.0
BOX_LIFT_CM = 5.0
PLACED_CM = 3.0
#: where the task plans put each hand beside the box's centre, along y [m] (operator_station.humans.tasks)
BOX_HALF_WIDTH_M = 0.115


@dataclass(frozen=True)
class ObjectTrack:
    """What the robot recorded, one row per tick.

    Attributes:
        t_robot_ns: robot time of each tick, shape (n,) [ns].
        session_t_s: session time executed, shape (n,) [s] (negative: unknown yet).
        l_hand, r_hand: achieved hand positions, shape (n, 3) [m].
        objects: per object name (``"bottle"``, ``"box"``): centre (n, 3) [m], tilt (n,) [deg], held (n,) bool.
    """

    t_robot_ns: np.ndarray
    session_t_s: np.ndarray
    l_hand: np.ndarray
    r_hand: np.ndarray
    objects: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class MotionTaskResult:
    """The task figures of one motion (module docstring); positions in the robot frame."""

    motion: str
    task: str
    object: str
    scored: bool
    object_in_place_at_onset: bool
    onset_error_cm: float | None
    onset_tilt_deg: float | None
    reached: bool
    reach_distance_cm: float | None
    grasped: bool
    lifted_cm: float | None
    held_at_end: bool
    final_position_m: tuple[float, ...] | None
    final_tilt_deg: float | None
    final_error_cm: float | None
    placed_error_cm: float | None
    reference: str
    task_success: bool
    failure: str
    t_failure_s: float | None
    t_failure_robot_ns: int | None
    failed_rules: tuple[tuple[str, float], ...] = ()

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def track_from_ticks(ticks: Sequence[Mapping[str, Any]]) -> ObjectTrack:
    """An :class:`ObjectTrack` from recorded ticks (``/telemetry`` records of :mod:`robot_station.recorder`:
    ``t_robot_ns``, ``l_hand``, ``r_hand``, ``info``)."""
    if not ticks:
        raise ValidationError("no ticks recorded: nothing to score")
    info = [t.get("info") or {} for t in ticks]

    def col(key: str) -> np.ndarray:
        return np.array([float(i.get(key, np.nan)) if isinstance(i.get(key), (int, float)) else np.nan for i in info])

    objects = {}
    for name, held in (("bottle", "bottle_grasped"), ("box", "grasped")):
        if any(f"{name}_x_m" in i for i in info):
            pos = np.stack([col(f"{name}_{a}_m") for a in "xyz"], axis=1)
            objects[name] = (pos, col(f"{name}_tilt_deg"), np.nan_to_num(col(held)) > 0.5)
    return ObjectTrack(np.array([int(t["t_robot_ns"]) for t in ticks], dtype=np.int64), col("session_t_s"),
                       np.array([t["l_hand"] for t in ticks], dtype=float), np.array([t["r_hand"] for t in ticks], dtype=float),
                       objects)  # fmt: skip


def _object_of(task: str) -> str:
    return "bottle" if task.startswith("Bottle") else "box"


def _reach_cm(task: str, pos: np.ndarray, lh: np.ndarray, rh: np.ndarray) -> np.ndarray:
    """Per tick, how far the hand(s) are from the object's grasp point(s) [cm]."""
    if _object_of(task) == "bottle":
        grasp = pos - np.array([GRASP_TO_BOTTLE_M[0], GRASP_TO_BOTTLE_M[1], 0.0])
        return 100 * np.linalg.norm(rh - grasp, axis=1)
    side = np.array([0.0, BOX_HALF_WIDTH_M, 0.0])
    return 100 * np.maximum(np.linalg.norm(lh - (pos + side), axis=1), np.linalg.norm(rh - (pos - side), axis=1))


def _unscored(m, obj: str, why: str) -> MotionTaskResult:
    return MotionTaskResult(m.name, m.task, obj, False, False, None, None, False, None, False, None, False, None, None,
                            None, None, "none", False, why, None, None, ((why, float("nan")),))  # fmt: skip


def score_tasks(plan: SessionPlan, track: ObjectTrack,
                reference: Mapping[str, Sequence[float]] | None = None) -> list[MotionTaskResult]:  # fmt: skip
    """The task figures of every motion of ``plan`` (module docstring).

    Args:
        plan: the session's motions.
        track: what the robot recorded.
        reference: where each motion (by name) leaves its object in the reference run (no delay), (x, y, z) [m];
            None (or a motion missing from it): compared with the object's start or the motion's goal.
    """
    layouts = motion_layouts(plan)
    out = []
    for m, lay in zip(plan.motions, layouts):
        obj = _object_of(m.task)
        if obj not in track.objects:
            out.append(_unscored(m, obj, f"no {obj} in the recording"))
            continue
        w = np.flatnonzero((track.session_t_s >= m.t_motion_start_s) & (track.session_t_s <= m.t_end_s))
        if w.size == 0:
            out.append(_unscored(m, obj, "no tick of the robot executed this motion"))
            continue
        start = lay.bottle if obj == "bottle" else lay.box
        ref = None if reference is None else reference.get(m.name)
        out.append(_score_motion(m, obj, start, track, w, ref))
    return out


def _score_motion(m, obj: str, start, track: ObjectTrack, w: np.ndarray, ref) -> MotionTaskResult:
    pos_all, tilt_all, held_all = track.objects[obj]
    pos, tilt, held = pos_all[w], tilt_all[w], held_all[w]
    lh, rh = track.l_hand[w], track.r_hand[w]
    i0 = 0
    if start is not None and start.held:
        target = (lh[i0] + rh[i0]) / 2
    else:
        target = np.asarray(start.position_m if start is not None else pos[i0], dtype=float)
    onset_err = float(100 * np.linalg.norm(pos[i0] - target))
    in_place = onset_err <= IN_PLACE_CM and float(tilt[i0]) <= IN_PLACE_DEG
    if start is not None and start.held:
        in_place = in_place and bool(held[i0])
    reach = _reach_cm(m.task, pos, lh, rh)
    i_reach = int(np.nanargmin(reach))
    reached = bool(reach[i_reach] <= REACH_CM)
    grasped = bool(held[i0]) if (start is not None and start.held) else bool(held.any())
    rise = 100 * (pos[:, 2] - pos[i0, 2])
    i_top = int(np.nanargmax(rise))
    final = pos[-1]
    if ref is not None:
        ref_pos, ref_name = np.asarray(ref, dtype=float), "no_delay"
    elif m.kind == "place":
        ref_pos, ref_name = np.asarray(m.goal_m, dtype=float), "goal"
    else:
        ref_pos, ref_name = target, "start"
    final_err = float(100 * np.linalg.norm(final - ref_pos))
    placed = final_err if m.kind == "place" else None
    fails = [("object_not_in_place_at_onset", not in_place, i0), ("not_reached", not reached, i_reach),
             ("not_grasped", not grasped, i_reach)]  # fmt: skip
    if obj == "bottle":
        fails += [("not_lifted", rise[i_top] < BOTTLE_LIFT_CM, i_top), ("not_upright_at_end", tilt[-1] > IN_PLACE_DEG, len(w) - 1),
                  ("not_where_the_reference_leaves_it", final_err > BOTTLE_FINAL_CM, len(w) - 1)]  # fmt: skip
        decisive: tuple[str, ...] = ("not_lifted", "not_upright_at_end", "not_where_the_reference_leaves_it")
    elif m.kind == "pick":
        fails += [("not_lifted", rise[i_top] < BOX_LIFT_CM, i_top), ("dropped_before_the_end", not held[-1], len(w) - 1)]
        decisive = ("not_lifted", "dropped_before_the_end")
    else:
        fails += [("placed_too_far", final_err > PLACED_CM, len(w) - 1)]
        decisive = ("placed_too_far",)
    failed = [(name, i) for name, bad, i in fails if bad]
    first = next(((name, i) for name, i in failed if name in decisive), None)
    failure, i_fail = ("", None) if first is None else first
    return MotionTaskResult(
        m.name, m.task, obj, True, bool(in_place), onset_err, float(tilt[i0]), reached, float(reach[i_reach]), grasped,
        float(rise[i_top]), bool(held[-1]), tuple(float(v) for v in final), float(tilt[-1]), final_err, placed,
        ref_name, first is None, failure, None if i_fail is None else float(track.session_t_s[w[i_fail]]),
        None if i_fail is None else int(track.t_robot_ns[w[i_fail]]),
        tuple((name, float(track.session_t_s[w[i]])) for name, i in failed),
    )  # fmt: skip


def summarise_tasks(results: Sequence[MotionTaskResult]) -> dict[str, Any]:
    """Counts over motions and per task: motions, scored, in place at onset, reached, grasped, task success."""

    def counts(rs: Sequence[MotionTaskResult]) -> dict[str, Any]:
        return {"n_motions": len(rs), "n_scored": sum(r.scored for r in rs),
                "object_in_place_at_onset": sum(r.object_in_place_at_onset for r in rs),
                "reached": sum(r.reached for r in rs), "grasped": sum(r.grasped for r in rs),
                "task_success": sum(r.task_success for r in rs)}  # fmt: skip

    tasks = sorted({r.task for r in results}, key=[r.task for r in results].index)
    return {**counts(results), "per_task": {t: counts([r for r in results if r.task == t]) for t in tasks}}
