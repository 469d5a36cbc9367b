"""The cameras in a process of their own, at a lower CPU priority, fed through shared memory.

Rendering on the CPU (llvmpipe) takes 5 to 35 ms a frame and competes with the 100 Hz control loop for the
interpreter lock and the cores. In a separate process it never holds the control loop's lock, and with a
higher ``nice`` value the kernel gives the control loop the CPU first when the machine is busy (STACK.md:
0 to 1 late ticks in 3000 with a render process).

- The control loop writes each tick's :class:`robot_station.cameras.CaptureState` into a shared-memory
  :class:`StateBuffer` (a seqlock: a counter made odd while writing, even when done; the reader retries when
  the counter moved), a few microseconds.
- The child process rebuilds the same MuJoCo scene (same variant, same mesh reduction: same ``qpos`` layout,
  checked), runs the :class:`robot_station.cameras.CameraThread` loop on the newest state and sends every
  encoded :class:`robot_station.cameras.Frame` back through a pipe; a receiver thread in the parent hands it to
  the sink (e.g. the Zenoh link's non-blocking ``publish_frame``).
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import threading
import time
from multiprocessing import shared_memory
from typing import Callable, Sequence

import numpy as np

from robot_station.cameras import CameraConfig, CameraCounters, CaptureState, Frame
from robot_station.scene import SceneVariant
from robot_station.simulation import SimState
from shared.errors import RenderError

__all__ = ["StateBuffer", "CameraProcess", "MODES"]

#: station modes, coded as small integers in shared memory
MODES: tuple[str, ...] = ("idle", "running", "stopping", "stopped", "resuming")


class StateBuffer:
    """A latest-only CaptureState slot in shared memory (one writer, any number of readers).

    Layout: int64 [counter, t_robot_ns, reference_seq, mode], then float64 [qpos (nq), mocap_pos (nmocap*3),
    mocap_quat (nmocap*4), l_hand, r_hand, com, l_hand_ref, r_hand_ref (3 each)].

    Args:
        nq: MuJoCo qpos size.
        nmocap: number of mocap bodies.
        name: attach to an existing block (child side); None creates one (parent side).
    """

    _N_INT = 4

    def __init__(self, nq: int, nmocap: int, name: str | None = None) -> None:
        self.nq, self.nmocap = int(nq), int(nmocap)
        self._n_float = self.nq + 7 * self.nmocap + 15
        size = 8 * (self._N_INT + self._n_float)
        self._owner = name is None
        self.shm = shared_memory.SharedMemory(name=name, create=self._owner, size=size if self._owner else 0)
        self._ints = np.ndarray((self._N_INT,), dtype=np.int64, buffer=self.shm.buf, offset=0)
        self._floats = np.ndarray((self._n_float,), dtype=np.float64, buffer=self.shm.buf, offset=8 * self._N_INT)
        if self._owner:
            self._ints[:] = 0

    @property
    def name(self) -> str:
        return self.shm.name

    def write(self, s: CaptureState) -> None:
        """Publish a state (writer side)."""
        f = self._floats
        nq, nm = self.nq, self.nmocap
        if s.sim is None:
            raise RenderError("a capture state without its simulation state cannot be rendered; publish the full state")
        self._ints[0] += 1  # odd: writing
        self._ints[1] = s.t_robot_ns
        self._ints[2] = s.reference_seq
        self._ints[3] = MODES.index(s.mode) if s.mode in MODES else 0
        f[:nq] = s.sim.qpos
        f[nq : nq + 3 * nm] = np.asarray(s.sim.mocap_pos).reshape(-1)
        f[nq + 3 * nm : nq + 7 * nm] = np.asarray(s.sim.mocap_quat).reshape(-1)
        o = nq + 7 * nm
        for k, v in enumerate((s.l_hand, s.r_hand, s.com, s.l_hand_ref, s.r_hand_ref)):
            f[o + 3 * k : o + 3 * k + 3] = v
        self._ints[0] += 1  # even: done

    def read(self) -> CaptureState | None:
        """The newest complete state, or None before the first write (reader side)."""
        nq, nm = self.nq, self.nmocap
        for _ in range(100):
            c1 = int(self._ints[0])
            if c1 == 0:
                return None
            if c1 % 2:
                time.sleep(0)
                continue
            ints = self._ints.copy()
            f = self._floats.copy()
            if int(self._ints[0]) == c1:
                o = nq + 7 * nm
                v = [f[o + 3 * k : o + 3 * k + 3] for k in range(5)]
                sim = SimState(f[:nq], f[nq : nq + 3 * nm].reshape(nm, 3), f[nq + 3 * nm : o].reshape(nm, 4))
                return CaptureState(int(ints[1]), sim, v[0], v[1], v[2], v[3], v[4], int(ints[2]), MODES[int(ints[3])])
        return None

    def close(self) -> None:
        self.shm.close()
        if self._owner:
            try:
                self.shm.unlink()
            except FileNotFoundError:
                pass


def _child_main(variant: SceneVariant, mesh_reduction: float, cameras: Sequence[CameraConfig], shm_name: str,
                nq: int, nmocap: int, conn, stop_evt, nice: int, plan=None) -> None:  # fmt: skip
    """The render process: rebuild the scene, render the newest state at each camera's rate, send frames."""
    try:
        import signal

        # the parent owns this process's lifetime (stop event, daemon): Ctrl-C to the process group must not
        # kill the renderer before the parent has stopped it cleanly
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if nice:
            os.nice(nice)
        from robot_station.cameras import CameraThread, select_gl_backend

        select_gl_backend()
        from robot_station.scene import build_scene_spec

        if plan is not None:  # the session scene (robot_station/session_scene.py): the same bodies, moved by mocap
            from robot_station.session_scene import build_session_scene_spec

            model = build_session_scene_spec(plan, mesh_reduction=mesh_reduction).compile()
        else:
            model = build_scene_spec(variant, mesh_reduction=mesh_reduction).compile()
        if (model.nq, model.nmocap) != (nq, nmocap):
            raise RenderError(f"render scene has nq={model.nq}, nmocap={model.nmocap}; the simulation has {nq}, {nmocap}")
        buf = StateBuffer(nq, nmocap, name=shm_name)
        lock = threading.Lock()

        def send(frame: Frame) -> None:
            light = dataclasses.replace(frame, state=dataclasses.replace(frame.state, sim=None))
            with lock:
                conn.send(("frame", light))

        cams = CameraThread(model, cameras, buf.read, send)
        # the loop runs in this process's main thread; a watcher stops it when the parent asks
        def stop_when_asked() -> None:
            stop_evt.wait()
            cams.request_stop()

        threading.Thread(target=stop_when_asked, daemon=True).start()

        def announce_ready() -> None:  # once the renderers exist (or failed)
            cams._ready.wait()
            if cams.error is None:
                with lock:
                    conn.send(("ready", None))

        threading.Thread(target=announce_ready, daemon=True).start()
        cams.run_here()
        with lock:
            conn.send(("stats", {"skipped": cams.skipped, "error": repr(cams.error) if cams.error else ""}))
        buf.shm.close()
    except BaseException as e:  # noqa: BLE001 - reported to the parent
        try:
            conn.send(("error", repr(e)))
        except Exception:
            pass


