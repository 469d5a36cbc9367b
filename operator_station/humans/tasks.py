"""The paper's tasks as sequences of phases, with goals in the robot's scene.

The operator sees the robot's cameras, so a goal is where the *robot's* hand must go: the object positions
are in the robot frame (x forward, y left, z up, origin on the floor between the feet) and defined once, in
:mod:`shared.task_objects`, which the robot station's scene reads too: a table top at :data:`TABLE_TOP_Z_M`
whose front edge is :data:`TABLE_FRONT_X_M` in front of the robot. The operator model turns them into human hand positions through the inverse retargeting,
as a person does when they move until the robot's hand touches the object.

Each builder returns a :class:`TaskPlan`: a start state and a list of :class:`Phase` (one movement each, then
a hold). Builders draw the trial-to-trial scatter of object positions and the choice of strategy from the
``rng`` they are given; the motor variability (timing, speed, curvature, hesitations, corrections, tremor,
noise) is added by :mod:`operator_station.humans.operator_model`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence, Union

import numpy as np

from shared.errors import ConfigError
# the object positions of every task are defined once, and read by the robot's scene as well (re-exported)
from shared.task_objects import (
    BOTTLE_BOX_M,
    BOTTLE_TABLE_M,
    BOX_CARRY_M,
    BOX_DOWN_M,
    BOX_FAR_TABLE_M,
    BOX_HIGH_M,
    BOX_LOW_M,
    BOX_MID_M,
    BOX_SIDE_M,
    BOX_TABLE_M,
    GRASP_TO_BOTTLE_M,
    TABLE_FRONT_X_M,
    TABLE_TOP_Z_M,
    TASK_GOALS_M,
    TASK_KINDS,
)

__all__ = [
    "TABLE_TOP_Z_M",
    "TABLE_FRONT_X_M",
    "BOX_HALF_WIDTH_M",
    "BOTTLE_TABLE_M",
    "Posture",
    "Phase",
    "TaskPlan",
    "REST",
    "TASKS",
    "MULTIPLE_TASKS",
    "OBSTACLE_STYLES_TRAIN",
    "OBSTACLE_STYLES_TEST",
    "TaskOptions",
    "build_task",
]

#: half the width of the box plus the hand's half thickness: each hand's lateral distance from the box
#: centre [m]
BOX_HALF_WIDTH_M = 0.115

#: trial-to-trial scatter of where an object stands and where it is grasped, per axis (1 sd) [m]
OBJECT_SCATTER_M = 0.010

#: marker for "hand at rest": the teleoperator's ready pose, upper arm down, elbow bent about 1 rad, forearm
#: forward (a person wearing a motion-capture suit keeps the hands in view, in front of the body)
REST = "rest"
#: the ready pose as an offset from the robot's shoulder, left side (y mirrored for the right hand) [m]
REST_OFFSET_FROM_SHOULDER_M = (0.10, 0.04, -0.23)

Target = Union[tuple, str, None]


@dataclass(frozen=True)
class Posture:
    """Trunk posture the person adopts for a phase.

    Attributes:
        torso_pitch: forward bend [rad] (> 0 forward). The operator model leans further if a hand target is
            out of comfortable reach.
        torso_yaw: [rad] (> 0 turns right).
        torso_roll: [rad] (> 0 leans left).
        drop_m: how far the pelvis goes down by bending the knees (human space) [m].
    """

    torso_pitch: float = 0.0
    torso_yaw: float = 0.0
    torso_roll: float = 0.0
    drop_m: float = 0.0


@dataclass(frozen=True)
class Phase:
    """One movement of a task, then a hold.

    Attributes:
        name: e.g. ``"reach"``.
        duration_s: nominal movement duration at speed factor 1 [s].
        r_hand, l_hand: robot-frame target (3-tuple) [m], :data:`REST`, or ``None`` (hand keeps its target).
        posture: the trunk posture to reach, or ``None`` (keep).
        hold_s: nominal pause after the movement [s].
        aimed: a precision movement (grasp, place): may end with a corrective submovement.
        via_r, via_l: an optional via point the hand passes near (obstacle detours), robot frame [m].
        prosup: (left, right) forearm rotation [rad] at the end of the phase, or ``None`` (keep).
        gaze: what the person looks at (robot frame) [m]; ``None``: the target of the hand that moves most.
    """

    name: str
    duration_s: float
    r_hand: Target = None
    l_hand: Target = None
    posture: Posture | None = None
    hold_s: float = 0.0
    aimed: bool = False
    via_r: tuple | None = None
    via_l: tuple | None = None
    prosup: tuple[float, float] | None = None
    gaze: tuple | None = None


@dataclass(frozen=True)
class TaskPlan:
    """Start state and phases of one trial.

    Attributes:
        task: task label.
        start_r, start_l: initial hand targets (robot frame or :data:`REST`).
        start_posture: initial trunk posture.
        start_prosup: initial (left, right) forearm rotation [rad].
        phases: the movements.
        strategy: the strategy drawn (e.g. ``"back"`` / ``"legs"`` for a low box), or ``"default"``.
        goal_m: the main object position of the trial (robot frame) [m].
    """

    task: str
    start_r: Target
    start_l: Target
    start_posture: Posture
    start_prosup: tuple[float, float]
    phases: tuple[Phase, ...]
    strategy: str = "default"
    goal_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class TaskOptions:
    """Variant options of a task.

    Attributes:
        goal_m: override the object position (robot frame, grasp point) [m] (Goals dataset).
        style: approach style of bottle reaching: ``"direct"`` or one of :data:`OBSTACLE_STYLES_TRAIN` /
            :data:`OBSTACLE_STYLES_TEST` (Obstacles dataset).
        object_scatter_m: per-axis sd of the object placement scatter [m].
    """

    goal_m: tuple[float, float, float] | None = None
    style: str = "direct"
    object_scatter_m: float = OBJECT_SCATTER_M


def _add(p: Sequence[float] | np.ndarray, d: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    return (float(p[0] + d[0]), float(p[1] + d[1]), float(p[2] + d[2]))


def _scatter(p: Sequence[float], rng: np.random.Generator, sd: float) -> tuple[float, float, float]:
    return _add(p, rng.normal(0.0, sd, 3))


UPRIGHT = Posture()

#: training approach styles of the Obstacles dataset: via-point offsets from the straight path's midpoint [m]
OBSTACLE_STYLES_TRAIN: Mapping[str, tuple[float, float, float] | None] = {
    "direct": None,
    "over": (0.0, 0.0, 0.10),
    "side": (-0.03, -0.08, 0.02),
}
#: test detours around obstacles never seen in training [m]
OBSTACLE_STYLES_TEST: Mapping[str, tuple[float, float, float] | None] = {
    "high_over": (0.01, 0.0, 0.16),
    "inside": (-0.02, 0.08, 0.03),
    "far_side": (-0.04, -0.13, 0.0),
    "over_side": (-0.02, -0.07, 0.09),
    "low_under": (0.02, 0.0, -0.06),
    "over_inside": (-0.01, 0.06, 0.10),
}


def _bottle(task: str, base: Sequence[float], rng: np.random.Generator, opt: TaskOptions) -> TaskPlan:
    """Reach the bottle with the right hand, grasp it, lift it, put it back, release, return to rest."""
    b = _scatter(opt.goal_m if opt.goal_m is not None else base, rng, opt.object_scatter_m)
    high = b[2] > 0.62
    # turn toward bottles left of the usual place, lean sideways toward bottles further right
    side = b[1] - BOTTLE_TABLE_M[1]
    yaw = float(np.clip(-1.0 * side, -0.35, 0.0))
    roll = float(np.clip(1.2 * side, -0.25, 0.0))
    reach_post = Posture(torso_pitch=0.12 if high else 0.30, torso_yaw=yaw, torso_roll=roll)
    lift_post = Posture(torso_pitch=0.06 if high else 0.18, torso_yaw=0.5 * yaw, torso_roll=0.5 * roll)
    pre = _add(b, (-0.05, -0.02, 0.03))
    styles = {**OBSTACLE_STYLES_TRAIN, **OBSTACLE_STYLES_TEST}
    if opt.style not in styles:
        raise ConfigError(f"unknown approach style {opt.style!r}; valid: {sorted(styles)}")
    via = None
    style = styles[opt.style]
    if style is not None:
        rest_guess = (0.11, -0.16, 0.55)
        mid = tuple(0.5 * (np.asarray(rest_guess) + np.asarray(pre)))
        via = _add(mid, style)
    phases = (
        Phase("reach", 1.6, r_hand=pre, l_hand=REST, posture=reach_post, via_r=via, prosup=(0.0, -0.25), gaze=b),
        Phase("grasp", 0.6, r_hand=b, aimed=True, hold_s=0.5, gaze=b),
        Phase("lift", 1.2, r_hand=_add(b, (-0.04, 0.03, 0.10)), posture=lift_post, hold_s=0.6),
        Phase("put", 1.1, r_hand=b, posture=reach_post, aimed=True, hold_s=0.3, gaze=b),
        Phase("release", 0.5, r_hand=pre),
        Phase("return", 1.5, r_hand=REST, l_hand=REST, posture=UPRIGHT, prosup=(0.0, 0.0), gaze=(0.6, 0.0, 0.75)),
    )
    return TaskPlan(task, REST, REST, UPRIGHT, (0.0, 0.0), phases, strategy=opt.style, goal_m=b)


def _box_hands(c: Sequence[float], half_w: float, dz: float = 0.0, dx: float = 0.0) -> tuple[tuple, tuple]:
    """(left, right) hand targets on both sides of a box centred at ``c`` [m]."""
    return _add(c, (dx, half_w, dz)), _add(c, (dx, -half_w, dz))


def _low_strategy(rng: np.random.Generator) -> tuple[str, Posture]:
    """A person picking or placing low bends the back, the legs, or both (paper, Exp. 3)."""
    name = str(rng.choice(["back", "legs", "mixed"], p=[0.4, 0.3, 0.3]))
    posture = {
        "back": Posture(torso_pitch=0.95, drop_m=0.03),
        "legs": Posture(torso_pitch=0.40, drop_m=0.18),
        "mixed": Posture(torso_pitch=0.68, drop_m=0.10),
    }[name]
    return name, posture


def _posture_for(c: Sequence[float], rng: np.random.Generator) -> tuple[str, Posture]:
    if c[2] < 0.45:
        return _low_strategy(rng)
    if c[2] < 0.52:
        return "default", Posture(torso_pitch=0.55, drop_m=0.04)
    if c[2] > 0.65:
        return "default", Posture(torso_pitch=0.35)
    if c[1] < -0.1:  # to the right: lean right and turn a little toward it
        return "default", Posture(torso_pitch=0.40, torso_yaw=0.2, torso_roll=-0.25)
    return "default", Posture(torso_pitch=0.40)


def _pick(task: str, base: Sequence[float], rng: np.random.Generator, opt: TaskOptions) -> TaskPlan:
    """Reach both hands to the sides of a box, squeeze it, lift it to the chest and hold it."""
    c = _scatter(base, rng, opt.object_scatter_m)
    w = BOX_HALF_WIDTH_M
    strategy, post = _posture_for(c, rng)
    carry = _scatter(BOX_CARRY_M, rng, opt.object_scatter_m)
    l_pre, r_pre = _box_hands(c, w + 0.05, dz=0.04, dx=-0.02)
    l_g, r_g = _box_hands(c, w)
    l_c, r_c = _box_hands(carry, w)
    phases = (
        Phase("reach", 1.5, r_hand=r_pre, l_hand=l_pre, posture=post, hold_s=0.4, prosup=(0.3, 0.3), gaze=c),
        Phase("grasp", 0.6, r_hand=r_g, l_hand=l_g, aimed=True, hold_s=0.9, gaze=c),
        Phase("lift", 1.6, r_hand=r_c, l_hand=l_c, posture=Posture(torso_pitch=0.08), hold_s=2.4, gaze=(0.5, 0.0, 0.7)),
    )
    return TaskPlan(task, REST, REST, UPRIGHT, (0.0, 0.0), phases, strategy=strategy, goal_m=c)


def _place(task: str, base: Sequence[float], rng: np.random.Generator, opt: TaskOptions) -> TaskPlan:
    """Start holding the box at the chest, carry it to the place, put it down, release it, return to rest."""
    c = _scatter(base, rng, opt.object_scatter_m)
    w = BOX_HALF_WIDTH_M
    strategy, post = _posture_for(c, rng)
    carry = _scatter(BOX_CARRY_M, rng, opt.object_scatter_m)
    l_c, r_c = _box_hands(carry, w)
    l_above, r_above = _box_hands(c, w, dz=0.06, dx=-0.01)
    l_p, r_p = _box_hands(c, w)
    l_out, r_out = _box_hands(c, w + 0.05, dz=0.03, dx=-0.03)
    phases = (
        Phase("settle", 0.6, hold_s=0.8, gaze=c),
        Phase("carry", 1.8, r_hand=r_above, l_hand=l_above, posture=post, hold_s=0.5, gaze=c),
        Phase("lower", 0.7, r_hand=r_p, l_hand=l_p, aimed=True, hold_s=1.1, gaze=c),
        Phase("release", 0.5, r_hand=r_out, l_hand=l_out, prosup=(0.0, 0.0), hold_s=0.3, gaze=c),
        Phase("return", 1.5, r_hand=REST, l_hand=REST, posture=UPRIGHT, gaze=(0.6, 0.0, 0.75)),
    )
    return TaskPlan(task, r_c, l_c, Posture(torso_pitch=0.08), (0.3, 0.3), phases, strategy=strategy, goal_m=c)


Builder = Callable[[np.random.Generator, TaskOptions], TaskPlan]


def _bind(fn: Callable[..., TaskPlan], task: str, base: Sequence[float]) -> Builder:
    return lambda rng, opt: fn(task, base, rng, opt)


#: what builds a plan for each kind of goal (shared.task_objects.TASK_KINDS)
_BUILDERS: Mapping[str, Callable[..., TaskPlan]] = {"bottle": _bottle, "bottle_on_box": _bottle, "pick": _pick,
                                                     "place": _place}  # fmt: skip

#: task name -> builder(rng, options) -> TaskPlan, aimed at the task's goal of shared.task_objects
TASKS: Mapping[str, Builder] = {task: _bind(_BUILDERS[TASK_KINDS[task]], task, goal) for task, goal in TASK_GOALS_M.items()}

#: the tasks of the paper's Multiple Tasks dataset, in Table I order
MULTIPLE_TASKS: tuple[str, ...] = tuple(TASKS)


def build_task(task: str, rng: np.random.Generator, options: TaskOptions | None = None) -> TaskPlan:
    """The plan of one trial of ``task`` (scatter and strategy drawn from ``rng``)."""
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")
    return TASKS[task](rng, options or TaskOptions())
