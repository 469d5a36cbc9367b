"""The MuJoCo scene, composed in code: floor, table, bottle, box, optional obstacles, cameras, and the robot.

All positions are in the robot frame (x forward, y left, z up, origin on the floor midway between the feet),
which is also MuJoCo's world frame. A scene *variant* fixes where things are for one of the paper's tasks;
the objects stand where the operator's task plans aim (one definition, :mod:`shared.task_objects`), so that a
motion of a task reaches its object (:func:`scene_for_task`, :func:`scene_for_trajectory` for a generated
trajectory's own goal, e.g. a Goals dataset bottle). Variants are registered by name (:data:`SCENE_VARIANTS`),
built for a task and goal (``"Task@x,y,z"``) or loaded from a JSON file holding the same fields as
:class:`SceneVariant` (see ``deploy/scenes/``).

Collision classes (MuJoCo makes a contact between two geoms when the ``contype`` of either shares a bit with
the ``conaffinity`` of the other): the movable objects (box, bottle; contype 1, conaffinity 3) touch
everything; the static world (floor, table, stands, obstacles; contype 1, conaffinity 1) touches the objects
and the arms; the forearms, wrists and hands (:data:`ARM_LINKS`; contype 2, conaffinity 1) touch the objects
and the static world, so a hand pushed onto the table stops on it; the rest of the robot (contype 2,
conaffinity 0) touches the objects only: the base is held kinematically, so the feet need no floor contact.
Robot self-collision is off. A robot geom collides as the convex hull of its (decimated) mesh.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from robot_station.model import JOINT_NAMES, mujoco_urdf_text
from shared.errors import ConfigError, SimulationError
from shared.task_objects import (
    BOTTLE_HEIGHT_M,
    BOTTLE_RADIUS_M,
    BOX_SIZE_M,
    TABLE_FRONT_X_M,
    TABLE_TOP_Z_M,
    TASK_GOALS_M,
    bottle_xy_from_grasp,
    task_goal_m,
    task_kind,
)

__all__ = [
    "Obstacle",
    "SceneVariant",
    "SCENE_VARIANTS",
    "scene_variant",
    "load_scene_variant",
    "scene_for_task",
    "scene_for_trajectory",
    "scene_for_tasks",
    "split_scene_list",
    "TASK_SCENES",
    "build_scene_spec",
    "ROBOT_PREFIX",
    "ARM_LINKS",
    "HEAD_CAMERA",
    "EXTERNAL_CAMERA",
    "BOX_SIZE_M",
    "BOTTLE_RADIUS_M",
    "BOTTLE_HEIGHT_M",
]

ROBOT_PREFIX = "icub/"
HEAD_CAMERA = "head"
EXTERNAL_CAMERA = "external"

BOX_MASS_KG = 0.3
BOTTLE_MASS_KG = 0.3
#: low stand, mid stand and shelf top heights follow from the goals; their footprint (x, y) [m]
STAND_FOOTPRINT_M = (0.16, 0.26)
#: the box under a bottle is this far from the bottle's axis (x, y) [m]: the bottle's foot stays on the box
#: top, and the box's right edge (y = -0.14 m) clears the right hand's fingers at rest (to y = -0.133 m; hand at
#: (0.137, -0.164, 0.559) m, see ``robot_station.controller.DEFAULT_STANCE``)
BOX_UNDER_BOTTLE_OFFSET_M = (0.02, 0.06)
#: a goal this close to its task's nominal height keeps the task's support (stand, shelf or table) [m]
SUPPORT_SNAP_M = 0.04
#: where the table's front edge goes when a stand in front of it holds the object [m]
TABLE_FRONT_BEHIND_STAND_X_M = 0.50

_ROBOT_CONTYPE, _ROBOT_CONAFFINITY = 2, 0
_OBJECT_CONTYPE, _OBJECT_CONAFFINITY = 1, 3
_STATIC_CONTYPE, _STATIC_CONAFFINITY = 1, 1
_ARM_CONTYPE, _ARM_CONAFFINITY = 2, 1
#: the robot's links that touch the static world (table, stands, obstacles) as well as the objects
ARM_LINKS: tuple[str, ...] = ("l_forearm", "l_wrist_1", "l_hand", "r_forearm", "r_wrist_1", "r_hand")


@dataclass(frozen=True)
class Obstacle:
    """A static box the hands should go around (it blocks objects, not the robot).

    Attributes:
        center: (x, y, z) of the box centre [m].
        size: full extents (x, y, z) [m].
    """

    center: tuple[float, float, float]
    size: tuple[float, float, float]

    def __post_init__(self) -> None:
        if len(self.center) != 3 or len(self.size) != 3 or min(self.size) <= 0:
            raise ConfigError(f"obstacle needs a 3-vector centre and a positive 3-vector size, got {self!r}")


@dataclass(frozen=True)
class SceneVariant:
    """Where things are for one task (robot frame, metres).

    Attributes:
        name: variant name.
        description: what the task is.
        table_front_x_m: x of the table's front edge (the side facing the robot).
        table_height_m: height of the table top.
        table_size_m: (depth along x, width along y) of the table top.
        bottle_xy_m: bottle position on its support, or ``None`` for no bottle.
        bottle_on_box: the bottle stands on top of the box instead of the table.
        box_xy_m: box position, or ``None`` for no box.
        box_support_height_m: height of the surface the box rests on (a stand is added when it is not the table).
        place_xy_m: where the box is to be put down (a marker), or ``None``.
        place_height_m: height of the surface it is put down on (a stand is added when it is not the table).
        obstacles: static obstacles.
    """

    name: str
    description: str = ""
    table_front_x_m: float = TABLE_FRONT_X_M
    table_height_m: float = TABLE_TOP_Z_M
    table_size_m: tuple[float, float] = (0.50, 0.90)
    bottle_xy_m: tuple[float, float] | None = None
    bottle_on_box: bool = False
    box_xy_m: tuple[float, float] | None = None
    box_support_height_m: float | None = None
    place_xy_m: tuple[float, float] | None = None
    place_height_m: float | None = None
    obstacles: tuple[Obstacle, ...] = ()

    def __post_init__(self) -> None:
        if not self.name:
            raise ConfigError("a scene variant needs a name")
        if not 0.12 <= self.table_front_x_m <= 1.5:
            raise ConfigError(f"table_front_x_m must be in [0.12, 1.5] m (the feet reach 0.11 m), got {self.table_front_x_m!r}")
        if not 0.2 <= self.table_height_m <= 1.2:
            raise ConfigError(f"table_height_m must be in [0.2, 1.2] m, got {self.table_height_m!r}")
        if self.bottle_on_box and self.box_xy_m is None:
            raise ConfigError(f"scene {self.name!r}: bottle_on_box needs a box")
        obstacles = tuple(o if isinstance(o, Obstacle) else Obstacle(**o) for o in self.obstacles)
        object.__setattr__(self, "obstacles", obstacles)

    def support_height(self, xy: Sequence[float] | None, height: float | None) -> float:
        return self.table_height_m if height is None else float(height)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> "SceneVariant":
        known = set(cls.__dataclass_fields__)
        unknown = [k for k in data if k not in known]
        if unknown:
            raise ConfigError(f"scene file has unknown fields {unknown}; valid: {sorted(known)}")
        d = dict(data)
        for k in ("table_size_m", "bottle_xy_m", "box_xy_m", "place_xy_m"):
            if d.get(k) is not None:
                d[k] = tuple(float(x) for x in d[k])
        d["obstacles"] = tuple(Obstacle(tuple(o["center"]), tuple(o["size"])) for o in d.get("obstacles", ()))
        return cls(**d)

    def to_mapping(self) -> dict[str, Any]:
        return asdict(self)


#: task -> name of its registered scene variant
TASK_SCENES: Mapping[str, str] = {
    "BottleTable": "bottle_table",
    "BottleBox": "bottle_box",
    "PickBoxLow": "box_low",
    "PickBoxMid": "box_mid",
    "PickBoxTable": "box_table",
    "PlaceBoxDown": "place_down",
    "PlaceBoxTable": "place_table",
    "PlaceBoxSide": "place_side",
    "PlaceBoxHigh": "place_high",
}

_TASK_DESCRIPTIONS = {
    "BottleTable": "reach the bottle standing on the table",
    "BottleBox": "reach the bottle standing on a box on the table",
    "PickBoxLow": "pick the box from a low stand in front of the table",
    "PickBoxMid": "pick the box from a stand lower than the table",
    "PickBoxTable": "pick the box from the table",
    "PlaceBoxDown": "put the box down on a low stand in front of the table",
    "PlaceBoxTable": "put the box down further on the table",
    "PlaceBoxSide": "put the box down on the table, to the robot's right",
    "PlaceBoxHigh": "put the box on a shelf above the table",
}


def scene_for_task(task: str, goal_m: Sequence[float] | None = None, *, name: str | None = None) -> SceneVariant:
    """The scene in which a motion of ``task`` aimed at ``goal_m`` reaches its object.

    The goal is what the operator's task plan aims at (:mod:`shared.task_objects`): a bottle grasp point, or
    the centre of the box picked up or put down; a trajectory records its own in ``meta["goal_m"]``. A box
    or place target below the table top stands on a stand in front of the table, which then moves back to
    :data:`TABLE_FRONT_BEHIND_STAND_X_M`; above it, on a stand on the table. Placing motions start with the
    box already held (at :data:`shared.task_objects.BOX_CARRY_M`), which the simulation cannot start with, so
    their scene has the place target (a stand and a marker) and no box.

    Args:
        task: task name (Table I).
        goal_m: (x, y, z) goal in the robot frame [m]; default the task's nominal one.
        name: variant name; default the task's registered variant name.
    """
    kind = task_kind(task)
    nominal = task_goal_m(task)
    g = tuple(float(v) for v in (nominal if goal_m is None else goal_m))
    if len(g) != 3:
        raise ConfigError(f"a goal is an (x, y, z) position [m], got {goal_m!r}")
    # the furniture does not follow the trial-to-trial scatter of the goal's height (about 1 cm): within
    # SUPPORT_SNAP_M of the nominal height, the object stands on the task's own support
    z_support = nominal[2] if abs(g[2] - nominal[2]) <= SUPPORT_SNAP_M else g[2]
    label = name or TASK_SCENES[task]
    desc = f"{task}: {_TASK_DESCRIPTIONS[task]} (goal at ({g[0]:.3f}, {g[1]:.3f}, {g[2]:.3f}) m)"
    if kind == "bottle":
        return SceneVariant(label, desc, bottle_xy_m=bottle_xy_from_grasp(g))
    if kind == "bottle_on_box":
        xy = bottle_xy_from_grasp(g)
        # the bottle's mid-height is the grasp height; the box under it stands on the table
        support_z = z_support - BOTTLE_HEIGHT_M / 2 - BOX_SIZE_M[2]
        box_xy = (xy[0] + BOX_UNDER_BOTTLE_OFFSET_M[0], xy[1] + BOX_UNDER_BOTTLE_OFFSET_M[1])
        return SceneVariant(label, desc, bottle_xy_m=xy, box_xy_m=box_xy, bottle_on_box=True,
                            box_support_height_m=_support_or_table(support_z))  # fmt: skip
    support_z = z_support - BOX_SIZE_M[2] / 2
    front = TABLE_FRONT_BEHIND_STAND_X_M if support_z < TABLE_TOP_Z_M - 1e-9 else TABLE_FRONT_X_M
    if kind == "pick":
        return SceneVariant(label, desc, table_front_x_m=front, box_xy_m=(g[0], g[1]),
                            box_support_height_m=_support_or_table(support_z))  # fmt: skip
    return SceneVariant(label, desc, table_front_x_m=front, place_xy_m=(g[0], g[1]),
                        place_height_m=_support_or_table(support_z))  # fmt: skip


def _support_or_table(z: float) -> float | None:
    """``None`` (the table top) when ``z`` is the table's height within 1 mm, else ``z`` [m]."""
    return None if abs(z - TABLE_TOP_Z_M) < 1e-3 else round(float(z), 6)


