"""One scene for a session of several motions: every motion's object where its goal puts it, or a clear refusal."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robot_station.scene import load_scene_variant, scene_for_task, scene_for_tasks
from shared.errors import ConfigError

#: a Goals test grasp point of seed 0 far on the right, a box picked from the table, put down further on it
_COMPATIBLE = [("BottleTable", (0.305, -0.214, 0.600)), ("PickBoxTable", None), ("PlaceBoxTable", None)]


def test_a_session_scene_holds_every_tasks_object_where_its_goal_puts_it():
    v = scene_for_tasks(_COMPATIBLE, name="session")
    for task, goal in _COMPATIBLE:
        one = scene_for_task(task, goal)
        for field in ("bottle_xy_m", "box_xy_m", "place_xy_m"):
            if getattr(one, field) is not None:
                assert getattr(v, field) == getattr(one, field), (task, field)
    assert v.name == "session" and v.table_front_x_m == 0.20


@pytest.mark.slow
def test_the_session_scene_simulates_with_its_objects_resting_and_the_robot_touching_nothing():
    from robot_station.controller import WholeBodyController
    from robot_station.simulation import Simulation

    c = WholeBodyController()
    v = scene_for_tasks(_COMPATIBLE)
    sim = Simulation(v, q0=c.joint_positions(), T_world_base0=c.robot.get_T_world_fbase())
    q, T = c.joint_positions(), c.robot.get_T_world_fbase()
    for _ in range(50):
        sim.step(q, np.zeros_like(q), T)
    np.testing.assert_allclose(sim.object_position("bottle"), [0.335, -0.204, 0.60], atol=5e-3)
    np.testing.assert_allclose(sim.object_position("box"), [0.27, 0.0, 0.56], atol=5e-3)
    assert sim.model.site("place_marker").id >= 0
    assert sim.robot_object_contacts() == 0


@pytest.mark.parametrize(
    "goals, both",
    [
        # the demo's tasks: the box stand in front of the table moves the table back, away from the bottle
        ([("BottleTable", None), ("PickBoxMid", None), ("PlaceBoxTable", None)], "front edge"),
        ([("BottleTable", None), ("PickBoxTable", None)], "BottleTable and PickBoxTable"),  # bottle inside the box
        ([("BottleTable", None), ("BottleTable", (0.305, -0.214, 0.6))], "BottleTable and BottleTable"),
        ([("PickBoxTable", None), ("PickBoxTable", (0.27, 0.20, 0.56))], "PickBoxTable and PickBoxTable"),
    ],
)
def test_tasks_whose_objects_cannot_share_a_scene_are_refused_naming_them(goals, both):
    with pytest.raises(ConfigError, match=both) as e:
        scene_for_tasks(goals)
    assert "separate sessions" in str(e.value)


def _manifest(tmp_path, entries):
    (tmp_path / "manifest.json").write_text(json.dumps({"trajectories": entries}))


def test_the_demo_plays_a_session_in_one_scene_of_all_its_motions(tmp_path):
    from lab.demo import scene_of_motions

    _manifest(tmp_path, [{"name": f"m{i}", "task": t, **({} if g is None else {"goal_m": list(g)})}
                         for i, (t, g) in enumerate(_COMPATIBLE)])  # fmt: skip
    path = scene_of_motions(tmp_path, ["m0", "m1", "m2"], out_dir=tmp_path)
    v = load_scene_variant(path)
    assert v.bottle_xy_m is not None and v.box_xy_m is not None and v.place_xy_m is not None
    assert v == scene_for_tasks(_COMPATIBLE, name="session")


def test_the_demo_falls_back_to_the_first_motions_scene_and_says_why(tmp_path):
    from lab.demo import scene_of_motions

    _manifest(tmp_path, [{"name": "b", "task": "BottleTable", "goal_m": [0.27, -0.11, 0.6]},
                         {"name": "p", "task": "PickBoxMid", "goal_m": [0.27, 0.0, 0.49]}])  # fmt: skip
    notes: list[str] = []
    scene = scene_of_motions(tmp_path, ["b", "p"], out_dir=tmp_path, log=notes.append)
    assert scene == "BottleTable@0.270000,-0.110000,0.600000"
    assert len(notes) == 1 and "front edge" in notes[0] and not (tmp_path / "scene.json").exists()
