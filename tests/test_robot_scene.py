"""Every registered scene variant builds, puts its objects where its task expects them, and they stay there."""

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
    BOX_SIZE_M,
    SCENE_VARIANTS,
    SceneVariant,
    load_scene_variant,
    scene_variant,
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