def scene_for_trajectory(task: str, meta: Mapping[str, Any], *, name: str | None = None) -> SceneVariant:
    """:func:`scene_for_task` at the goal a generated trajectory recorded (``meta["goal_m"]``).

    A Goals dataset trajectory puts the bottle where its manifest's ``bottle_xy_m`` says; a Multiple Tasks
    one puts the object where that trial's scatter put it.
    """
    if "goal_m" not in meta:
        raise ConfigError(f"trajectory of {task!r} has no goal_m in its meta; it was not generated by the operator model")
    return scene_for_task(task, meta["goal_m"], name=name)


#: objects of two tasks closer than this in every axis count as overlapping (contact penetration, settling) [m]
SCENE_OVERLAP_TOLERANCE_M = 0.005


def scene_for_tasks(goals: Sequence[tuple[str, Sequence[float] | None]], *, name: str = "session") -> SceneVariant:
    """One scene holding the objects of every ``(task, goal_m)`` in ``goals`` where each task expects them.

    Each task's scene is :func:`scene_for_task` at its goal; the merged scene has the bottle of the bottle task,
    the box of the pick task (or of the bottle-on-box task) and the place target of the place task. A placing
    task's box is the one a pick task of the same list put in the hands (alone, it has no box, as in
    :func:`scene_for_task`). Tasks of the same kind, or objects of two tasks that would occupy the same place,
    cannot share one scene.

    Args:
        goals: (task, goal) pairs, a goal being (x, y, z) in the robot frame [m] or ``None`` for the nominal one.
        name: the merged variant's name.

    Raises:
        ConfigError: two tasks need the same kind of object, the table's front edge at different places, or
            objects in the same place; the message names both tasks.
    """
    if not goals:
        raise ConfigError("scene_for_tasks needs at least one (task, goal) pair")
    scenes = [(task, scene_for_task(task, goal)) for task, goal in goals]
    front = {v.table_front_x_m for _, v in scenes}
    if len(front) > 1:
        by = ", ".join(f"{t} at {v.table_front_x_m:.2f} m" for t, v in scenes)
        raise ConfigError(f"these tasks need the table's front edge in different places ({by}): a stand in front of the "
                          "table moves it back; play them in separate sessions (one robot scene each)")  # fmt: skip
    fields: dict[str, Any] = {}
    owner: dict[str, str] = {}
    for task, v in scenes:
        for group, keys in (("bottle", ("bottle_xy_m", "bottle_on_box")), ("box", ("box_xy_m", "box_support_height_m")),
                            ("place target", ("place_xy_m", "place_height_m"))):  # fmt: skip
            if getattr(v, keys[0]) is None:
                continue
            if group in owner:
                raise ConfigError(f"{owner[group]} and {task} both need a {group}; a scene holds one: play them in "
                                  "separate sessions")  # fmt: skip
            owner[group] = task
            fields.update({k: getattr(v, k) for k in keys})
    boxes = [(task, kind, b) for task, v in scenes for kind, b in _object_extents(v)]
    for i, (ta, ka, a) in enumerate(boxes):
        for tb, kb, b in boxes[i + 1 :]:
            if {ka, kb} == {"box", "place"}:
                continue  # the box picked up is the one put down there
            if ta != tb and all(min(a[k + 1], b[k + 1]) - max(a[k], b[k]) > SCENE_OVERLAP_TOLERANCE_M for k in (0, 2, 4)):
                raise ConfigError(f"the objects of {ta} and {tb} would overlap (x, y, z extents {np.round(a, 3).tolist()} "
                                  f"and {np.round(b, 3).tolist()} m); choose goals further apart or play them in "
                                  "separate sessions")  # fmt: skip
    desc = "; ".join(v.description for _, v in scenes)
    return SceneVariant(name, desc, table_front_x_m=front.pop(), **fields)


