"""Every registered scene variant builds, puts its objects where its task expects them, and they stay there;
the robot replaying a generated motion of a task reaches the object of the scene built for that motion."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import robot_station  # noqa: F401  (chooses the MuJoCo GL backend before mujoco is imported)

pytest.importorskip("mujoco")
pytest.importorskip("placo")

from robot_station.controller import WholeBodyController  # noqa: E402
from robot_station.scene import (  # noqa: E402
    BOTTLE_HEIGHT_M,
    BOTTLE_RADIUS_M,
    BOX_SIZE_M,
    SCENE_VARIANTS,
    TASK_SCENES,
    SceneVariant,
    load_scene_variant,
    scene_for_task,
    scene_for_trajectory,
    scene_variant,
    split_scene_list,
)
from robot_station.simulation import Simulation  # noqa: E402
from shared.errors import ConfigError  # noqa: E402

SCENE_DIR = Path(__file__).resolve().parents[1] / "deploy" / "scenes"


@pytest.fixture(scope="module")
def controller() -> WholeBodyController:
    return WholeBodyController()


def _expected(v: SceneVariant) -> dict[str, np.ndarray]:
    out = {}
    if v.box_xy_m is not None:
        z0 = v.table_height_m if v.box_support_height_m is None else v.box_support_height_m
        out["box"] = np.array([*v.box_xy_m, z0 + BOX_SIZE_M[2] / 2])
    if v.bottle_xy_m is not None:
        if v.bottle_on_box:
            z0 = (v.table_height_m if v.box_support_height_m is None else v.box_support_height_m) + BOX_SIZE_M[2]
        else:
            z0 = v.table_height_m
        out["bottle"] = np.array([*v.bottle_xy_m, z0 + BOTTLE_HEIGHT_M / 2])
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SCENE_VARIANTS))
def test_objects_rest_where_the_task_expects_them(name, controller):
    v = scene_variant(name)
    sim = Simulation(v, q0=controller.joint_positions(), T_world_base0=controller.robot.get_T_world_fbase())
    q, T = controller.joint_positions(), controller.robot.get_T_world_fbase()
    for _ in range(50):  # 0.5 s of physics with the robot holding still
        sim.step(q, np.zeros_like(q), T)
    for obj, p in _expected(v).items():
        # resting on its support, within 5 mm (contact penetration and settling)
        np.testing.assert_allclose(sim.object_position(obj), p, atol=5e-3, err_msg=f"{name}: {obj}")
    assert sim.robot_object_contacts() == 0  # nothing touches the robot at rest
    assert sim.model.camera("head").id >= 0 and sim.model.camera("external").id >= 0


def test_scene_files_load_like_registered_variants():
    files = sorted(SCENE_DIR.glob("*.json"))
    assert files
    for f in files:
        v = load_scene_variant(str(f))
        assert v.name == json.loads(f.read_text())["name"]
    assert load_scene_variant("bottle_table") is SCENE_VARIANTS["bottle_table"]


def test_unknown_names_and_fields_are_rejected_with_the_valid_ones(tmp_path):
    with pytest.raises(ConfigError, match="bottle_table"):
        scene_variant("bottle_on_the_moon")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"name": "x", "bottle_position": [0.3, 0.0]}))
    with pytest.raises(ConfigError, match="unknown fields"):
        load_scene_variant(str(bad))
    with pytest.raises(ConfigError, match="table_front_x_m"):
        SceneVariant("too_close", table_front_x_m=0.05)


def _generated_motion(task: str, seed: int, goal_m=None):
    """One motion of ``task`` from the operator model (as the dataset generator makes it), retargeted."""
    from dataclasses import replace

    from operator_station.humans.operator_model import OperatorConfig, generate_motion
    from operator_station.humans.tasks import TaskOptions, build_task
    from operator_station.retargeting import Retargeting, RetargetingConfig

    cfg = OperatorConfig()
    rt = Retargeting(replace(RetargetingConfig(), human=cfg.body))
    rng = np.random.default_rng(seed)
    opt = TaskOptions() if goal_m is None else TaskOptions(goal_m=goal_m, object_scatter_m=0.0)
    plan = build_task(task, rng, opt)
    return rt.retarget(generate_motion(plan, rng, speed_factor=1.0, config=cfg, retargeting=rt)), plan


def _closest_approach_m(sim: Simulation, task: str, traj, controller_cls) -> float:
    """Closest distance over the motion between the controller's hand(s) and the scene's object [m]:
    the right hand to the bottle's surface at mid-height, or the hands' midpoint to the box centre (for a
    placing task: the centre of a box standing on the place marker)."""
    c = controller_cls()
    if task.startswith("Bottle"):
        axis = sim.object_position("bottle")
    elif task.startswith("Pick"):
        axis = sim.object_position("box")
    else:
        axis = sim.data.site("place_marker").xpos + np.array([0.0, 0.0, BOX_SIZE_M[2] / 2])
    best = np.inf
    for v in traj.values:
        out = c.step(v)
        if task.startswith("Bottle"):
            d = np.linalg.norm(out.r_hand[:2] - axis[:2]) - BOTTLE_RADIUS_M
            d = np.hypot(max(d, 0.0), out.r_hand[2] - axis[2])
        else:
            d = np.linalg.norm(0.5 * (out.l_hand + out.r_hand) - axis)
        best = min(best, float(d))
    return best


@pytest.mark.slow
@pytest.mark.parametrize("task", list(TASK_SCENES))
def test_the_robot_replaying_a_generated_motion_reaches_the_object_of_its_scene(task, controller):
    # a trial with its own scatter: the scene is built from the goal the trajectory records
    traj, plan = _generated_motion(task, seed=3)
    v = scene_for_trajectory(task, {"goal_m": list(plan.goal_m)})
    # where the scene puts the objects (no physics: a scattered bottle may stand where the resting hand is)
    sim = Simulation(v, q0=controller.joint_positions(), T_world_base0=controller.robot.get_T_world_fbase())
    # the hand closes on the bottle's surface / the hands hold the box's centre, within 15 mm
    assert _closest_approach_m(sim, task, traj, WholeBodyController) < 0.015


@pytest.mark.slow
def test_a_goals_dataset_bottle_is_where_its_manifest_says_and_is_reached(controller):
    from operator_station.humans.presets import goal_positions

    _, test_goals = goal_positions(0, 7, 10)
    g = test_goals[0]
    traj, plan = _generated_motion("BottleTable", seed=1, goal_m=tuple(g))
    v = scene_for_trajectory("BottleTable", {"goal_m": list(plan.goal_m)})
    sim = Simulation(v, q0=controller.joint_positions(), T_world_base0=controller.robot.get_T_world_fbase())
    # the manifest's bottle_xy_m for this goal (operator_station.humans.presets) is where the bottle stands
    np.testing.assert_allclose(sim.object_position("bottle")[:2], [g[0] + 0.03, g[1] + 0.01], atol=1e-9)
    assert _closest_approach_m(sim, "BottleTable", traj, WholeBodyController) < 0.015


def test_task_scenes_are_the_registered_variants_at_the_nominal_goals():
    for task, name in TASK_SCENES.items():
        assert scene_for_task(task) == SCENE_VARIANTS[name]
        assert load_scene_variant(task) == SCENE_VARIANTS[name]
    v = load_scene_variant("PickBoxMid@0.30,0.02,0.49")
    assert v.box_xy_m == (0.30, 0.02) and v.box_support_height_m == pytest.approx(0.43)
    with pytest.raises(ConfigError, match="x,y,z"):
        load_scene_variant("PickBoxMid@0.3,zero,0.49")
    with pytest.raises(ConfigError, match="goal_m"):
        scene_for_trajectory("PickBoxMid", {})


def test_the_demo_starts_the_robot_in_the_scene_of_its_first_motion(tmp_path):
    from lab.demo import scene_of_motions

    goal = [0.2612, -0.1234, 0.5071]
    (tmp_path / "manifest.json").write_text(json.dumps({"trajectories": [
        {"name": "PickBoxMid_test_000", "task": "PickBoxMid", "goal_m": goal},
        {"name": "BottleTable_test_000", "task": "BottleTable", "goal_m": [0.27, -0.11, 0.6]},
    ]}))  # fmt: skip
    v = load_scene_variant(scene_of_motions(tmp_path, ["PickBoxMid_test_000", "BottleTable_test_000"]))
    # the box of that trial where its goal is, on the task's mid stand (top 0.43 m: the 1.7 cm scatter of the
    # goal's height does not move the furniture); a goal 10 cm higher gets a stand of its own
    assert v.box_xy_m == pytest.approx(goal[:2], abs=1e-6)
    assert v.box_support_height_m == pytest.approx(0.43, abs=1e-9)
    high = load_scene_variant("PickBoxMid@0.27,0.0,0.59")
    assert high.box_support_height_m == pytest.approx(0.59 - BOX_SIZE_M[2] / 2, abs=1e-6)
    assert v.bottle_xy_m is None


def test_a_scene_list_keeps_the_commas_of_a_goal():
    text = "bottle_table,PickBoxMid@0.27,-0.01,0.49,place_high,deploy/scenes/bottle_far_left.json,BottleTable@.3,+.1,.6"
    assert split_scene_list(text) == ["bottle_table", "PickBoxMid@0.27,-0.01,0.49", "place_high",
                                      "deploy/scenes/bottle_far_left.json", "BottleTable@.3,+.1,.6"]
    assert [load_scene_variant(s).name for s in split_scene_list("PickBoxMid@0.27,-0.01,0.49,box_mid")] == [
        "box_mid_at_goal", "box_mid"]
