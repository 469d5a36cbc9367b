"""The session plan: which motion of which task the operator performs when, and where its object starts.

The demo and the experiments know the motions they play; they write a plan (``teleop robot --session-plan
FILE``, JSON of :meth:`SessionPlan.to_mapping`) so that the robot's scene follows the session: before each motion,
where the operator holds still at its start pose, the motion's furniture and object are put where the motion
expects them (:attr:`SessionPlan.reset_lead_s`, :mod:`robot_station.session_scene`). Times are *session times*:
seconds from the operator's first sample (the first command the robot receives of an operator run is stamped
there, within one command period).

:class:`PlanFollower` is pure: fed the operator time the robot is executing each tick (the stamp of the command
executed, or the prediction's target time when compensated) it says when the next motion's reset is due. The
robot therefore resets in *its own* timeline: a compensated robot, a round trip ahead of the received stream,
resets a round trip earlier than a delayed one, each in the still part of its own rest.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

from shared.errors import ConfigError
from shared.task_objects import task_goal_m, task_kind

__all__ = ["PlannedMotion", "SessionPlan", "PlanFollower", "load_session_plan", "plan_from_segments", "PLAN_VERSION"]

PLAN_VERSION = 1


@dataclass(frozen=True)
class PlannedMotion:
    """One motion of the session.

    Attributes:
        name: the trajectory's name.
        task: its task (Table I).
        goal_m: (x, y, z) goal of the motion's task plan, robot frame [m] (:mod:`shared.task_objects`).
        t_start_s: session time of its first sample (the operator at rest) [s].
        t_motion_start_s: session time the operator starts moving [s].
        t_motion_end_s: session time the operator stops moving [s].
        t_end_s: session time of its last sample [s].
    """

    name: str
    task: str
    goal_m: tuple[float, ...]
    t_start_s: float
    t_motion_start_s: float
    t_motion_end_s: float
    t_end_s: float

    def __post_init__(self) -> None:
        task_kind(self.task)  # raises ConfigError listing the valid tasks
        g = tuple(float(v) for v in self.goal_m)
        if len(g) != 3:
            raise ConfigError(f"motion {self.name!r}: goal_m must be (x, y, z) [m], got {self.goal_m!r}")
        object.__setattr__(self, "goal_m", g)
        if not self.t_start_s <= self.t_motion_start_s <= self.t_motion_end_s <= self.t_end_s:
            raise ConfigError(f"motion {self.name!r}: times must satisfy t_start_s <= t_motion_start_s <= "
                              f"t_motion_end_s <= t_end_s, got {self.t_start_s}, {self.t_motion_start_s}, "
                              f"{self.t_motion_end_s}, {self.t_end_s}")  # fmt: skip

    @property
    def kind(self) -> str:
        """``"bottle"``, ``"bottle_on_box"``, ``"pick"`` or ``"place"`` (:data:`shared.task_objects.TASK_KINDS`)."""
        return task_kind(self.task)


@dataclass(frozen=True)
class SessionPlan:
    """The motions of a session in time order.

    Attributes:
        motions: the motions, non-overlapping, in time order.
        reset_lead_s: a motion's scene is reset this long before its first sample [s]. Default 0: at the first
            sample, where the operator's hands have arrived at the motion's start pose and hold still (both
            session builders end the move between motions there; a recorded motion then starts at rest, at least
            0.6 s before the operator moves in the generated datasets), so a placing motion's box is attached
            between the hands where the motion starts holding it.
    """

    motions: tuple[PlannedMotion, ...]
    reset_lead_s: float = 0.0

    def __post_init__(self) -> None:
        if not self.motions:
            raise ConfigError("a session plan needs at least one motion")
        if not 0.0 <= self.reset_lead_s <= 5.0:
            raise ConfigError(f"reset_lead_s must be in [0, 5] s, got {self.reset_lead_s!r}")
        for a, b in zip(self.motions, self.motions[1:]):
            if b.t_start_s - self.reset_lead_s < a.t_end_s:
                raise ConfigError(f"motion {b.name!r} starts at {b.t_start_s:.2f} s, less than reset_lead_s = "
                                  f"{self.reset_lead_s} s after {a.name!r} ends ({a.t_end_s:.2f} s): leave a rest "
                                  "between motions")  # fmt: skip

    def reset_time_s(self, k: int) -> float:
        """Session time at which motion ``k``'s scene is reset [s]."""
        return self.motions[k].t_start_s - self.reset_lead_s

    def motion_at(self, t_s: float) -> int:
        """Index of the motion whose window (from its reset to the next one's) holds session time ``t_s``
        (0 before the first reset)."""
        k = 0
        for i in range(len(self.motions)):
            if t_s >= self.reset_time_s(i):
                k = i
        return k

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> "SessionPlan":
        if int(data.get("version", PLAN_VERSION)) != PLAN_VERSION:
            raise ConfigError(f"session plan version {data.get('version')!r} is not {PLAN_VERSION}; rewrite it with "
                              "this version of the demo or experiment")  # fmt: skip
        try:
            motions = tuple(PlannedMotion(name=str(m["name"]), task=str(m["task"]),
                                          goal_m=tuple(m.get("goal_m") or task_goal_m(str(m["task"]))),
                                          t_start_s=float(m["t_start_s"]), t_motion_start_s=float(m["t_motion_start_s"]),
                                          t_motion_end_s=float(m["t_motion_end_s"]), t_end_s=float(m["t_end_s"]))
                            for m in data["motions"])  # fmt: skip
        except (KeyError, TypeError, ValueError) as e:
            raise ConfigError(f"session plan: each motion needs name, task, t_start_s, t_motion_start_s, "
                              f"t_motion_end_s, t_end_s (goal_m optional): {e!r}") from None  # fmt: skip
        return cls(motions, reset_lead_s=float(data.get("reset_lead_s", 0.0)))

    def to_mapping(self) -> dict[str, Any]:
        return {"version": PLAN_VERSION, "reset_lead_s": self.reset_lead_s,
                "motions": [{"name": m.name, "task": m.task, "goal_m": list(m.goal_m), "t_start_s": m.t_start_s,
                             "t_motion_start_s": m.t_motion_start_s, "t_motion_end_s": m.t_motion_end_s,
                             "t_end_s": m.t_end_s} for m in self.motions]}  # fmt: skip

    def write(self, path: str | os.PathLike[str]) -> None:
        Path(path).write_text(json.dumps(self.to_mapping(), indent=2) + "\n")