def _object_extents(v: SceneVariant) -> list[tuple[str, tuple[float, float, float, float, float, float]]]:
    """(kind, axis-aligned extents (x_min, x_max, y_min, y_max, z_min, z_max) [m]) of the objects, stands and
    place target of a one-task variant; kinds ``"box"``, ``"bottle"``, ``"stand"``, ``"place"`` (the volume of
    the box put down there)."""
    out: list[tuple[str, tuple[float, float, float, float, float, float]]] = []

    def add(kind, xy, size, z0, z1):
        out.append((kind, (xy[0] - size[0] / 2, xy[0] + size[0] / 2, xy[1] - size[1] / 2, xy[1] + size[1] / 2, z0, z1)))

    def stand(xy, top):
        base = v.table_height_m if (_on_table(v, xy) and top >= v.table_height_m) else 0.0
        if top - base > 1e-6:
            add("stand", xy, STAND_FOOTPRINT_M, base, top)

    if v.box_xy_m is not None:
        z0 = v.support_height(v.box_xy_m, v.box_support_height_m)
        stand(v.box_xy_m, z0)
        add("box", v.box_xy_m, BOX_SIZE_M, z0, z0 + BOX_SIZE_M[2])
    if v.bottle_xy_m is not None:
        z0 = (v.support_height(v.box_xy_m, v.box_support_height_m) + BOX_SIZE_M[2]) if v.bottle_on_box else v.table_height_m
        add("bottle", v.bottle_xy_m, (2 * BOTTLE_RADIUS_M, 2 * BOTTLE_RADIUS_M), z0, z0 + BOTTLE_HEIGHT_M)
    if v.place_xy_m is not None:
        z0 = v.support_height(v.place_xy_m, v.place_height_m)
        stand(v.place_xy_m, z0)
        add("place", v.place_xy_m, BOX_SIZE_M, z0, z0 + BOX_SIZE_M[2])
    return out


