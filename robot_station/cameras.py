"""The robot's cameras: a head camera (the operator's internal view) and an external camera, rendered offscreen
on the CPU in their own thread so the 100 Hz control loop stays on time, JPEG encoded, handed to a sink.

Rendering: MuJoCo's offscreen renderer through Mesa (``MUJOCO_GL=egl``, falling back to ``osmesa``). The
variable must be set before ``mujoco`` is first imported (:func:`select_gl_backend`), and an EGL context must be
created and used in one thread: the :class:`CameraThread` creates its renderers inside its own thread.

Timing: the control loop publishes the latest simulation state with its robot-clock time
(:class:`CaptureState`); the camera thread wakes at ``rate_hz`` on absolute monotonic deadlines, takes the
newest state *before* rendering (so ``t_capture_ns`` is the time of the state that was rendered), renders each
camera and encodes it.
"""

from __future__ import annotations

import ctypes.util
import logging
import os
import threading
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from robot_station.scene import EXTERNAL_CAMERA, HEAD_CAMERA
from robot_station.simulation import SimState
from shared.errors import ConfigError, MissingDependencyError, RenderError
from shared.sample_ring import SampleRing

__all__ = [
    "select_gl_backend",
    "CameraConfig",
    "CameraCounters",
    "CaptureState",
    "Frame",
    "encode_jpeg",
    "CameraCounters",
    "CameraThread",
    "DEFAULT_CAMERAS",
]


def select_gl_backend() -> str:
    """Choose the offscreen GL backend before mujoco is imported: keep ``MUJOCO_GL`` if set, else ``egl`` when
    libEGL is installed, else ``osmesa``. Returns the backend.

    ``import robot_station`` already does this; a warning is logged if mujoco was imported before.
    """
    import sys

    if "MUJOCO_GL" not in os.environ:
        if "mujoco" in sys.modules:
            logging.getLogger(__name__).warning(
                "mujoco was imported before MUJOCO_GL was chosen: offscreen rendering may fail; import "
                "robot_station (or set MUJOCO_GL=egl) before mujoco")
        os.environ["MUJOCO_GL"] = "egl" if ctypes.util.find_library("EGL") else "osmesa"
    return os.environ["MUJOCO_GL"]


@dataclass(frozen=True)
class CameraConfig:
    """One camera stream.

    Attributes:
        name: MuJoCo camera name (``"head"`` or ``"external"``).
        width: image width [px] (16 to 640).
        height: image height [px] (16 to 480).
        rate_hz: frame rate [Hz].
        jpeg_quality: JPEG quality (1 to 100).
    """

    name: str
    width: int = 320
    height: int = 240
    rate_hz: float = 30.0
    jpeg_quality: int = 80

    def __post_init__(self) -> None:
        if self.name not in (HEAD_CAMERA, EXTERNAL_CAMERA):
            raise ConfigError(f"unknown camera {self.name!r}; valid: {HEAD_CAMERA!r}, {EXTERNAL_CAMERA!r}")
        if not (16 <= self.width <= 640 and 16 <= self.height <= 480):
            raise ConfigError(f"camera {self.name}: size {self.width}x{self.height} px outside 16x16 .. 640x480")
        if not 0.5 <= self.rate_hz <= 60.0:
            raise ConfigError(f"camera {self.name}: rate_hz must be in [0.5, 60] Hz, got {self.rate_hz!r}")
        if not 1 <= self.jpeg_quality <= 100:
            raise ConfigError(f"camera {self.name}: jpeg_quality must be in [1, 100], got {self.jpeg_quality!r}")


DEFAULT_CAMERAS: tuple[CameraConfig, ...] = (CameraConfig(HEAD_CAMERA), CameraConfig(EXTERNAL_CAMERA))


@dataclass(frozen=True)
class CaptureState:
    """The simulation state a frame shows, with what the operator side needs to measure it.

    Attributes:
        t_robot_ns: robot-clock time of this state [ns].
        sim: the MuJoCo state to render (None in frames handed back by the render process, which keep it).
        l_hand, r_hand: achieved hand positions (3,) each [m], robot frame.
        com: achieved centre of mass (3,) [m].
        l_hand_ref, r_hand_ref: hand references being executed (3,) each [m].
        reference_seq: sequence number of the command being executed (-1 when holding the initial posture).
        mode: the station's mode at this state (``"idle"``, ``"running"``, ``"stopping"``, ...).
    """

    t_robot_ns: int
    sim: SimState | None
    l_hand: np.ndarray
    r_hand: np.ndarray
    com: np.ndarray
    l_hand_ref: np.ndarray
    r_hand_ref: np.ndarray
    reference_seq: int
    mode: str = "running"


