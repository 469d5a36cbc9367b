"""The Xsens MVN input: skeleton mapping, the MXTP02 datagram parser and encoder, the UDP source on loopback."""

from __future__ import annotations

import socket
import struct
import time

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from operator_station.human_body import trunk_rotation
from operator_station.humans import generate_dataset
from operator_station.inputs import make_source
from operator_station.inputs.mvn import MvnSource
from operator_station.inputs.mvn_datagram import (
    HEADER_SIZE, SEGMENT_SIZE, encode_mvn_datagram, matrix_to_quaternion, parse_mvn_datagram, quaternion_to_matrix,
)  # fmt: skip
from operator_station.inputs.skeleton import (
    SEGMENTS, _trunk_angles, human_channels_from_pose, pose_from_human_channels, twist_angle,
)  # fmt: skip
from operator_station.retargeting import HUMAN_CHANNELS, Retargeting
from shared.channels import lower_bounds, upper_bounds
from shared.errors import ConfigError, DecodeError

HI = {n: i for i, n in enumerate(HUMAN_CHANNELS)}


@pytest.fixture(scope="module")
def human_rows():
    ds = generate_dataset("multiple-tasks", 0, tasks=("BottleTable", "PickBoxLow"))
    return np.concatenate([h.select(HUMAN_CHANNELS)[::9] for h in ds.human.values()])


@pytest.fixture(scope="module")
def datagram(human_rows):
    return encode_mvn_datagram(pose_from_human_channels(human_rows[0]), sample_counter=7, time_code_ms=1234)


# ---- skeleton mapping --------------------------------------------------------------------------------------
def test_trunk_angles_invert_trunk_rotation():
    rng = np.random.default_rng(1)
    for p, y, r in rng.uniform(-0.6, 0.6, (200, 3)):
        np.testing.assert_allclose(_trunk_angles(trunk_rotation(p, y, r)), (p, y, r), atol=1e-12)


def test_twist_of_a_pure_rotation_about_the_axis_is_its_angle():
    from operator_station.inputs.skeleton import _axis_angle, swing

    axis = np.array([0.0, 0.0, -1.0])
    for ang in (-2.5, -0.4, 0.0, 0.3, 1.9):
        # a swing (about an axis perpendicular to the twist axis) after the twist does not change it
        R = swing(axis, np.array([0.6, 0.0, -0.8])) @ _axis_angle(axis, ang)
        assert twist_angle(R, axis) == pytest.approx(ang, abs=1e-12)


def test_standing_person_known_answer():
    """A hand-built pose: upright, arms hanging straight, elbow at 90 deg on the left: known channels."""
    I3 = np.eye(3)
    pos = {"l_upper_leg": [0.0, 0.1, 0.9], "r_upper_leg": [0.0, -0.1, 0.9], "l_foot": [0.0, 0.1, 0.08],
           "r_foot": [0.0, -0.1, 0.08], "t8": [0, 0, 1.3], "head": [0, 0, 1.6],
           "l_upper_arm": [0.0, 0.2, 1.4], "l_forearm": [0.0, 0.2, 1.1], "l_hand": [0.25, 0.2, 1.1],
           "r_upper_arm": [0.0, -0.2, 1.4], "r_forearm": [0.0, -0.2, 1.1], "r_hand": [0.0, -0.2, 0.85]}  # fmt: skip
    # the whole person 2 m away and turned by 90 deg: the mapping is in the person's own frame
    Rw = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    off = np.array([2.0, -1.0, 0.0])
    pose = ({k: Rw @ np.asarray(v, float) + off for k, v in pos.items()}, {k: Rw @ I3 for k in pos})
    h = human_channels_from_pose(pose)
    grip = 0.054 * 1.75
    np.testing.assert_allclose(h[[HI["pelvis_x"], HI["pelvis_y"], HI["pelvis_z"]]], [0.0, 0.0, 0.9], atol=1e-12)
    np.testing.assert_allclose(h[[HI["l_hand_x"], HI["l_hand_y"], HI["l_hand_z"]]], [0.25 + grip, 0.2, 1.1], atol=1e-12)
    np.testing.assert_allclose(h[[HI["r_hand_x"], HI["r_hand_y"], HI["r_hand_z"]]], [0.0, -0.2, 0.85 - grip], atol=1e-12)
    assert h[HI["l_elbow"]] == pytest.approx(np.pi / 2) and h[HI["r_elbow"]] == pytest.approx(0.0, abs=1e-7)
    for j in ("torso_pitch", "torso_yaw", "torso_roll", "neck_pitch", "neck_yaw", "l_shoulder_yaw", "r_wrist_prosup"):
        assert h[HI[j]] == pytest.approx(0.0, abs=1e-12), j


