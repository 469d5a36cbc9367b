"""Where each task's objects are: the one definition the operator's task plans and the robot's scene both read.

All positions are in the robot frame (x forward, y left, z up, origin on the floor midway between the feet).
A task's *goal* is what its plan aims the hands at (paper, Sec. IV "Datasets"; METHOD.md "Datasets"):

- bottle tasks: the right hand's grasp point on the bottle's near side at mid-height; the bottle's axis is
  :data:`GRASP_TO_BOTTLE_M` further (:func:`bottle_xy_from_grasp`);
- box tasks: the centre of the box (picked from, or put down at), the hands on both sides of it.

The operator model (:mod:`operator_station.humans.tasks`) scatters these goals from trial to trial and records
the goal of each trajectory in its ``meta["goal_m"]``; the robot's scene (:mod:`robot_station.scene`) is built
from the same goals (:func:`robot_station.scene.scene_for_task`), so a motion and the scene it plays in agree.
Pure data and arithmetic: no I/O.
"""

from __future__ import annotations

from typing import Mapping, Sequence

from shared.errors import ConfigError

__all__ = [
    "TABLE_TOP_Z_M",
    "TABLE_FRONT_X_M",
    "BOX_SIZE_M",
    "BOTTLE_RADIUS_M",
    "BOTTLE_HEIGHT_M",
    "GRASP_TO_BOTTLE_M",
    "BOTTLE_TABLE_M",
    "BOTTLE_BOX_M",
    "BOX_LOW_M",
    "BOX_MID_M",
    "BOX_TABLE_M",
    "BOX_DOWN_M",
    "BOX_FAR_TABLE_M",
    "BOX_SIDE_M",
    "BOX_HIGH_M",
    "BOX_CARRY_M",
    "TASK_GOALS_M",
    "TASK_KINDS",
    "task_goal_m",
    "task_kind",
    "bottle_xy_from_grasp",
]

#: height of the table top [m]
TABLE_TOP_Z_M = 0.50
#: distance of the table's front edge in front of the robot [m]
TABLE_FRONT_X_M = 0.20
#: box full extents (x depth, y width between the hands, z height) [m]
BOX_SIZE_M: tuple[float, float, float] = (0.12, 0.20, 0.12)
#: bottle radius and height [m]
BOTTLE_RADIUS_M = 0.03
BOTTLE_HEIGHT_M = 0.20
#: from a bottle grasp point to the bottle's axis (the hand closes on the near side) (dx, dy) [m]
GRASP_TO_BOTTLE_M = (0.03, 0.01)

#: hand grasp point at the bottle standing on the table: the bottle stands at (0.30, -0.10) [m]
BOTTLE_TABLE_M = (0.27, -0.11, 0.60)
#: hand grasp point at the bottle standing on the box (0.12 m high) on the table [m]
BOTTLE_BOX_M = (0.27, -0.11, 0.72)
#: box centre positions (box 0.12 m high) for picking / placing [m]: on a low stand (top 0.36 m), on a mid
#: stand (top 0.43 m), on the table, put down on a low stand in front, further on the table, on the table to
#: the right, on a shelf (top 0.64 m)
BOX_LOW_M = (0.27, 0.0, 0.42)
BOX_MID_M = (0.27, 0.0, 0.49)
BOX_TABLE_M = (0.27, 0.0, 0.56)
BOX_DOWN_M = (0.24, 0.0, 0.42)
BOX_FAR_TABLE_M = (0.34, 0.0, 0.56)
BOX_SIDE_M = (0.22, -0.20, 0.56)
BOX_HIGH_M = (0.32, 0.0, 0.70)
#: where a held box is carried, in front of the chest (box centre) [m]
BOX_CARRY_M = (0.17, 0.0, 0.64)

#: task -> nominal goal (robot frame) [m], in the paper's Table I order
TASK_GOALS_M: Mapping[str, tuple[float, float, float]] = {
    "BottleTable": BOTTLE_TABLE_M,
    "BottleBox": BOTTLE_BOX_M,
    "PickBoxLow": BOX_LOW_M,
    "PickBoxMid": BOX_MID_M,
    "PickBoxTable": BOX_TABLE_M,
    "PlaceBoxDown": BOX_DOWN_M,
    "PlaceBoxTable": BOX_FAR_TABLE_M,
    "PlaceBoxSide": BOX_SIDE_M,
    "PlaceBoxHigh": BOX_HIGH_M,
}

#: task -> what its goal is: ``"bottle"`` (grasp point on a bottle on the table), ``"bottle_on_box"`` (on a
#: bottle standing on the box), ``"pick"`` (centre of the box to pick up), ``"place"`` (centre of the box put
#: down; the motion starts with the box held at :data:`BOX_CARRY_M`)
TASK_KINDS: Mapping[str, str] = {
    "BottleTable": "bottle",
    "BottleBox": "bottle_on_box",
    "PickBoxLow": "pick",
    "PickBoxMid": "pick",
    "PickBoxTable": "pick",
    "PlaceBoxDown": "place",
    "PlaceBoxTable": "place",
    "PlaceBoxSide": "place",
    "PlaceBoxHigh": "place",
}


def task_goal_m(task: str) -> tuple[float, float, float]:
    """The nominal goal of ``task`` (robot frame) [m]; raises ConfigError listing the valid tasks."""
    try:
        return TASK_GOALS_M[task]
    except KeyError:
        raise ConfigError(f"unknown task {task!r}; valid tasks: {', '.join(TASK_GOALS_M)}") from None


def task_kind(task: str) -> str:
    """What the goal of ``task`` is (see :data:`TASK_KINDS`); raises ConfigError listing the valid tasks."""
    task_goal_m(task)
    return TASK_KINDS[task]


def bottle_xy_from_grasp(grasp_m: Sequence[float]) -> tuple[float, float]:
    """Where the bottle's axis stands for a grasp point ``grasp_m`` (x, y[, z]) [m] -> (x, y) [m]."""
    return (float(grasp_m[0]) + GRASP_TO_BOTTLE_M[0], float(grasp_m[1]) + GRASP_TO_BOTTLE_M[1])