@dataclass(frozen=True)
class Frame:
    """One encoded frame.

    Attributes:
        camera: camera name.
        seq: per-camera sequence number, from 0.
        t_capture_ns: robot-clock time of the rendered state [ns].
        width, height: image size [px].
        jpeg: the JPEG bytes.
        state: the state rendered.
        render_ms, encode_ms: wall time of rendering and encoding [ms].
    """

    camera: str
    seq: int
    t_capture_ns: int
    width: int
    height: int
    jpeg: bytes
    state: CaptureState
    render_ms: float
    encode_ms: float


def encode_jpeg(rgb: np.ndarray, quality: int = 80) -> bytes:
    """JPEG-encode an RGB image (h, w, 3) uint8 with 4:2:0 subsampling (simplejpeg, falling back to OpenCV)."""
    try:
        import simplejpeg

        return simplejpeg.encode_jpeg(np.ascontiguousarray(rgb), quality=int(quality), colorspace="RGB",
                                      colorsubsampling="420")  # fmt: skip
    except ImportError:
        try:
            import cv2
        except ImportError as e:  # pragma: no cover
            raise MissingDependencyError("JPEG encoding needs `pip install simplejpeg` (or opencv-python-headless)") from e
        ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
        if not ok:
            raise RenderError("OpenCV could not encode the frame")
        return buf.tobytes()


class CameraCounters:
    """Per-camera frame statistics shared by the render thread and the render process.

    Attributes:
        frames: frames produced per camera.
        render_ms, encode_ms, jpeg_bytes: per-frame figures of the last ``FIGURE_WINDOW`` frames of each camera
            (5 min at 30 Hz), fixed-size rings allocated up front (memory does not grow with the run).
        skipped: frame deadlines skipped because rendering fell behind.
        t_first_ns, t_last_ns: monotonic time of each camera's first and last frame [ns].
    """

    #: frames kept per camera for the per-frame figures (5 min at 30 Hz; 3 x 8 bytes a frame)
    FIGURE_WINDOW = 9000

    def __init__(self, cameras: Sequence[CameraConfig]) -> None:
        self.frames = {c.name: 0 for c in cameras}
        self.render_ms = {c.name: SampleRing(self.FIGURE_WINDOW) for c in cameras}
        self.encode_ms = {c.name: SampleRing(self.FIGURE_WINDOW) for c in cameras}
        self.jpeg_bytes = {c.name: SampleRing(self.FIGURE_WINDOW) for c in cameras}
        self.skipped = {c.name: 0 for c in cameras}
        self.t_first_ns: dict[str, int] = {}
        self.t_last_ns: dict[str, int] = {}

    def _count(self, frame: "Frame") -> None:
        """Record one produced frame."""
        name = frame.camera
        now = time.monotonic_ns()
        self.frames[name] += 1
        self.render_ms[name].append(frame.render_ms)
        self.encode_ms[name].append(frame.encode_ms)
        self.jpeg_bytes[name].append(len(frame.jpeg))
        self.t_first_ns.setdefault(name, now)
        self.t_last_ns[name] = now

    def frames_per_s(self, name: str) -> float:
        """Measured frame rate of camera ``name`` between its first and last frame [Hz]."""
        n = self.frames[name]
        if n < 2:
            return 0.0
        return (n - 1) / ((self.t_last_ns[name] - self.t_first_ns[name]) / 1e9)


