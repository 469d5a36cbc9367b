"""Retargeting R: exact channel set, robot limits and reach, inverse, and the iCub geometry it assumes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from operator_station.human_body import HumanBody
from operator_station.humans import generate_dataset
from operator_station.retargeting import HUMAN_CHANNELS, HUMAN_JOINTS, Retargeting, RetargetingConfig
from shared.channels import CHANNEL_INDEX, CHANNEL_NAMES, COMMAND_CHANNELS, validate_command_vector
from shared.errors import ConfigError, DatasetError
from shared.trajectory import Trajectory

RT = Retargeting()
_JOINT_CH = [c for c in COMMAND_CHANNELS if c.kind == "joint"]


def _hands(values: np.ndarray, side: str) -> np.ndarray:
    return values[:, [CHANNEL_INDEX[f"{side}_hand_{a}"] for a in "xyz"]]


def _check_inside_robot_limits(values: np.ndarray, rt: Retargeting = RT) -> None:
    c = rt.config
    for row in values:
        validate_command_vector(row)
    for ch in _JOINT_CH:
        q = values[:, CHANNEL_INDEX[ch.name]]
        assert np.all(q >= ch.robot_lower) and np.all(q <= ch.robot_upper), ch.name
    w = values[:, CHANNEL_INDEX["waist_z"]]
    assert np.all(w >= c.robot_waist_range_m[0] - 1e-12) and np.all(w <= c.robot_waist_range_m[1] + 1e-12)
    col = lambda n: values[:, CHANNEL_INDEX[n]]  # noqa: E731
    assert np.all(np.abs(col("com_y")) <= 0.05 + 1e-12) and np.all(col("com_x") <= 0.05 + 1e-12)
    ls, rs = rt.robot_shoulders(w, col("torso_pitch"), col("torso_yaw"), col("torso_roll"))
    for side, sh in (("l", ls), ("r", rs)):
        p = _hands(values, side)
        assert np.all(np.linalg.norm(p - sh, axis=1) <= c.reach_max_m + 1e-9)
        assert np.all(p[:, 2] >= c.hand_min_z_m - 1e-9) and np.all(p[:, 0] >= c.hand_min_x_m - 1e-9)


def test_generated_references_are_inside_the_robot_limits():
    for preset in ("multiple-tasks", "obstacles", "goals"):
        ds = generate_dataset(preset, 2)
        for t in ds.train + ds.test:
            assert t.channels == CHANNEL_NAMES
            _check_inside_robot_limits(t.values)


_human_rows = st.lists(
    st.tuples(
        st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(0.3, 1.3),  # pelvis
        st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(0.3, 1.3),  # com
        st.floats(-1.0, 1.5), st.floats(-1.2, 1.2), st.floats(-0.2, 2.2),  # left hand
        st.floats(-1.0, 1.5), st.floats(-1.2, 1.2), st.floats(-0.2, 2.2),  # right hand
        *[st.floats(-3.0, 3.0)] * len(HUMAN_JOINTS),
    ),
    min_size=1,
    max_size=20,
)


@settings(max_examples=150, deadline=None)
@given(_human_rows)
def test_any_human_input_maps_inside_the_robot_limits(rows):
    values = RT.retarget_values(np.array(rows, dtype=np.float64))
    assert values.shape == (len(rows), len(CHANNEL_NAMES))
    _check_inside_robot_limits(values)


@settings(max_examples=100, deadline=None)
@given(
    st.floats(0.0, 0.9), st.floats(-0.3, 0.3), st.floats(-0.25, 0.25), st.floats(0.0, 0.12),
    st.floats(-0.08, 0.08), st.floats(-0.08, 0.08), st.floats(-0.08, 0.08), st.sampled_from(["l", "r"]),
)  # fmt: skip
def test_inverse_hand_map_round_trips(pitch, yaw, roll, drop, dx, dy, dz, side):
    """The human hand R^-1 gives for a robot target maps back onto that target under R (in comfortable reach)."""
    body = RT.config.human
    pelvis = body.pelvis(drop, pitch)
    waist = float(np.clip(RT.robot_waist(pelvis[2]), *RT.config.robot_waist_range_m))
    ls, rs = RT.robot_shoulders(waist, pitch, yaw, roll)
    target = (ls if side == "l" else rs) + np.array([0.10 + dx, 0.5 * dy, -0.12 + dz])  # within 0.27 m
    hand_h = RT.human_hand_for(target, side, pelvis, pitch, yaw, roll)
    row = dict.fromkeys(HUMAN_CHANNELS, 0.0)
    row.update(pelvis_x=pelvis[0], pelvis_y=pelvis[1], pelvis_z=pelvis[2], torso_pitch=pitch, torso_yaw=yaw, torso_roll=roll)
    row.update({f"{side}_hand_{a}": v for a, v in zip("xyz", hand_h)})
    other = "r" if side == "l" else "l"
    row.update({f"{other}_hand_{a}": v for a, v in zip("xyz", body.shoulders(pelvis, pitch, yaw, roll)[0 if other == "l" else 1] + [0.2, 0, -0.3])})
    out = RT.retarget_values(np.array([[row[c] for c in HUMAN_CHANNELS]]))
    np.testing.assert_allclose(_hands(out, side)[0], target, atol=1e-9)


def test_hand_displacements_scale_by_the_limb_ratio():
    body = HumanBody(height_m=1.80)
    rt = Retargeting(RetargetingConfig(human=body))
    assert rt.k_arm == pytest.approx(0.305 / (0.386 * 1.80))
    assert rt.k_body == pytest.approx(0.606 / (0.530 * 1.80))
    pelvis = body.pelvis(0.0, 0.0)
    ls, rs = body.shoulders(pelvis, 0.0, 0.0, 0.0)
    base = dict.fromkeys(HUMAN_CHANNELS, 0.0)
    base.update(pelvis_z=pelvis[2], l_elbow=1.0, r_elbow=1.0)
    rows = []
    for d in ([0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, -0.04, 0.03]):
        r = dict(base)
        r.update({f"l_hand_{a}": v for a, v in zip("xyz", ls + [0.2, 0.0, -0.3])})
        r.update({f"r_hand_{a}": v for a, v in zip("xyz", rs + np.array([0.2, 0.0, -0.3]) + d)})
        rows.append([r[c] for c in HUMAN_CHANNELS])
    out = rt.retarget_values(np.array(rows))
    rh = _hands(out, "r")
    np.testing.assert_allclose(rh[1] - rh[0], rt.k_arm * np.array([0.05, 0.0, 0.0]), atol=1e-12)
    np.testing.assert_allclose(rh[2] - rh[0], rt.k_arm * np.array([0.0, -0.04, 0.03]), atol=1e-12)
    np.testing.assert_allclose(_hands(out, "l")[0], _hands(out, "l")[1])


def test_retarget_trajectory_keeps_time_task_and_refuses_wrong_shapes():
    ds = generate_dataset("goals", 0)
    h = ds.human[ds.train[0].name]
    r = RT.retarget(h)
    assert r.channels == CHANNEL_NAMES and r.task == h.task and r.meta["space"] == "robot"
    np.testing.assert_array_equal(r.t_s, h.t_s)
    np.testing.assert_allclose(r.values, ds.train[0].values)
    with pytest.raises(DatasetError):
        RT.retarget_values(np.zeros((3, 5)))
    with pytest.raises(KeyError):
        RT.retarget(Trajectory(np.arange(3.0), np.zeros((3, 1)), ("x",)))
    with pytest.raises(ConfigError, match="valid"):
        RetargetingConfig(joint_offsets_rad={"l_knee": 0.1})


def test_robot_shoulder_model_matches_the_icub_urdf():
    """The shoulders R uses to keep the hands reachable agree with pinocchio on the iCub model to 5 mm."""
    pin = pytest.importorskip("pinocchio")
    model_mod = pytest.importorskip("robot_station.model")
    m = pin.buildModelFromXML(model_mod.kinematic_urdf_text())
    d = m.createData()
    to_robot = np.diag([-1.0, -1.0, 1.0])  # root_link has x backward, y right
    rng = np.random.default_rng(0)
    for _ in range(12):
        pitch, yaw, roll = rng.uniform(-0.3, 1.1), rng.uniform(-0.8, 0.8), rng.uniform(-0.5, 0.5)
        q = pin.neutral(m)
        for side in "lr":
            for j, v in (("hip_pitch", 0.25), ("knee", -0.5), ("ankle_pitch", -0.25)):
                q[m.idx_qs[m.getJointId(f"{side}_{j}")]] = v
        for j, v in (("torso_pitch", pitch), ("torso_yaw", yaw), ("torso_roll", roll)):
            q[m.idx_qs[m.getJointId(j)]] = v
        pin.framesForwardKinematics(m, d, q)
        o = 0.5 * (d.oMf[m.getFrameId("l_sole")].translation + d.oMf[m.getFrameId("r_sole")].translation)
        P = lambda n: to_robot @ (d.oMf[m.getFrameId(n)].translation - o)  # noqa: E731
        waist = P("root_link")[2]
        assert waist == pytest.approx(RT.config.robot_waist_nominal_m, abs=0.002)
        ls, rs = RT.robot_shoulders(waist, pitch, yaw, roll)
        assert np.linalg.norm(ls - P("l_shoulder_1")) < 0.005
        assert np.linalg.norm(rs - P("r_shoulder_1")) < 0.005