def test_simulated_suit_round_trip_is_exact(human_rows):
    """pose_from_human_channels then human_channels_from_pose gives the channels back (the CoM is recomputed
    from the body model, so the dataset's CoM sensor noise is not reproduced: within 3 cm)."""
    not_com = [i for i, n in enumerate(HUMAN_CHANNELS) if not n.startswith("com_")]
    for row in human_rows:
        back = human_channels_from_pose(pose_from_human_channels(row))
        np.testing.assert_allclose(back[not_com], row[not_com], atol=1e-9)
        np.testing.assert_allclose(back[[HI["com_x"], HI["com_y"]]], row[[HI["com_x"], HI["com_y"]]], atol=0.03)


# ---- datagram ----------------------------------------------------------------------------------------------
def test_quaternion_matrix_round_trip():
    rng = np.random.default_rng(2)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.sign(q[:, :1])
    R = quaternion_to_matrix(q)
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose([matrix_to_quaternion(r) for r in R], q, atol=1e-12)


def test_datagram_layout_and_round_trip(human_rows, datagram):
    assert len(datagram) == 760 and datagram[:6] == b"MXTP02"
    ident, sample, dgram, items, tc = struct.unpack_from(">6sIBBI", datagram)
    assert (sample, dgram, items, tc) == (7, 0x80, 23, 1234)
    assert struct.unpack_from(">I", datagram, HEADER_SIZE + 5 * SEGMENT_SIZE)[0] == 6  # 6th segment: id 6 (neck)
    m = parse_mvn_datagram(datagram)
    assert (m.sample_counter, m.time_code_ms, m.positions_m.shape) == (7, 1234, (23, 3))
    pose = pose_from_human_channels(human_rows[0])
    np.testing.assert_allclose(m.positions_m, [pose[0][s] for s in SEGMENTS], atol=1e-6)  # float32 on the wire
    back = human_channels_from_pose(m.pose())
    ref = human_channels_from_pose(pose)
    np.testing.assert_allclose(back, ref, atol=2e-4)  # float32 precision


def _with(datagram: bytes, offset: int, fmt: str, value) -> bytes:
    b = bytearray(datagram)
    struct.pack_into(fmt, b, offset, value)
    return bytes(b)


@pytest.mark.parametrize("mutate, reason, words", [
    (lambda d: d[:10], "truncated", "shorter than its 24-byte header"),
    (lambda d: d[:-5], "truncated", "payload"),
    (lambda d: d[:-32], "truncated", "payload"),
    (lambda d: b"XXXX" + d[4:], "magic", "MXTP"),
    (lambda d: d[:4] + b"01" + d[6:], "type", "Quaternion"),
    (lambda d: _with(d, 10, ">B", 0x00), "split", "split"),
    (lambda d: _with(d, HEADER_SIZE + 3 * SEGMENT_SIZE, ">I", 5), "segments", r"missing ids \[4\]"),
    (lambda d: _with(d, HEADER_SIZE + 4, ">f", float("nan")), "nan", "NaN"),
    (lambda d: _with(d, HEADER_SIZE + 4, ">f", 5e6), "range", "metres"),
    (lambda d: _with(d, HEADER_SIZE + 16, ">f", 3.0), "quaternion", "norm"),
    (lambda d: d + bytes(9000), "oversized", "exceeds"),
])  # fmt: skip
def test_malformed_datagrams_name_the_problem(datagram, mutate, reason, words):
    with pytest.raises(DecodeError, match=words) as e:
        parse_mvn_datagram(mutate(datagram))
    assert e.value.reason == reason