class CameraThread(CameraCounters):
    """Renders the cameras at their rate in a thread of its own.

    Args:
        model: the compiled ``mujoco.MjModel`` (read-only use; the thread keeps its own ``MjData``).
        cameras: the streams to produce (each rendered at its own ``rate_hz``).
        latest_state: returns the newest :class:`CaptureState`, or ``None`` before the first tick.
        sink: called from the camera thread with every :class:`Frame` (keep it short: publish and return).
    """

    def __init__(self, model, cameras: Sequence[CameraConfig], latest_state: Callable[[], CaptureState | None],
                 sink: Callable[[Frame], None]) -> None:  # fmt: skip
        names = [c.name for c in cameras]
        if len(set(names)) != len(names):
            raise ConfigError(f"each camera may appear once, got {names}")
        self.model = model
        self.cameras = tuple(cameras)
        self._latest = latest_state
        self._sink = sink
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread: threading.Thread | None = None
        self._t_ready_deadline = float("inf")
        self.error: BaseException | None = None
        CameraCounters.__init__(self, cameras)

    def start(self, timeout_s: float = 30.0, *, wait: bool = True) -> "CameraThread":
        """Start the thread; with ``wait``, wait until its renderers exist (raises RenderError if they cannot be
        made); without, return at once and let :meth:`check` tell."""
        self._t_ready_deadline = time.monotonic() + timeout_s
        self._thread = threading.Thread(target=self.run_here, name="cameras", daemon=True)
        self._thread.start()
        if wait:
            self._ready.wait(timeout_s)
            if self.error is not None:
                raise self._startup_error() from self.error
        return self

    def _startup_error(self) -> RenderError:
        return RenderError(
            f"offscreen rendering failed with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}: {self.error or 'timeout'}; "
            "install libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 (egl) or libosmesa6 and set MUJOCO_GL=osmesa"
        )

    def check(self) -> None:
        """Raise what went wrong with the renderers (cheap, every tick): their error, or RenderError when they do
        not exist by the start's deadline."""
        if self.error is not None:
            if not self._ready.is_set():
                raise self._startup_error() from self.error
            raise self.error
        if not self._ready.is_set() and time.monotonic() > self._t_ready_deadline:
            raise self._startup_error()

    def request_stop(self) -> None:
        """Ask the render loop to end (returns at once)."""
        self._stop.set()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10.0)

    def __enter__(self) -> "CameraThread":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def run_here(self) -> None:
        """Create the renderers and run the render loop in the calling thread until :meth:`request_stop`.

        (:meth:`start` runs it in a new thread; the render process runs it in its main thread.)
        """
        import mujoco

        renderers = {}
        try:
            data = mujoco.MjData(self.model)
            for c in self.cameras:
                renderers[c.name] = mujoco.Renderer(self.model, height=c.height, width=c.width)
        except BaseException as e:  # noqa: BLE001 - reported to the starting thread
            self.error = e
            self._ready.set()
            for r in renderers.values():
                r.close()
            return
        self._ready.set()
        try:
            period_ns = {c.name: int(round(1e9 / c.rate_hz)) for c in self.cameras}
            t0 = time.monotonic_ns()
            due = {c.name: t0 for c in self.cameras}
            seq = {c.name: 0 for c in self.cameras}
            while not self._stop.is_set():
                now = time.monotonic_ns()
                name = min(due, key=lambda n: due[n])
                if due[name] > now:
                    self._stop.wait((due[name] - now) / 1e9)
                    continue
                # skip whole periods if rendering fell behind (never a burst of catch-up frames)
                behind = (now - due[name]) // period_ns[name]
                if behind > 0:
                    self.skipped[name] += int(behind)
                due[name] += (behind + 1) * period_ns[name]
                state = self._latest()
                if state is None or state.sim is None:
                    continue
                cam = next(c for c in self.cameras if c.name == name)
                t_r = time.perf_counter()
                data.qpos[:] = state.sim.qpos
                data.mocap_pos[:] = state.sim.mocap_pos
                data.mocap_quat[:] = state.sim.mocap_quat
                mujoco.mj_kinematics(self.model, data)
                mujoco.mj_camlight(self.model, data)
                r = renderers[name]
                r.update_scene(data, camera=name)
                rgb = r.render()
                t_e = time.perf_counter()
                jpeg = encode_jpeg(rgb, cam.jpeg_quality)
                t_d = time.perf_counter()
                frame = Frame(name, seq[name], state.t_robot_ns, cam.width, cam.height, jpeg, state,
                              (t_e - t_r) * 1e3, (t_d - t_e) * 1e3)  # fmt: skip
                seq[name] += 1
                self._count(frame)
                self._sink(frame)
        except BaseException as e:  # noqa: BLE001
            self.error = e
        finally:
            for r in renderers.values():
                r.close()


def render_once(model, sim_state: SimState, camera: CameraConfig) -> np.ndarray:
    """Render one RGB image (h, w, 3) uint8 of ``sim_state`` in the calling thread (for snapshots)."""
    import mujoco

    data = mujoco.MjData(model)
    data.qpos[:] = sim_state.qpos
    data.mocap_pos[:] = sim_state.mocap_pos
    data.mocap_quat[:] = sim_state.mocap_quat
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    with mujoco.Renderer(model, height=camera.height, width=camera.width) as r:
        r.update_scene(data, camera=camera.name)
        return r.render().copy()