class CameraProcess(CameraCounters):
    """Same interface as :class:`robot_station.cameras.CameraThread`, rendering in a child process.

    Args:
        variant: the scene variant of the simulation (the child rebuilds it).
        mesh_reduction: the simulation's mesh reduction (same meshes).
        nq, nmocap: the simulation's qpos size and mocap count (checked in the child).
        cameras: the streams.
        sink: called in a receiver thread of this process with every frame (``frame.state.sim`` is None).
        nice: niceness added to the render process (lower CPU priority than the control loop).
        plan: the session plan when the simulation runs a session scene (the child builds the same one).
    """

    def __init__(self, variant: SceneVariant, mesh_reduction: float, nq: int, nmocap: int,
                 cameras: Sequence[CameraConfig], sink: Callable[[Frame], None], *, nice: int = 10,
                 plan=None) -> None:  # fmt: skip
        self.variant, self.mesh_reduction = variant, mesh_reduction
        self.plan = plan
        self.cameras = tuple(cameras)
        self._sink = sink
        self.nice = int(nice)
        self.buffer = StateBuffer(nq, nmocap)
        self._ctx = mp.get_context("spawn")  # never fork a process holding Zenoh and GL threads
        self._parent_conn, self._child_conn = self._ctx.Pipe(duplex=False)
        self._stop_evt = self._ctx.Event()
        self._proc: mp.process.BaseProcess | None = None
        self._rx: threading.Thread | None = None
        self._ready = threading.Event()
        self._t_ready_deadline = float("inf")
        self.error: BaseException | None = None
        CameraCounters.__init__(self, cameras)
        self._done = threading.Event()

    def publish_state(self, state: CaptureState | None) -> None:
        """Hand the newest state to the renderer (call from the control loop after each tick)."""
        if state is not None:
            self.buffer.write(state)

    def start(self, timeout_s: float = 60.0, *, wait: bool = True) -> "CameraProcess":
        """Start the render process; with ``wait``, block until its renderers exist (RenderError if they cannot
        be made within ``timeout_s``); without, return at once and let :meth:`check` tell (the control loop
        must not wait for a renderer that a loaded machine takes seconds to start)."""
        self._t_ready_deadline = time.monotonic() + timeout_s
        proc = self._proc = self._ctx.Process(
            target=_child_main, name="prescient-cameras", daemon=True,
            args=(self.variant, self.mesh_reduction, self.cameras, self.buffer.name, self.buffer.nq,
                  self.buffer.nmocap, self._child_conn, self._stop_evt, self.nice, self.plan),
        )  # fmt: skip
        try:
            proc.start()
        except RuntimeError as e:  # e.g. spawn from a script without an `if __name__ == "__main__":` guard
            self.buffer.close()
            raise RenderError(f"cannot start the render process: {e}") from e
        self._rx = threading.Thread(target=self._receive, name="camera-frames", daemon=True)
        self._rx.start()
        if wait and (not self._ready.wait(timeout_s) or self.error is not None):
            self.stop()
            raise self._startup_error()
        return self

    def _startup_error(self) -> RenderError:
        return RenderError(
            f"the render process did not start ({self.error or 'timeout'}); with MUJOCO_GL="
            f"{os.environ.get('MUJOCO_GL')!r} install libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 (egl) or "
            "libosmesa6 and set MUJOCO_GL=osmesa"
        )

    def check(self) -> None:
        """Raise what went wrong with the renderer (cheap: the control loop calls it every tick): its error, or
        RenderError when it is not ready by the start's deadline."""
        if self._ready.is_set():
            if self.error is not None:
                raise self.error
            return
        if self.error is not None or time.monotonic() > self._t_ready_deadline:
            self.stop()
            raise self._startup_error()

    def _receive(self) -> None:
        conn = self._parent_conn
        while True:
            try:
                if not conn.poll(0.2):
                    if self._proc is not None and not self._proc.is_alive():
                        if not self._ready.is_set():
                            self.error = RenderError(f"the render process exited with code {self._proc.exitcode}")
                            self._ready.set()
                        break
                    continue
                kind, payload = conn.recv()
            except (EOFError, OSError):
                break
            if kind == "ready":
                self._ready.set()
            elif kind == "frame":
                f: Frame = payload
                self._count(f)
                try:
                    self._sink(f)
                except Exception as e:  # noqa: BLE001
                    self.error = e
            elif kind == "stats":
                self.skipped.update(payload["skipped"])
                if payload["error"]:
                    self.error = RenderError(payload["error"])
                break
            elif kind == "error":
                self.error = RenderError(payload)
                self._ready.set()
                break
        self._done.set()

    def stop(self) -> None:
        self._stop_evt.set()
        if self._proc is not None and self._proc.pid is not None:  # (None: it never started)
            self._done.wait(10.0)
            self._proc.join(timeout=10.0)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(timeout=5.0)
        self.buffer.close()

    def __enter__(self) -> "CameraProcess":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