def test_extra_items_after_the_body_are_skipped(datagram):
    prop = struct.pack(">I3f4f", 24, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0)
    d = bytearray(datagram + prop)
    struct.pack_into(">B", d, 11, 24)
    struct.pack_into(">H", d, 22, 24 * 32)
    np.testing.assert_array_equal(parse_mvn_datagram(bytes(d)).positions_m, parse_mvn_datagram(datagram).positions_m)


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_fuzzed_datagrams_raise_only_decode_errors(datagram, data):
    """Random bytes, truncations and byte flips of a valid datagram: parsed, or a DecodeError; nothing else."""
    kind = data.draw(st.sampled_from(["random", "cut", "flip"]))
    if kind == "random":
        d = data.draw(st.binary(max_size=1000))
    elif kind == "cut":
        d = datagram[: data.draw(st.integers(0, len(datagram)))]
    else:
        b = bytearray(datagram)
        for _ in range(data.draw(st.integers(1, 8))):
            b[data.draw(st.integers(0, len(b) - 1))] = data.draw(st.integers(0, 255))
        d = bytes(b)
    try:
        m = parse_mvn_datagram(d)
    except DecodeError:
        return
    assert np.all(np.isfinite(m.positions_m)) and m.positions_m.shape == (23, 3)


# ---- the UDP source ------------------------------------------------------------------------------------------
def test_mvn_source_over_loopback_udp_drops_garbage_and_keeps_running(human_rows):
    src = make_source("mvn", port=0)
    assert isinstance(src, MvnSource) and src.host == "127.0.0.1"
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        src.start(0)
        for junk in (b"", b"MXTP02", b"hello world" * 10, bytes(760)):
            tx.sendto(junk, (src.host, src.port))
        row = human_rows[3]
        tx.sendto(encode_mvn_datagram(pose_from_human_channels(row), sample_counter=1, time_code_ms=0), (src.host, src.port))
        t_end = time.monotonic() + 5.0
        while src.stats()["accepted"] < 1 and time.monotonic() < t_end:
            time.sleep(0.01)
        out = src.sample(0)
        st_ = src.stats()
        assert st_["accepted"] == 1 and sum(st_["rejected"].values()) == 4, st_
        expected = Retargeting().retarget_values(human_channels_from_pose(pose_from_human_channels(row))[None])[0]
        np.testing.assert_allclose(out, expected, atol=1e-3)
        time.sleep(0.3)  # no more datagrams: stale
        assert src.sample(0) is None
    finally:
        tx.close()
        src.close()


def test_mvn_port_in_use_is_a_config_error():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    try:
        with pytest.raises(ConfigError, match="another program"):
            MvnSource(s.getsockname()[1])
    finally:
        s.close()


@pytest.fixture(scope="module")
def receiver():
    src = MvnSource(0)
    yield src
    src.close()


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_fuzzed_datagrams_never_raise_in_the_source(datagram, receiver, data):
    """Byte flips of a valid datagram (absurd but finite poses included) through parse, mapping, retargeting:
    the source accepts a finite, plausible command or counts a rejection; it never raises."""
    b = bytearray(datagram)
    for _ in range(data.draw(st.integers(1, 6))):
        b[data.draw(st.integers(0, len(b) - 1))] = data.draw(st.integers(0, 255))
    before = receiver.stats()
    ok = receiver.handle_datagram(bytes(b), 0)
    after = receiver.stats()
    if ok:
        assert after["accepted"] == before["accepted"] + 1
        newest = receiver._newest[2]
        assert np.all(np.isfinite(newest))
        assert np.all(newest >= lower_bounds()) and np.all(newest <= upper_bounds())  # the robot would accept it
    else:
        assert sum(after["rejected"].values()) == sum(before["rejected"].values()) + 1