#: scene variants by name (the paper's tasks, METHOD.md "Datasets"): one per task at its nominal goal
SCENE_VARIANTS: Mapping[str, SceneVariant] = {
    v.name: v
    for v in (
        SceneVariant("table_only", "the table alone: free reaching (benchmarks)"),
        *(scene_for_task(task) for task in TASK_GOALS_M),
        SceneVariant(
            "obstacles", "Obstacles: reach the bottle on the table around obstacles between the robot and it",
            bottle_xy_m=bottle_xy_from_grasp(TASK_GOALS_M["BottleTable"]),
            obstacles=(Obstacle((0.24, -0.02, 0.56), (0.04, 0.08, 0.12)),
                       Obstacle((0.32, -0.20, 0.54), (0.04, 0.06, 0.08))),
        ),
    )
}  # fmt: skip


def scene_variant(name: str) -> SceneVariant:
    """The registered variant called ``name``; raises ConfigError listing the valid names."""
    try:
        return SCENE_VARIANTS[name]
    except KeyError:
        raise ConfigError(f"unknown scene variant {name!r}; valid: {', '.join(SCENE_VARIANTS)}") from None


def load_scene_variant(name_or_path: str | os.PathLike[str]) -> SceneVariant:
    """A registered variant by name, a task's scene, or one read from a JSON file (fields of :class:`SceneVariant`).

    ``"PickBoxMid"`` is the task's scene at its nominal goal; ``"BottleTable@0.25,-0.20,0.60"`` the task's scene
    at that goal (x, y, z in the robot frame [m]; a trajectory's ``meta["goal_m"]``, see :func:`scene_for_task`).
    """
    s = str(name_or_path)
    if s in SCENE_VARIANTS:
        return SCENE_VARIANTS[s]
    task, sep, goal = s.partition("@")
    if task in TASK_GOALS_M:
        if not sep:
            return scene_for_task(task)
        try:
            g = tuple(float(v) for v in goal.split(","))
        except ValueError:
            raise ConfigError(f"scene {s!r}: the goal after '@' is x,y,z in metres, e.g. {task}@0.27,-0.11,0.60") from None
        return scene_for_task(task, g, name=f"{TASK_SCENES[task]}_at_goal")
    p = Path(s)
    if p.suffix == ".json" or p.exists():
        try:
            data = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ConfigError(f"cannot read scene file {s}: {e}") from e
        return SceneVariant.from_mapping(data)
    return scene_variant(s)


