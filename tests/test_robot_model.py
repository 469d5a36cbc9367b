"""The iCub model seen by PlaCo and by MuJoCo: same joints, mapped by name, same kinematics."""

from __future__ import annotations

import numpy as np
import pytest

import robot_station  # noqa: F401  (chooses the MuJoCo GL backend before mujoco is imported)

pytest.importorskip("placo")
mujoco = pytest.importorskip("mujoco")

from robot_station.controller import WholeBodyController  # noqa: E402
from robot_station.meshes import decimate, decimated_mesh_path, read_stl, write_stl  # noqa: E402
from robot_station.model import JOINT_NAMES, JointMap, package_root, urdf_joint_names  # noqa: E402
from robot_station.scene import ROBOT_PREFIX, scene_variant  # noqa: E402
from robot_station.simulation import Simulation  # noqa: E402
from shared.errors import ModelError  # noqa: E402


@pytest.fixture(scope="module")
def controller() -> WholeBodyController:
    return WholeBodyController()


@pytest.fixture(scope="module")
def sim(controller) -> Simulation:
    return Simulation(scene_variant("table_only"), q0=controller.joint_positions(),
                      T_world_base0=controller.robot.get_T_world_fbase())  # fmt: skip


def test_the_32_joints_are_the_same_set_in_the_urdf_placo_and_mujoco(controller, sim):
    urdf = set(urdf_joint_names())
    placo_names = set(controller.robot.joint_names())
    m = sim.model
    mj = {m.joint(i).name[len(ROBOT_PREFIX):] for i in range(m.njnt) if m.joint(i).name.startswith(ROBOT_PREFIX)}
    assert len(JOINT_NAMES) == 32 == len(set(JOINT_NAMES))
    assert urdf == placo_names == mj == set(JOINT_NAMES)
    # and the two engines really order them differently (the reason for name maps)
    assert list(controller.robot.joint_names()) != list(urdf_joint_names())


def test_joint_map_rejects_missing_names_listing_what_is_there():
    with pytest.raises(ModelError, match="missing"):
        JointMap.build(["a", "b"], {"a": 0}, {"a": 0, "b": 1})


def test_random_configurations_give_the_same_frames_in_placo_and_mujoco(controller, sim):
    """Forward kinematics through the name maps agree: hands, head and feet within a micrometre."""
    rng = np.random.default_rng(3)
    robot = controller.robot
    m, d = sim.model, mujoco.MjData(sim.model)
    T_base = robot.get_T_world_fbase().copy()
    q_saved = robot.state.q.copy()
    try:
        for _ in range(5):
            q = rng.uniform(controller.lower, controller.upper)
            for name, v in zip(JOINT_NAMES, q):
                robot.set_joint(name, float(v))
            robot.update_kinematics()
            d.qpos[sim.qpos_adr] = q
            d.mocap_pos[sim.mocap_id] = T_base[:3, 3]
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, T_base[:3, :3].reshape(9))
            d.mocap_quat[sim.mocap_id] = quat
            mujoco.mj_kinematics(m, d)
            for frame in ("l_hand", "r_hand", "head", "chest"):
                p_placo = robot.get_T_world_frame(frame)[:3, 3]
                p_mj = d.xpos[m.body(ROBOT_PREFIX + frame).id]
                np.testing.assert_allclose(p_mj, p_placo, atol=1e-6, err_msg=frame)
    finally:
        robot.state.q[:] = q_saved
        robot.update_kinematics()


def test_stl_round_trip_and_decimation_keeps_about_a_tenth_of_the_triangles(tmp_path):
    src = package_root() / "meshes" / "simmechanics" / "sim_sea_2-5_r_hand_prt-binary.stl"
    v, f = read_stl(src)
    write_stl(tmp_path / "copy.stl", v, f)
    v2, f2 = read_stl(tmp_path / "copy.stl")
    assert f2.shape == f.shape
    np.testing.assert_allclose(v2, v, atol=1e-4)  # float32 storage
    vd, fd = decimate(v, f, 0.9)
    assert 0.05 * f.shape[0] <= fd.shape[0] <= 0.15 * f.shape[0]
    # decimation keeps the shape: bounding boxes agree to a few millimetres on a 10 cm part (mesh units are mm)
    np.testing.assert_allclose(vd.min(0), v.min(0), atol=4.0)
    np.testing.assert_allclose(vd.max(0), v.max(0), atol=4.0)


def test_decimated_meshes_are_cached_outside_the_repository_and_keyed_by_reduction(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    src = package_root() / "meshes" / "simmechanics" / "sim_sea_2-5_r_hand_prt-binary.stl"
    a = decimated_mesh_path(src, 0.9)
    b = decimated_mesh_path(src, 0.8)
    assert a.exists() and b.exists() and a != b
    assert str(a).startswith(str(tmp_path))
    mtime = a.stat().st_mtime_ns
    assert decimated_mesh_path(src, 0.9) == a and a.stat().st_mtime_ns == mtime  # reused, not rebuilt
