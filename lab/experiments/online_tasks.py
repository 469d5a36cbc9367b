"""Task success in the online mode of the compensation experiment: whether each of its motions did its task.

The online runs (:func:`lab.experiments.online.run_online`) give the robot the session plan, so its scene follows
the session and its recording holds the objects' poses every tick. Scored (:mod:`lab.experiments.task_success`)
for the compensated and uncompensated runs and for the same motions with no delay: a third online run through
the emulator with the ``none`` profile when it was played (``no_delay_online``), and the session played straight
into a robot station in this process (``no_delay``, :func:`lab.task_runs.play_without_delay`). Where a run
leaves each object is compared with the online no-delay run when there is one, else with the in-process one.
The online runs render no camera (the two cores go to the control loops), so no failure frames are written here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from lab.experiments.session import Session
from lab.task_runs import play_without_delay, task_section, track_of_recording
from robot_station.session_plan import SessionPlan

__all__ = ["online_task_section"]


def online_task_section(plan: SessionPlan, session: Session, recordings: Mapping[str, Path],
                        no_delay_recording: Path | None = None) -> dict[str, Any]:  # fmt: skip
    """The task figures of each online run (``recordings``: run name -> robot recording), against the no-delay run.

    Returns :func:`lab.task_runs.task_section`'s dict, with ``no_delay`` the in-process playback and, when
    ``no_delay_recording`` is given, ``no_delay_online`` that run scored against the in-process one; ``reference``
    names the run the others were compared with."""
    tracks = {name: track_of_recording(p) for name, p in recordings.items() if Path(p).is_file()}
    in_process = play_without_delay(np.asarray(session.values), plan)
    if no_delay_recording is not None and Path(no_delay_recording).is_file():
        online_ref = track_of_recording(no_delay_recording)
        out = task_section(plan, tracks, online_ref)
        out["no_delay_online"] = out.pop("no_delay")
        ip = task_section(plan, {}, in_process)
        out["no_delay"] = ip["no_delay"]
        out["reference"] = "no_delay_online"
    else:
        out = task_section(plan, tracks, in_process)
        out["reference"] = "no_delay"
    missing = sorted(set(recordings) - set(tracks))
    if missing:
        out["missing_recordings"] = missing
    return out