def split_scene_list(text: str) -> list[str]:
    """``"bottle_table,PickBoxMid@0.27,0.0,0.49,place_high"`` -> the three scenes: a comma-separated list of
    scene names, task specs and files, where a task spec's goal keeps its own commas (a goal coordinate starts
    with a digit, a sign or a point; a name does not)."""
    return [p for p in re.split(r",(?![-+.\d])", text) if p]


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).reshape(9))
    return q


def _look_at(eye: Sequence[float], target: Sequence[float]) -> np.ndarray:
    """Quaternion of a MuJoCo camera at ``eye`` looking at ``target`` with world z up (camera looks along -z)."""
    e, t = np.asarray(eye, float), np.asarray(target, float)
    back = (e - t) / np.linalg.norm(e - t)
    right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    return _quat_from_matrix(np.column_stack([right, up, back]))


#: head camera pose in the ``head`` frame (x = robot left, y = up, z = forward): eye height/forward offset [m]
#: and downward tilt [rad] added to the neck's own pitch
HEAD_CAMERA_POS_M = (0.0, 0.06, 0.07)
HEAD_CAMERA_TILT_RAD = 0.5
HEAD_CAMERA_FOVY_DEG = 70.0


def build_scene_spec(variant: SceneVariant, *, mesh_reduction: float = 0.9, max_image_size: tuple[int, int] = (640, 480),
                     movable_table: bool = False):
    """Compose the scene for ``variant`` as an ``mujoco.MjSpec`` (not compiled).

    The robot is attached with the prefix :data:`ROBOT_PREFIX`; its ``root_link`` is a mocap body, so the
    simulation holds the base exactly on the controller's base pose. One position actuator per joint is added by
    :mod:`robot_station.simulation` (gains are a simulation setting, not a scene one).

    Args:
        variant: where things are.
        mesh_reduction: fraction of mesh triangles removed for rendering speed.
        max_image_size: (width, height) of the largest offscreen image [px].
        movable_table: the table is a mocap body ``table`` (origin on the floor under the top's centre) that a
            session moves between motions (:mod:`robot_station.session_scene`), instead of static world geoms.
    """
    import mujoco

    spec = mujoco.MjSpec()
    spec.modelname = f"prescient_{variant.name}"
    spec.compiler.fusestatic = True  # the URDF's own setting is lost after attach
    spec.option.timestep = 0.002
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.visual.global_.offwidth = max(640, int(max_image_size[0]))
    spec.visual.global_.offheight = max(480, int(max_image_size[1]))
    spec.visual.quality.shadowsize = 0  # shadows off: CPU rendering cost (STACK.md)
    # no multisampling: Mesa's software rasteriser pays for every sample (320x240, 2-core x86_64 VM: external
    # camera 18.8 -> 8.2 ms, head 9.5 -> 4.8 ms per frame; at that size the edges look the same once in JPEG)
    spec.visual.quality.offsamples = 0
    spec.visual.headlight.ambient = [0.45, 0.45, 0.45]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]

    wb = spec.worldbody
    wb.add_light(pos=[0.5, -0.5, 2.5], dir=[-0.2, 0.2, -1.0], castshadow=False, diffuse=[0.5, 0.5, 0.5])
    tex = spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                           rgb1=[0.32, 0.34, 0.36], rgb2=[0.26, 0.28, 0.30], width=64, height=64)  # fmt: skip
    mat = spec.add_material(name="floor")
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    mat.texrepeat = [8, 8]
    wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[4, 4, 0.1], material="floor",
                contype=_STATIC_CONTYPE, conaffinity=_STATIC_CONAFFINITY)  # fmt: skip

    def static_box(name: str, center, size, rgba):
        add_static_box(wb, name, center, size, rgba)

    # the table: a top and four legs
    depth, width = variant.table_size_m
    h = variant.table_height_m
    cx = variant.table_front_x_m + depth / 2
    wood = [0.55, 0.38, 0.22, 1]
    table = wb.add_body(name="table", pos=[cx, 0.0, 0.0], mocap=True) if movable_table else wb
    x0 = 0.0 if movable_table else cx
    add_static_box(table, "table_top", (x0, 0.0, h - 0.015), (depth, width, 0.03), wood)
    for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        add_static_box(table, f"table_leg{i}", (x0 + sx * (depth / 2 - 0.03), sy * (width / 2 - 0.03), (h - 0.03) / 2),
                       (0.04, 0.04, h - 0.03), wood)  # fmt: skip

    def stand(name: str, xy, top_z: float):
        """A support whose top is at top_z: on the table if it stands above the table, else on the floor."""
        base = h if (_on_table(variant, xy) and top_z >= h) else 0.0
        if top_z - base < 1e-6:
            return
        static_box(name, (xy[0], xy[1], (base + top_z) / 2), (0.16, 0.26, top_z - base), [0.35, 0.4, 0.5, 1])

    for i, o in enumerate(variant.obstacles):
        static_box(f"obstacle{i}", o.center, o.size, [0.8, 0.25, 0.2, 1])

    if variant.box_xy_m is not None:
        z0 = variant.support_height(variant.box_xy_m, variant.box_support_height_m)
        stand("box_stand", variant.box_xy_m, z0)
        add_box_body(wb, (variant.box_xy_m[0], variant.box_xy_m[1], z0 + BOX_SIZE_M[2] / 2))
    if variant.bottle_xy_m is not None:
        if variant.bottle_on_box:
            z0 = variant.support_height(variant.box_xy_m, variant.box_support_height_m) + BOX_SIZE_M[2]
        else:
            z0 = variant.table_height_m
        add_bottle_body(wb, (variant.bottle_xy_m[0], variant.bottle_xy_m[1], z0 + BOTTLE_HEIGHT_M / 2))
    if variant.place_xy_m is not None:
        z0 = variant.support_height(variant.place_xy_m, variant.place_height_m)
        stand("place_stand", variant.place_xy_m, z0)
        wb.add_site(name="place_marker", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[*variant.place_xy_m, z0 + 0.001],
                    size=[BOX_SIZE_M[0] / 2, BOX_SIZE_M[1] / 2, 0.001], rgba=[0.2, 0.8, 0.3, 0.6])  # fmt: skip

    # external camera: front-right of the robot, looking at the hands' workspace
    eye, target = (1.35, -0.95, 1.15), (0.22, 0.0, 0.55)
    wb.add_camera(name=EXTERNAL_CAMERA, pos=list(eye), quat=list(_look_at(eye, target)), fovy=45.0)

    _attach_robot(spec, mesh_reduction)
    return spec


