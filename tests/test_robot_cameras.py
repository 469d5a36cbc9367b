"""Cameras: real offscreen rendering (Mesa, CPU), real JPEG, in a thread and in a render process."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import robot_station  # noqa: F401  (chooses the MuJoCo GL backend before mujoco is imported)

pytest.importorskip("mujoco")
pytest.importorskip("placo")
cv2 = pytest.importorskip("cv2")

from robot_station.camera_process import CameraProcess, StateBuffer  # noqa: E402
from robot_station.cameras import CameraConfig, CameraThread, CaptureState, encode_jpeg, render_once  # noqa: E402
from robot_station.controller import WholeBodyController  # noqa: E402
from robot_station.scene import scene_variant  # noqa: E402
from robot_station.simulation import Simulation  # noqa: E402
from shared.errors import ConfigError  # noqa: E402


@pytest.fixture(scope="module")
def sim() -> Simulation:
    c = WholeBodyController()
    return Simulation(scene_variant("bottle_table"), q0=c.joint_positions(), T_world_base0=c.robot.get_T_world_fbase())


def _state(sim: Simulation, t_ns: int) -> CaptureState:
    lh, rh = sim.hand_positions()
    # hand fields carry the time so a frame can be matched to the state it rendered
    return CaptureState(t_ns, sim.snapshot(), lh + t_ns * 1e-12, rh, sim.com(), lh, rh, 7, "running")


def test_jpeg_round_trip_is_faithful():
    rng = np.random.default_rng(0)
    img = cv2.GaussianBlur(rng.integers(0, 255, (240, 320, 3), dtype=np.uint8), (9, 9), 3)
    jpeg = encode_jpeg(img, 90)
    assert jpeg[:2] == b"\xff\xd8"
    back = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]
    mse = np.mean((back.astype(float) - img.astype(float)) ** 2)
    assert 10 * np.log10(255**2 / mse) > 30.0  # PSNR [dB]


def test_camera_config_is_validated():
    with pytest.raises(ConfigError, match="640x480"):
        CameraConfig("head", 1280, 720)
    with pytest.raises(ConfigError, match="unknown camera"):
        CameraConfig("belly")


def test_the_head_camera_sees_the_table_and_the_bottle(sim):
    """Table brown and bottle blue both appear in the head view (the scene is in front of the eyes)."""
    rgb = render_once(sim.model, sim.snapshot(), CameraConfig("head", 320, 240)).astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    table = (r > 90) & (r > g + 20) & (g > b + 10)
    bottle = (b > 100) & (b > r + 40)
    assert table.mean() > 0.2 and bottle.mean() > 0.01


def test_state_buffer_round_trip(sim):
    buf = StateBuffer(sim.model.nq, sim.model.nmocap)
    try:
        other = StateBuffer(sim.model.nq, sim.model.nmocap, name=buf.name)
        assert other.read() is None
        s = _state(sim, 123_456_789)
        buf.write(s)
        r = other.read()
        assert r.t_robot_ns == s.t_robot_ns and r.reference_seq == 7 and r.mode == "running"
        np.testing.assert_array_equal(r.sim.qpos, s.sim.qpos)
        np.testing.assert_array_equal(r.sim.mocap_quat, s.sim.mocap_quat)
        np.testing.assert_array_equal(r.l_hand, s.l_hand)
        other.shm.close()
    finally:
        buf.close()


def _check_frames(frames, fed: dict[int, CaptureState], duration_s: float) -> None:
    for cam in ("head", "external"):
        fs = [f for f in frames if f.camera == cam]
        # paced at 30 Hz: never more frames than the rate allows (a busy machine renders fewer; the bench
        # measures the rate)
        assert 5 <= len(fs) <= 30 * duration_s + 2, (cam, len(fs))
        assert [f.seq for f in fs] == list(range(len(fs)))
        for f in fs[-5:]:
            # the capture time is the time of the state that was rendered, and the frame carries that state
            assert f.t_capture_ns in fed
            np.testing.assert_array_equal(f.state.l_hand, fed[f.t_capture_ns].l_hand)
            img = cv2.imdecode(np.frombuffer(f.jpeg, np.uint8), cv2.IMREAD_COLOR)
            assert img.shape == (240, 320, 3)


def _feed(sink_state, sim, duration_s: float) -> dict[int, CaptureState]:
    fed = {}
    t_end = time.monotonic() + duration_s
    t = 10**12
    while time.monotonic() < t_end:
        s = _state(sim, t)
        fed[t] = s
        sink_state(s)
        t += 10_000_000
        time.sleep(0.01)
    return fed


@pytest.mark.slow
def test_camera_thread_renders_both_cameras_at_their_rate(sim):
    frames, lock = [], threading.Lock()
    latest: list[CaptureState | None] = [None]

    def sink(f):
        with lock:
            frames.append(f)

    cams = CameraThread(sim.model, (CameraConfig("head"), CameraConfig("external")), lambda: latest[0], sink)
    with cams:
        fed = _feed(lambda s: latest.__setitem__(0, s), sim, 1.5)
    _check_frames(frames, fed, 1.5)


@pytest.mark.slow
def test_camera_process_renders_both_cameras_at_their_rate(sim):
    frames, lock = [], threading.Lock()

    def sink(f):
        with lock:
            frames.append(f)

    cams = CameraProcess(sim.variant, sim.config.mesh_reduction, sim.model.nq, sim.model.nmocap,
                         (CameraConfig("head"), CameraConfig("external")), sink, nice=0)  # fmt: skip
    cams.publish_state(_state(sim, 10**12 - 1))
    with cams:
        fed = _feed(cams.publish_state, sim, 1.5)
    fed[10**12 - 1] = _state(sim, 10**12 - 1)
    _check_frames(frames, fed, 1.5)
    assert 0.0 < cams.frames_per_s("head") <= 31.0  # paced at 30 Hz, never faster
