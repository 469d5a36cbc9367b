"""Task success of recorded runs: the no-delay reference, the figures per run, and the frames where motions failed.

- :func:`play_without_delay`: the operator's session played straight into a :class:`RobotStation` in this process
  (every sample a command arriving at once, delayed policy): what the operator's motion achieves in this
  simulation, the reference of ``placed_error_cm`` and of where a bottle is left (:mod:`lab.experiments.task_success`);
- :func:`track_of_recording`: the object and hand trajectories of a robot station recording (``--record-session``);
- :func:`task_section`: the figures of each run and of the reference, per motion and per task;
- :func:`failure_frames`: for each failed motion of a run, the camera frames the robot recorded at the failing tick
  written as PNGs, with the tick's robot time, session time and the time in the operator's video
  (``operator_view.mp4``: the first display of a head frame captured at or after it, from the first display).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from lab.experiments.task_success import MotionTaskResult, ObjectTrack, score_tasks, summarise_tasks, track_from_ticks
from robot_station.session_plan import SessionPlan

__all__ = ["play_without_delay", "track_of_recording", "task_section", "failure_frames"]


def play_without_delay(values: np.ndarray, plan: SessionPlan, *, rate_hz: float = 100.0) -> ObjectTrack:
    """Play the session's commands ``values`` (n, C), sampled at ``rate_hz`` from session time 0, into a robot
    station with the session plan, each command arriving the tick it is sent (no delay); returns the track."""
    from robot_station.policy import IncomingCommand
    from robot_station.station import RobotStation, StationConfig

    st = RobotStation(StationConfig(cameras=(), telemetry=False, session_plan=plan))
    period_ns = int(round(1e9 / rate_hz))
    ticks = []
    for k in range(values.shape[0]):
        now = k * period_ns
        res = st.tick(now, [IncomingCommand(k, now, np.array(values[k], dtype=float), now, "no_delay")])
        ticks.append({"t_robot_ns": now, "l_hand": res.l_hand, "r_hand": res.r_hand, "info": res.info})
    return track_from_ticks(ticks)


def track_of_recording(path: str | Path) -> ObjectTrack:
    """The track of a robot station recording (its ``/telemetry`` ticks)."""
    from shared.session_recorder import read_session

    return track_from_ticks(read_session(path, with_frames=False).topic("/telemetry"))


def _reference_ends(results: Sequence[MotionTaskResult]) -> dict[str, tuple[float, ...]]:
    return {r.motion: r.final_position_m for r in results if r.scored and r.final_position_m is not None}


def task_section(plan: SessionPlan, tracks: Mapping[str, ObjectTrack], reference: ObjectTrack | None) -> dict[str, Any]:
    """``{"definitions", "no_delay", <run>...}``: per run the motions' figures and their counts (per task too).

    The reference run is scored against its own start poses and goals; the runs against where it leaves each
    motion's object."""
    out: dict[str, Any] = {"definitions": {
        "object_in_place_at_onset": "the motion's object within 1 cm and 5 degrees of its start pose at the first tick "
        "the robot executes the operator's motion (a placing motion's box held between the hands)",
        "reached": "a hand within 3 cm of the object's grasp point during the motion", "grasped": "the object held",
        "lifted_cm": "highest rise of the object's centre over the onset [cm]",
        "placed_error_cm": "boxes put down: distance to where the no-delay run puts the same motion's box [cm]",
        "task_success": "BottleTable/BottleBox: lifted >= 3 cm, upright at the end within 2 cm of where the no-delay "
        "run leaves it; PickBox*: lifted >= 5 cm and held at the end; PlaceBox*: placed_error_cm <= 3",
        "no_delay": "the operator's session played straight into the robot station in one process, each command "
        "executed the tick it is sent (what the operator's motion achieves in this simulation); its own bottles "
        "are judged by lift and standing upright at the end, its placed boxes by their distance to the motion's goal",
    }}  # fmt: skip
    ends = None
    if reference is not None:
        ends = _reference_ends(score_tasks(plan, reference))
        # the reference itself: a bottle is judged by its lift and standing upright at the end (where it leaves the
        # bottle is the reference), a placed box by its distance to the motion's goal
        own = {m.name: ends[m.name] for m in plan.motions if m.task.startswith("Bottle") and m.name in ends}
        ref = score_tasks(plan, reference, own)
        out["no_delay"] = {"summary": summarise_tasks(ref), "motions": [r.as_dict() for r in ref]}
    for name, tr in tracks.items():
        rs = score_tasks(plan, tr, ends)
        out[name] = {"summary": summarise_tasks(rs), "motions": [r.as_dict() for r in rs]}
    return out


def _video_time_s(display: Sequence[Mapping[str, Any]], t_robot_ns: int, camera: str = "head") -> float | None:
    """Seconds into the operator's video at which a frame captured at or after ``t_robot_ns`` is first shown."""
    if not display:
        return None
    t0 = min(int(d["t_display_ns"]) for d in display)
    later = [int(d["t_display_ns"]) for d in display
             if d.get("camera") == camera and d.get("kind") == "frame" and int(d["t_capture_ns"]) >= t_robot_ns]  # fmt: skip
    return None if not later else (min(later) - t0) * 1e-9


def failure_frames(run_section: Mapping[str, Any], robot_recording: str | Path, operator_recording: str | Path | None,
                   out_dir: str | Path, run: str) -> list[dict[str, Any]]:  # fmt: skip
    """For each failed motion of ``run_section`` (a run of :func:`task_section`): the robot's camera frames nearest
    the failing tick as ``out_dir/<run>_<motion>_<camera>.png``, and where it is in the operator's video.

    Returns one entry per failed motion: motion, failure, robot time [ns], session time [s], video time [s]
    (None without an operator recording) and the PNGs written (file names)."""
    import cv2

    from shared.session_recorder import read_session

    failed = [m for m in run_section["motions"] if not m["task_success"] and m.get("t_failure_robot_ns") is not None]
    if not failed:
        return []
    rec = read_session(robot_recording, with_frames=True)
    display = read_session(operator_recording, with_frames=False).topic("/display") if operator_recording else []
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    entries = []
    for m in failed:
        t = int(m["t_failure_robot_ns"])
        pngs = []
        for camera, frames in sorted(rec.frames.items()):
            if not frames:
                continue
            i = int(np.argmin([abs(int(f[1]) - t) for f in frames]))
            img = cv2.imdecode(np.frombuffer(frames[i][3], dtype=np.uint8), cv2.IMREAD_COLOR)
            if img is None:
                continue
            p = out / f"{run}_{m['motion']}_{camera}.png"
            cv2.imwrite(str(p), img)
            pngs.append(p.name)
        entries.append({"motion": m["motion"], "task": m["task"], "failure": m["failure"], "t_robot_ns": t,
                        "t_session_s": m["t_failure_s"], "t_video_s": _video_time_s(display, t), "frames": pngs})  # fmt: skip
    return entries