def add_static_box(parent, name: str, center, size, rgba) -> None:
    """A static box geom (furniture: touches the objects and the arms) of full extents ``size`` [m] at ``center``
    in ``parent``'s frame (the world body, or a mocap body of a session's furniture)."""
    import mujoco

    parent.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, pos=list(center), size=[s / 2 for s in size],
                    rgba=rgba, contype=_STATIC_CONTYPE, conaffinity=_STATIC_CONAFFINITY)  # fmt: skip


def add_box_body(worldbody, pos) -> None:
    """The box (free body ``box``, geom ``box``) with its centre at ``pos`` (x, y, z) [m], and its grip (mocap
    body ``box_grip``)."""
    import mujoco

    # the grip: a mocap body (no geom) the two hands carry, to which the grasped box is welded
    worldbody.add_body(name="box_grip", pos=list(pos), mocap=True)
    b = worldbody.add_body(name="box", pos=list(pos))
    b.add_freejoint(name="box_free")
    b.add_geom(name="box", type=mujoco.mjtGeom.mjGEOM_BOX, size=[s / 2 for s in BOX_SIZE_M], mass=BOX_MASS_KG,
               rgba=[0.85, 0.65, 0.3, 1], contype=_OBJECT_CONTYPE, conaffinity=_OBJECT_CONAFFINITY,
               friction=[1.2, 0.01, 0.001], condim=4)  # fmt: skip


