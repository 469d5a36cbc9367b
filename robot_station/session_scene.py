"""One MuJoCo scene for a whole session: the furniture and objects of every motion of a plan, rearranged per motion.

Each motion of a :class:`~robot_station.session_plan.SessionPlan` has its one-task scene
(:func:`robot_station.scene.scene_for_task` at the motion's goal): where the table's front edge is, which stand
holds the box or the place target, where the bottle and the box stand. The session scene holds all of it at once:

- the table is a mocap body (``table``), moved to the motion's front edge;
- every stand and place marker of every motion is its own mocap body (``m<k>_stand<i>``, ``m<k>_marker``, exact
  size for that motion), in place during motion ``k`` and parked under the floor (:data:`PARK_Z_M`) otherwise;
- one bottle and one box (free bodies, as in the one-task scenes), put at the motion's start pose, or, when the
  motion does not use them, parked standing on the floor beside the robot (:data:`BOTTLE_PARK_M`,
  :data:`BOX_PARK_M`) where no hand goes.

A mocap body is static for the physics (it collides with the objects and the arms like the static world, and is
moved only by :meth:`SessionWorld.apply`). Positions in the robot frame (= MuJoCo world) [m].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_station.scene import (
    SceneVariant,
    _object_extents,
    add_bottle_body,
    add_box_body,
    add_static_box,
    build_scene_spec,
    scene_for_task,
)
from robot_station.session_plan import SessionPlan
from shared.task_objects import BOTTLE_HEIGHT_M, BOX_SIZE_M

__all__ = ["ObjectStart", "MotionLayout", "motion_layouts", "build_session_scene_spec", "SessionWorld",
           "PARK_Z_M", "BOTTLE_PARK_M", "BOX_PARK_M"]  # fmt: skip

#: height of a parked stand's or marker's centre: under the floor, out of sight and out of reach [m]
PARK_Z_M = -3.0
#: where an unused bottle / box waits, standing on the floor behind the robot to its left (out of both cameras) [m]
BOTTLE_PARK_M = (-0.45, 0.85, BOTTLE_HEIGHT_M / 2)
BOX_PARK_M = (-0.45, 0.55, BOX_SIZE_M[2] / 2)
_STAND_RGBA = [0.35, 0.4, 0.5, 1]


@dataclass(frozen=True)
class ObjectStart:
    """Where an object starts a motion: centre (x, y, z) [m], upright and aligned with the robot frame, or held
    between the hands (``held``: the position is then where the hands hold it at the motion's start)."""

    position_m: tuple[float, float, float]
    held: bool = False


@dataclass(frozen=True)
class MotionLayout:
    """The furniture and object start poses of one motion.

    Attributes:
        variant: the motion's one-task scene.
        table_center_x_m: x of the table top's centre [m].
        stands: (centre (3,), size (3,)) of each stand [m].
        marker_m: centre of the place marker, or None.
        bottle: the bottle's start, or None (parked).
        box: the box's start, or None (parked).
    """

    variant: SceneVariant
    table_center_x_m: float
    stands: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...]
    marker_m: tuple[float, float, float] | None
    bottle: ObjectStart | None
    box: ObjectStart | None


def _layout(task: str, goal_m) -> MotionLayout:
    v = scene_for_task(task, goal_m)
    stands = tuple((((e[0] + e[1]) / 2, (e[2] + e[3]) / 2, (e[4] + e[5]) / 2), (e[1] - e[0], e[3] - e[2], e[5] - e[4]))
                   for kind, e in _object_extents(v) if kind == "stand")  # fmt: skip
    bottle = box = marker = None
    if v.box_xy_m is not None:
        z0 = v.support_height(v.box_xy_m, v.box_support_height_m)
        box = ObjectStart((v.box_xy_m[0], v.box_xy_m[1], z0 + BOX_SIZE_M[2] / 2))
    if v.bottle_xy_m is not None:
        z0 = (v.support_height(v.bottle_xy_m, v.box_support_height_m) + BOX_SIZE_M[2]) if v.bottle_on_box else v.table_height_m
        bottle = ObjectStart((v.bottle_xy_m[0], v.bottle_xy_m[1], z0 + BOTTLE_HEIGHT_M / 2))
    if v.place_xy_m is not None:
        z0 = v.support_height(v.place_xy_m, v.place_height_m)
        marker = (v.place_xy_m[0], v.place_xy_m[1], z0 + 0.001)
        box = ObjectStart(tuple(float(c) for c in goal_m), held=True)  # type: ignore[arg-type]  # position set at reset
    return MotionLayout(v, v.table_front_x_m + v.table_size_m[0] / 2, stands, marker, bottle, box)


def motion_layouts(plan: SessionPlan) -> tuple[MotionLayout, ...]:
    """The layout of every motion of ``plan``, in order."""
    return tuple(_layout(m.task, m.goal_m) for m in plan.motions)