def load_session_plan(path: str | os.PathLike[str]) -> SessionPlan:
    """The plan in a JSON file; raises ConfigError saying what is wrong."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ConfigError(f"cannot read the session plan {path}: {e}") from e
    if not isinstance(data, dict):
        raise ConfigError(f"session plan {path}: a JSON object with a 'motions' list expected")
    return SessionPlan.from_mapping(data)


class PlanFollower:
    """When the robot's scene must be reset to the next motion of a plan (pure; no simulation).

    Session time 0 is the earliest operator stamp seen in the current operator run (a restarted operator, a new
    run, starts the session again). Each tick, :meth:`update` takes the operator time the robot executes and
    returns the motions whose reset time it has passed since the last call (normally none or one).

    Args:
        plan: the session plan.
    """

    def __init__(self, plan: SessionPlan) -> None:
        self.plan = plan
        self.t0_operator_ns: int | None = None
        self.run: str | None = None
        #: index of the motion the scene was last set up for (-1: none yet; the scene is built for motion 0,
        #: and set up for it again at its reset time, where a placing motion's hands hold the box)
        self.current = -1
        self.session_t_s = float("nan")

    def on_command(self, t_operator_ns: int, run: str = "") -> None:
        """A command accepted by the station (operator stamp [ns], operator run id)."""
        if run != self.run:
            self.run, self.t0_operator_ns, self.current = run, int(t_operator_ns), -1
        elif self.t0_operator_ns is None or t_operator_ns < self.t0_operator_ns:
            self.t0_operator_ns = int(t_operator_ns)

    def update(self, t_executed_operator_ns: int | None) -> list[int]:
        """Motions whose scene reset is due now, in order, given the operator time being executed [ns]."""
        if t_executed_operator_ns is None or self.t0_operator_ns is None:
            return []
        self.session_t_s = (int(t_executed_operator_ns) - self.t0_operator_ns) * 1e-9
        due = []
        while self.current + 1 < len(self.plan.motions) and self.session_t_s >= self.plan.reset_time_s(self.current + 1):
            self.current += 1
            due.append(self.current)
        return due

    def reset(self) -> None:
        self.current = -1


def plan_from_segments(segments: Sequence[Any], goals: Mapping[str, Sequence[float] | None], *,
                       reset_lead_s: float = 0.0) -> SessionPlan:  # fmt: skip
    """A plan from session segments (objects with ``name``, ``task``, ``t_start_s``, ``t_end_s`` and either
    ``t_motion_start_s``/``t_motion_end_s`` or ``motion_start_s``/``motion_end_s``) and each motion's goal by name
    (None: the task's nominal goal)."""
    out = []
    for s in segments:
        ms = getattr(s, "t_motion_start_s", getattr(s, "motion_start_s", s.t_start_s))
        me = getattr(s, "t_motion_end_s", getattr(s, "motion_end_s", s.t_end_s))
        ms = s.t_start_s if ms != ms else ms  # NaN: unknown
        me = s.t_end_s if me != me else me
        g = goals.get(s.name)
        out.append(PlannedMotion(s.name, str(s.task), tuple(g) if g is not None else task_goal_m(str(s.task)),
                                 float(s.t_start_s), float(ms), float(me), float(s.t_end_s)))  # fmt: skip
    return SessionPlan(tuple(out), reset_lead_s=reset_lead_s)