def add_bottle_body(worldbody, pos) -> None:
    """The bottle (free body ``bottle``, geom ``bottle``, axis vertical) with its centre at ``pos`` [m], and its
    grip (mocap body ``bottle_grip``)."""
    import mujoco

    # the grip: a mocap body (no geom) a grasping hand carries, to which the grasped bottle is welded
    # (robot_station/simulation.py: the bottle is held upright)
    worldbody.add_body(name="bottle_grip", pos=list(pos), mocap=True)
    b = worldbody.add_body(name="bottle", pos=list(pos))
    b.add_freejoint(name="bottle_free")
    b.add_geom(name="bottle", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[BOTTLE_RADIUS_M, BOTTLE_HEIGHT_M / 2, 0],
               mass=BOTTLE_MASS_KG, rgba=[0.2, 0.55, 0.85, 1], contype=_OBJECT_CONTYPE,
               conaffinity=_OBJECT_CONAFFINITY)  # fmt: skip


def _on_table(variant: SceneVariant, xy) -> bool:
    depth, width = variant.table_size_m
    return variant.table_front_x_m <= xy[0] <= variant.table_front_x_m + depth and abs(xy[1]) <= width / 2


def _attach_robot(spec, mesh_reduction: float) -> None:
    import mujoco

    try:
        robot = mujoco.MjSpec.from_string(mujoco_urdf_text(mesh_reduction=mesh_reduction))
    except Exception as e:  # mujoco raises ValueError on parse errors
        raise SimulationError(f"MuJoCo could not load the iCub URDF: {e}") from e
    frame = spec.worldbody.add_frame()
    spec.attach(robot, prefix=ROBOT_PREFIX, frame=frame)
    root = spec.body(ROBOT_PREFIX + "root_link")
    if root is None:
        raise SimulationError("the attached robot has no root_link body; the URDF changed?")
    root.mocap = True
    grey = [0.82, 0.82, 0.84, 1]
    for g in spec.geoms:
        if g.name.startswith(ROBOT_PREFIX) or _belongs_to_robot(g):
            arm = g.parent is not None and g.parent.name.removeprefix(ROBOT_PREFIX) in ARM_LINKS
            g.contype, g.conaffinity = (_ARM_CONTYPE, _ARM_CONAFFINITY) if arm else (_ROBOT_CONTYPE, _ROBOT_CONAFFINITY)
            g.rgba = grey
    for b in spec.bodies:
        if b.name.startswith(ROBOT_PREFIX):
            b.gravcomp = 1.0  # gravity compensation of every robot body (the real iCub's low-level control)
    # the head camera, in the head frame (x = robot left, y = up, z = forward); a MuJoCo camera looks along its
    # -z with y up, so camera x = -head x, camera y = head y, camera z = -head z, then tilted down
    head = spec.body(ROBOT_PREFIX + "head")
    a = HEAD_CAMERA_TILT_RAD
    R0 = np.array([[-1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]])
    Rx = np.array([[1, 0, 0], [0, np.cos(-a), -np.sin(-a)], [0, np.sin(-a), np.cos(-a)]])
    head.add_camera(name=HEAD_CAMERA, pos=list(HEAD_CAMERA_POS_M), quat=list(_quat_from_matrix(R0 @ Rx)),
                    fovy=HEAD_CAMERA_FOVY_DEG)  # fmt: skip
    for name in JOINT_NAMES:
        if spec.joint(ROBOT_PREFIX + name) is None:
            raise SimulationError(f"joint {name!r} missing in the MuJoCo model")


def _belongs_to_robot(geom) -> bool:
    b = geom.parent
    while b is not None and b.name not in ("world", ""):
        if b.name.startswith(ROBOT_PREFIX):
            return True
        b = b.parent
    return False