def build_session_scene_spec(plan: SessionPlan, *, mesh_reduction: float = 0.9,
                             max_image_size: tuple[int, int] = (640, 480)):  # fmt: skip
    """The session scene (module docstring) as an uncompiled ``mujoco.MjSpec``, set up for the plan's first motion."""
    import mujoco

    layouts = motion_layouts(plan)
    first = layouts[0]
    base = SceneVariant("session", "; ".join(f"{m.name}: {m.task}" for m in plan.motions),
                        table_front_x_m=first.variant.table_front_x_m)  # fmt: skip
    spec = build_scene_spec(base, mesh_reduction=mesh_reduction, max_image_size=max_image_size, movable_table=True)
    wb = spec.worldbody
    for k, lay in enumerate(layouts):
        for i, (c, size) in enumerate(lay.stands):
            b = wb.add_body(name=f"m{k}_stand{i}", pos=list(c) if k == 0 else [0.0, 0.0, PARK_Z_M], mocap=True)
            add_static_box(b, f"m{k}_stand{i}", (0.0, 0.0, 0.0), size, _STAND_RGBA)
        if lay.marker_m is not None:
            b = wb.add_body(name=f"m{k}_marker", pos=list(lay.marker_m) if k == 0 else [0.0, 0.0, PARK_Z_M], mocap=True)
            b.add_geom(name=f"m{k}_marker", type=mujoco.mjtGeom.mjGEOM_BOX, size=[BOX_SIZE_M[0] / 2, BOX_SIZE_M[1] / 2, 0.001],
                       rgba=[0.2, 0.8, 0.3, 0.6], contype=0, conaffinity=0)  # fmt: skip
    if any(lay.bottle is not None for lay in layouts):
        add_bottle_body(wb, first.bottle.position_m if first.bottle is not None else BOTTLE_PARK_M)
    if any(lay.box is not None for lay in layouts):
        add_box_body(wb, first.box.position_m if first.box is not None and not first.box.held else BOX_PARK_M)
    return spec


class SessionWorld:
    """Moves a compiled session scene's furniture and objects to one motion's layout.

    Args:
        plan: the session plan the scene was built for.
        model: the compiled ``mujoco.MjModel`` of :func:`build_session_scene_spec` (same plan).
    """

    def __init__(self, plan: SessionPlan, model) -> None:
        self.plan = plan
        self.layouts = motion_layouts(plan)
        m = model
        self._table = int(m.body_mocapid[m.body("table").id])
        self._mocap: list[list[tuple[int, tuple[float, float, float]]]] = []
        for k, lay in enumerate(self.layouts):
            items = [(int(m.body_mocapid[m.body(f"m{k}_stand{i}").id]), c) for i, (c, _) in enumerate(lay.stands)]
            if lay.marker_m is not None:
                items.append((int(m.body_mocapid[m.body(f"m{k}_marker").id]), lay.marker_m))
            self._mocap.append(items)
        self._free: dict[str, tuple[int, int]] = {}
        for name in ("bottle", "box"):
            try:
                j = m.joint(f"{name}_free")
            except KeyError:
                continue
            self._free[name] = (int(m.jnt_qposadr[j.id]), int(m.jnt_dofadr[j.id]))

    def has(self, name: str) -> bool:
        """Whether the scene has the object ``name`` (``"bottle"``, ``"box"``)."""
        return name in self._free

    def apply(self, k: int, data, *, box_held_at_m: np.ndarray | None = None) -> None:
        """Put the furniture and objects of motion ``k`` in place in ``data`` (positions only; call
        ``mj_forward`` after). A held box goes to ``box_held_at_m`` (3,) [m] (between the hands), upright."""
        lay = self.layouts[k]
        data.mocap_pos[self._table] = [lay.table_center_x_m, 0.0, 0.0]
        for j, items in enumerate(self._mocap):
            for mid, c in items:
                data.mocap_pos[mid] = c if j == k else (0.0, 0.0, PARK_Z_M)
        for name, start, park in (("bottle", lay.bottle, BOTTLE_PARK_M), ("box", lay.box, BOX_PARK_M)):
            if name not in self._free:
                continue
            if start is None:
                pos = np.asarray(park, dtype=float)
            elif start.held:
                pos = np.asarray(box_held_at_m if box_held_at_m is not None else start.position_m, dtype=float)
            else:
                pos = np.asarray(start.position_m, dtype=float)
            qa, da = self._free[name]
            data.qpos[qa : qa + 3] = pos
            data.qpos[qa + 3 : qa + 7] = (1.0, 0.0, 0.0, 0.0)
            data.qvel[da : da + 6] = 0.0

    def start_pose(self, k: int, name: str) -> ObjectStart | None:
        """Where object ``name`` starts motion ``k`` (None: parked)."""
        lay = self.layouts[k]
        return lay.bottle if name == "bottle" else lay.box
