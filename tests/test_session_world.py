"""A scene that follows the session (real MuJoCo and PlaCo): every motion's furniture and object set up before it.

The plan holds one motion of each of the paper's nine tasks at its nominal goal, so one scene has a bottle, a box,
the table moved between its two places, every stand and place marker. Before each motion the objects are knocked
about (thrown, moved away), then the scene is set up for it and settles 0.5 s with the robot at rest: each object
must be back within 1 mm of its start pose, a placing motion's box held.
"""

from __future__ import annotations

import numpy as np
import pytest

from robot_station.session_plan import PlannedMotion, SessionPlan
from robot_station.session_scene import PARK_Z_M
from shared.task_objects import TASK_GOALS_M

TASKS = ("BottleTable", "PickBoxMid", "PlaceBoxTable", "BottleBox", "PickBoxLow", "PlaceBoxHigh", "PickBoxTable",
         "PlaceBoxDown", "PlaceBoxSide")  # fmt: skip


def _plan() -> SessionPlan:
    return SessionPlan(tuple(PlannedMotion(f"m{i}", t, TASK_GOALS_M[t], 10.0 * i + 5, 10.0 * i + 6, 10.0 * i + 9,
                                           10.0 * i + 10) for i, t in enumerate(TASKS)))  # fmt: skip


@pytest.fixture(scope="module")
def station():
    from robot_station.station import RobotStation, StationConfig

    return RobotStation(StationConfig(cameras=(), telemetry=False, session_plan=_plan()))


def _rest(st, n: int) -> None:
    q = st.controller.joint_positions()
    T = st.controller.robot.get_T_world_fbase().copy()
    for _ in range(n):
        st.sim.step(q, np.zeros_like(q), T)


@pytest.mark.parametrize("k", range(len(TASKS)), ids=TASKS)
def test_setting_up_a_motion_puts_its_objects_back_within_1_mm(station, k):
    sim = station.sim
    d = sim.data
    for name in ("bottle", "box"):  # knock the objects about: thrown across the scene
        qa = sim.model.jnt_qposadr[sim.model.joint(f"{name}_free").id]
        da = sim.model.jnt_dofadr[sim.model.joint(f"{name}_free").id]
        d.qpos[qa : qa + 3] += (0.2, -0.1, 0.05)
        d.qvel[da : da + 6] = (1.0, 0.5, 2.0, 3.0, 0.0, 1.0)
    _rest(station, 20)
    sim.set_up_motion(k)
    _rest(station, 50)
    for name in ("bottle", "box"):
        start = sim.world.start_pose(k, name)
        p, tilt = sim.object_pose(name)
        if start is None:  # not used by this motion: parked standing on the floor, away from the hands
            assert p[2] < 0.25 and np.hypot(p[0], p[1]) > 0.6, (name, p)
        elif start.held:
            lh, rh = sim.hand_positions()
            assert sim.grasped, "a placing motion starts with the box held"
            assert np.linalg.norm(p - (lh + rh) / 2) < 1e-3, (p, (lh + rh) / 2)
        else:
            assert np.linalg.norm(p - start.position_m) < 1e-3, (name, p, start.position_m)
            assert tilt < 1.0
    if TASKS[k].startswith("Pick") or TASKS[k].startswith("Bottle"):
        assert not sim.grasped


def test_only_the_motions_own_stands_are_in_place_and_the_table_follows_it(station):
    from robot_station.session_scene import motion_layouts

    sim = station.sim
    m, d = sim.model, sim.data
    layouts = motion_layouts(sim.plan)
    for k, lay in enumerate(layouts):
        sim.set_up_motion(k)
        table = m.body("table").id
        assert d.mocap_pos[m.body_mocapid[table]][0] == pytest.approx(lay.table_center_x_m)
        for j, other in enumerate(layouts):
            for i, (c, _) in enumerate(other.stands):
                z = d.mocap_pos[m.body_mocapid[m.body(f"m{j}_stand{i}").id]][2]
                assert z == pytest.approx(c[2] if j == k else PARK_Z_M)
    assert {lay.table_center_x_m for lay in layouts} == {0.45, 0.75}  # the table's two places: 0.20 and 0.50 m front


@pytest.mark.slow
def test_a_bottle_left_alone_in_a_session_scene_stays_upright_60_s_with_the_robot_at_rest():
    from robot_station.station import RobotStation, StationConfig

    st = RobotStation(StationConfig(cameras=(), telemetry=False, session_plan=_plan()))
    p0, _ = st.sim.object_pose("bottle")
    max_tilt = 0.0
    for k in range(6000):
        st.tick(k * 10_000_000, [])
        if k % 20 == 0:
            max_tilt = max(max_tilt, st.sim.object_pose("bottle")[1])
    p, tilt = st.sim.object_pose("bottle")
    assert max(max_tilt, tilt) < 5.0 and np.linalg.norm(p - p0) < 0.01, (max_tilt, p - p0)


def _object_pixels(rgb: np.ndarray) -> dict[str, int]:
    """Pixels of the bottle's blue (0.2, 0.55, 0.85) and of the box's yellow (0.85, 0.65, 0.3) under the scene's
    light; the table's brown (0.55, 0.38, 0.22) and the grey robot and floor match neither."""
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    return {"bottle": int(((b > r + 60) & (b > g + 15)).sum()), "box": int(((r > b + 100) & (g > b + 60) & (r > g)).sum())}


def test_a_frame_rendered_at_each_motions_onset_shows_its_object():
    """Rendered as the robot's render process does: its own build of the session scene, fed the simulation's
    state (positions and mocap poses) at the motion's set-up."""
    import robot_station  # noqa: F401  (chooses the MuJoCo GL backend before mujoco is imported)
    from robot_station.cameras import CameraConfig, render_once
    from robot_station.session_scene import build_session_scene_spec
    from robot_station.station import RobotStation, StationConfig

    st = RobotStation(StationConfig(cameras=(), telemetry=False, session_plan=_plan()))
    render_model = build_session_scene_spec(_plan()).compile()
    for k, task in enumerate(TASKS):
        st.sim.set_up_motion(k)
        _rest(st, 20)
        px = _object_pixels(render_once(render_model, st.sim.snapshot(), CameraConfig("head", 320, 240)))
        own = "bottle" if task.startswith("Bottle") else "box"
        assert px[own] >= 1000, (task, px)
        if not task.startswith("Bottle"):
            assert px["bottle"] < 30, (task, px)  # the bottle is parked out of sight
        if task == "BottleTable":
            assert px["box"] < 30, (task, px)
