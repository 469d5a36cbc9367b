"""Benchmark of the operator's video path in real time: a synthetic robot camera source across a jittery
return path into :class:`~operator_station.video_pipeline.OperatorVideoPipeline`.

What runs for real: JPEG frames drawn and encoded with OpenCV at the camera rate, msgpack VideoFrame messages
(encoded and decoded), with ``--transport zenoh`` two processes and two Zenoh sessions (the robot side
publishes, the operator side receives through :class:`~operator_station.command_link.OperatorLink` and
announces L, which the robot side reads back as tau_b_hat), and the pipeline's threads (jitter buffer, display
loop waking at each playout time, view composition, MP4 recording, web page). What is synthetic: the images (a
drawn scene with the two hands, not MuJoCo), the robot's motion and the network: each message is released by
a delay line on the robot side after a delay drawn per message from Normal(delay_ms, jitter_ms) (independent
draws, so jitter reorders frames), with optional loss and duplication. The two stations' clocks differ by an
offset the robot "knows" up to a configurable error, as after clock synchronisation.

The robot's hands: the operator moves both hands on circles; a *prescient* robot executes at capture what the
operator will be doing when the frame is shown (capture + L ahead, eq. 4 with a perfect predictor) plus a
tracking noise, so the sync error measures the bookkeeping (display-time error, freezes); with
``--no-compensation`` it executes the command issued tau_f ago (the delayed robot), and the sync error grows
with the round trip.

Run: ``teleop bench video --duration-s 30 --delay-ms 750 --jitter-ms 30 --transport zenoh``.
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import json
import math
import os
import queue
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import cv2
import numpy as np
from tqdm import tqdm

from lab.machine_floor import FloorRun, add_floor_arguments, floor_config_from_args, floor_lines
from operator_station.playout_latency import PlayoutLatencyConfig
from operator_station.video_pipeline import OperatorVideoPipeline, VideoPipelineConfig, VideoPipelineStats
from shared.channels import CHANNEL_INDEX, LEFT_HAND, N_CHANNELS, RIGHT_HAND
from shared.clock import MonotonicClock
from shared.errors import ConfigError
from shared.messages import ClockState, RobotState, VideoFrame

__all__ = ["VideoBenchConfig", "VideoBenchResult", "operator_hands", "render_scene", "run", "main"]

_S = 1_000_000_000


@dataclass(frozen=True)
class VideoBenchConfig:
    """Settings of a bench run.

    Attributes:
        duration_s: capture duration [s].
        fps: capture rate per camera [Hz].
        cameras: camera names.
        width_px, height_px: frame size [px].
        jpeg_quality: 1..100.
        delay_ms, jitter_ms: backward delay ~ Normal(delay_ms, jitter_ms), clipped at 0 [ms].
        loss: probability that a frame is lost [-].
        duplicate: probability that a frame is delivered twice (the copy with its own delay) [-].
        theta_s: operator clock - robot clock [s].
        theta_error_ms: error of the robot's offset estimate carried by the frames [ms].
        theta_std_ms: the uncertainty the frames announce [ms].
        converge_after_s: frames captured before this are marked "not converged" [s].
        compensation: prescient robot (True) or delayed robot (False).
        tau_f_ms: forward delay the delayed robot lags by [ms].
        tracking_mm: one-sigma tracking noise of the achieved hands [mm].
        latency: choice of L.
        record_path: MP4 of the view (None: none).
        web_port: live page port on 127.0.0.1 (None: no live view; 0: any free port).
        compose: run the view thread (decode, compose, record, web).
        gil_switch_interval_s: the pipeline's thread switch interval [s] (None: the interpreter's default).
        display_realtime_priority: SCHED_FIFO priority of the display thread (None: normal scheduling).
        link_realtime_priority: SCHED_FIFO priority of the emulated link's release thread (None: normal), so
            that on a saturated machine the emulated network, not the CPU, sets the delays.
        transport: "inproc" (the delay line calls the pipeline directly) or "zenoh" (the delay line publishes
            on a real Zenoh session, TCP on 127.0.0.1, and the operator link's subscriber callback feeds the
            pipeline, as in the operator station).
        seed: random seed.
    """

    duration_s: float = 20.0
    fps: float = 30.0
    cameras: tuple[str, ...] = ("head", "external")
    width_px: int = 320
    height_px: int = 240
    jpeg_quality: int = 80
    delay_ms: float = 750.0
    jitter_ms: float = 30.0
    loss: float = 0.0
    duplicate: float = 0.0
    theta_s: float = 3.2
    theta_error_ms: float = 0.5
    theta_std_ms: float = 1.0
    converge_after_s: float = 1.0
    compensation: bool = True
    tau_f_ms: float = 750.0
    tracking_mm: float = 2.0
    latency: PlayoutLatencyConfig = field(default_factory=PlayoutLatencyConfig)
    record_path: str | None = None
    web_port: int | None = None
    compose: bool = True
    transport: str = "inproc"
    gil_switch_interval_s: float | None = None
    display_realtime_priority: int | None = None
    link_realtime_priority: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.1 <= self.duration_s <= 3600:
            raise ConfigError(f"duration_s={self.duration_s!r} must be in [0.1, 3600] s")
        if not 1 <= self.fps <= 120:
            raise ConfigError(f"fps={self.fps!r} must be in [1, 120] Hz")
        if self.delay_ms < 0 or self.jitter_ms < 0 or self.tau_f_ms < 0 or self.tracking_mm < 0:
            raise ConfigError("delay_ms, jitter_ms, tau_f_ms and tracking_mm must be >= 0")
        if self.transport not in ("inproc", "zenoh"):
            raise ConfigError(f"transport={self.transport!r} must be 'inproc' or 'zenoh'")
        if not (0 <= self.loss < 1 and 0 <= self.duplicate < 1):
            raise ConfigError(f"loss={self.loss!r} and duplicate={self.duplicate!r} must be in [0, 1)")


@dataclass(frozen=True)
class VideoBenchResult:
    """A run's outcome: the pipeline's statistics plus what the source and the delay line did.

    Attributes:
        stats: the pipeline's final statistics.
        frames_sent: frames captured and submitted, per camera total.
        frames_lost_by_link: dropped by the emulated link.
        frames_duplicated_by_link: delivered twice by the link.
        release_error_ms: delay line release time - intended release [ms] (p50, p99, max).
        capture_overrun: capture ticks that started more than one period late.
    """

    stats: VideoPipelineStats
    frames_sent: int
    frames_lost_by_link: int
    frames_duplicated_by_link: int
    release_error_ms: tuple[float, float, float]
    capture_overrun: int


def operator_hands(t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The operator's hand positions at operator time ``t_s`` [s]: circles of 10 cm radius in the frontal
    plane, period 4 s (peak speed about 16 cm/s), robot frame [m], shapes (3,), (3,)."""
    w = 2 * math.pi / 4.0
    left = np.array([0.25, 0.18 + 0.10 * math.cos(w * t_s), 0.75 + 0.10 * math.sin(w * t_s)])
    right = np.array([0.25, -0.18 - 0.10 * math.cos(w * t_s), 0.75 + 0.10 * math.sin(w * t_s)])
    return left, right


def _background(width: int, height: int, camera: str) -> np.ndarray:
    img = np.zeros((height, width, 3), np.uint8)
    horizon = int(height * 0.55)
    for v in range(horizon):  # sky-like gradient
        img[v, :] = (200 - v * 60 // horizon, 170 - v * 40 // horizon, 120)
    tile = max(8, width // 16)
    for v in range(horizon, height):  # checkered floor
        for u0 in range(0, width, tile):
            shade = 90 if ((u0 // tile) + (v // tile)) % 2 else 130
            img[v, u0 : u0 + tile] = (shade, shade, shade)
    if camera == "head":
        cv2.rectangle(img, (width // 4, int(height * 0.6)), (3 * width // 4, int(height * 0.75)), (40, 80, 140), -1)
    else:
        cv2.rectangle(img, (width // 2, int(height * 0.6)), (width - 10, int(height * 0.72)), (40, 80, 140), -1)
    return img


def render_scene(background: np.ndarray, camera: str, l_hand: np.ndarray, r_hand: np.ndarray, seq: int) -> np.ndarray:
    """A rendered-like camera image: the background with both hands drawn where they are (BGR uint8)."""
    img = background.copy()
    h, w = img.shape[:2]
    scale = 0.8 * w
    for p, color in ((l_hand, (60, 200, 60)), (r_hand, (60, 60, 220))):
        if camera == "head":  # looking forward: image u from -y, v from -z
            u, v = w / 2 - p[1] * scale, h * 0.9 - (p[2] - 0.4) * scale
        else:  # side view: u from x, v from -z
            u, v = w * 0.3 + p[0] * scale + 0.2 * p[1] * scale, h * 0.9 - (p[2] - 0.4) * scale
        cv2.circle(img, (int(u), int(v)), max(4, w // 32), color, -1, cv2.LINE_AA)
    cv2.putText(img, f"{camera} #{seq}", (6, h - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def _command(t_op_s: float) -> np.ndarray:
    v = np.zeros(N_CHANNELS)
    left, right = operator_hands(t_op_s)
    for names, p in ((LEFT_HAND, left), (RIGHT_HAND, right)):
        for n, x in zip(names, p):
            v[CHANNEL_INDEX[n]] = x
    return v


@dataclass
class _SourceReport:
    sent: int = 0
    lost: int = 0
    duplicated: int = 0
    overrun: int = 0
    t_last_capture_ns: int = 0
    release_error_ms: list[float] = field(default_factory=list)
    link_priority_error: str | None = None


def _robot_source(
    cfg: VideoBenchConfig,
    theta_ns: int,
    theta_est_ns: int,
    latency_ns: Callable[[], int | None],
    publish: Callable[[str, bytes], object],
    *,
    progress: bool = False,
) -> _SourceReport:
    """The robot side: capture, draw and encode frames at ``cfg.fps``, and release them through a delay line
    (a heap and a condition-variable wait, as the emulator does) to ``publish(camera, payload)``.

    ``latency_ns()`` is the robot's tau_b_hat (the operator's announced L; None before it is known).
    """
    rng = np.random.default_rng(cfg.seed)
    robot_clock = MonotonicClock(offset_ns=0)
    backgrounds = {c: _background(cfg.width_px, cfg.height_px, c) for c in cfg.cameras}
    heap: list[tuple[int, int, str, bytes]] = []
    cond = threading.Condition()
    done = threading.Event()
    rep = _SourceReport(t_last_capture_ns=robot_clock.now_ns())

    def deliver() -> None:
        if cfg.link_realtime_priority is not None:
            try:  # pid 0 = the calling thread on Linux
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(cfg.link_realtime_priority))
            except (AttributeError, PermissionError, OSError) as e:
                rep.link_priority_error = repr(e)
        while True:
            with cond:
                while True:
                    if done.is_set() and not heap:
                        return
                    now = time.monotonic_ns()
                    if heap and heap[0][0] <= now:
                        t_rel, _, camera, payload = heapq.heappop(heap)
                        break
                    cond.wait(0.2 if not heap else (heap[0][0] - now) / 1e9)
            rep.release_error_ms.append((time.monotonic_ns() - t_rel) / 1e6)
            publish(camera, payload)

    net_thread = threading.Thread(target=deliver, name="bench-delay-line", daemon=True)
    net_thread.start()
    t_start = time.monotonic()
    try:
        for seq in tqdm(range(int(round(cfg.duration_s * cfg.fps))), desc="video bench", unit="frame",
                        disable=not progress):
            lag = t_start + seq / cfg.fps - time.monotonic()
            if lag > 0:
                time.sleep(lag)
            elif -lag > 1.0 / cfg.fps:
                rep.overrun += 1
            converged = (time.monotonic() - t_start) >= cfg.converge_after_s
            L = latency_ns()
            for cam in cfg.cameras:
                t_cap = robot_clock.now_ns()
                t_op_at_capture_s = (t_cap + theta_ns) / _S
                if cfg.compensation:  # a perfect predictor: what the operator does when this frame is shown
                    t_ref_s = t_op_at_capture_s + (0 if L is None else L / _S)
                else:  # the delayed robot: the command issued tau_f ago
                    t_ref_s = t_op_at_capture_s - cfg.tau_f_ms / 1e3
                l_ref, r_ref = operator_hands(t_ref_s)
                noise = rng.normal(0.0, cfg.tracking_mm / 1e3, size=(2, 3))
                l_ach, r_ach = l_ref + noise[0], r_ref + noise[1]
                img = render_scene(backgrounds[cam], cam, l_ach, r_ach, seq)
                ok, jpeg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, cfg.jpeg_quality])
                assert ok
                msg = VideoFrame(
                    seq=seq, camera=cam, t_capture_ns=t_cap, width=cfg.width_px, height=cfg.height_px,
                    jpeg=jpeg.tobytes(),
                    state=RobotState(t_robot_ns=t_cap, l_hand=l_ach, r_hand=r_ach, com=np.array([0.0, 0.0, 0.53]),
                                     l_hand_ref=l_ref, r_hand_ref=r_ref, reference_seq=seq,
                                     mode="compensated" if cfg.compensation else "delayed"),
                    clock=ClockState(theta_ns=theta_est_ns, theta_std_ns=int(cfg.theta_std_ms * 1e6),
                                     converged=converged, t_robot_ns=t_cap),
                )
                payload = msg.encode()
                rep.sent += 1
                rep.t_last_capture_ns = t_cap
                if rng.random() < cfg.loss:
                    rep.lost += 1
                    continue
                copies = 2 if rng.random() < cfg.duplicate else 1
                rep.duplicated += copies - 1
                now = time.monotonic_ns()
                with cond:
                    for i in range(copies):
                        d_ms = max(0.0, rng.normal(cfg.delay_ms, cfg.jitter_ms))
                        heapq.heappush(heap, (now + int(d_ms * 1e6), rep.sent * 2 + i, cam, payload))
                    cond.notify_all()
    finally:
        with cond:
            done.set()
            cond.notify_all()
        net_thread.join(timeout=cfg.delay_ms / 1e3 + 10 * cfg.jitter_ms / 1e3 + 5)
    return rep


def _robot_process(cfg: VideoBenchConfig, endpoint: str, theta_ns: int, theta_est_ns: int, out: Any) -> None:
    """Child process: the robot side on its own Zenoh session, learning L from the operator's announcements."""
    import zenoh

    from shared.keys import Keys
    from shared.messages import Announcement
    from shared.transport import TransportConfig, open_session

    keys = Keys("videobench")
    latest: dict[str, int | None] = {"L": None}

    def on_announcement(sample: zenoh.Sample) -> None:
        try:
            a = Announcement.decode(sample.payload.to_bytes())
        except Exception:
            return
        latest["L"] = a.playout_latency_ns

    try:
        with open_session(TransportConfig(connect=(endpoint,))) as session:
            sub = session.declare_subscriber(keys.announce_operator, on_announcement)
            pubs = {c: session.declare_publisher(keys.video(c), priority=zenoh.Priority.DATA,
                                                 congestion_control=zenoh.CongestionControl.DROP)
                    for c in cfg.cameras}  # fmt: skip
            time.sleep(0.5)  # declarations need a moment to propagate (STACK.md)
            rep = _robot_source(cfg, theta_ns, theta_est_ns, lambda: latest["L"],
                                lambda cam, payload: pubs[cam].put(payload))
            for p in pubs.values():
                p.undeclare()
            sub.undeclare()
        out.put(("ok", rep))
    except BaseException as e:  # report instead of dying silently
        out.put(("error", repr(e)))


def run(
    cfg: VideoBenchConfig,
    *,
    progress: bool = False,
    on_start: Callable[[OperatorVideoPipeline], None] | None = None,
) -> VideoBenchResult:
    """Run the robot source, the delay line and the pipeline for ``cfg.duration_s`` in real time.

    With ``transport="zenoh"`` the robot side runs in a child process with its own Zenoh session (as the robot
    station would), publishes the frames after the delay line and learns L from the operator's announcements;
    the operator side (this process) receives them through :class:`OperatorLink` and announces L.

    Args:
        cfg: the run's settings.
        progress: show a progress bar (in-process source only).
        on_start: called with the started pipeline (e.g. to open its web page) before the first frame.
    """
    rng = np.random.default_rng(cfg.seed + 1_000_003)
    theta_ns = int(round(cfg.theta_s * _S))
    op_clock = MonotonicClock(offset_ns=theta_ns)
    theta_est_ns = theta_ns + int(round(rng.normal(0.0, 1.0) * cfg.theta_error_ms * 1e6))
    pipeline = OperatorVideoPipeline(
        op_clock,
        VideoPipelineConfig(
            cameras=cfg.cameras, reference_camera=cfg.cameras[0], latency=cfg.latency, compose=cfg.compose,
            record_path=cfg.record_path, record_fps=cfg.fps,
            live_view="none", web_port=cfg.web_port or 0,  # the web page is the console, opened below
            gil_switch_interval_s=cfg.gil_switch_interval_s,
            display_realtime_priority=cfg.display_realtime_priority,
        ),
    )
    stop = threading.Event()

    def commands() -> None:  # the operator's commands at 100 Hz, for the sync error
        nxt = time.monotonic()
        while not stop.is_set():
            t_op = op_clock.now_ns()
            pipeline.record_command(t_op, _command(t_op / _S))
            nxt += 0.01
            time.sleep(max(0.0, nxt - time.monotonic()))

    threads = [threading.Thread(target=commands, name="bench-commands", daemon=True)]
    stack = contextlib.ExitStack()
    if cfg.web_port is not None and cfg.compose:  # the live page: the operator console showing the view
        from operator_station.console.app import open_console
        from operator_station.console.security import ConsoleSecurity

        server, _ = open_console(ConsoleSecurity(port=cfg.web_port), None, pipeline, queue.SimpleQueue())
        stack.callback(server.close)
    try:
        pipeline.start()
        if on_start is not None:
            on_start(pipeline)
        if cfg.transport == "zenoh":
            rep = _run_over_zenoh(stack, cfg, op_clock, pipeline, theta_ns, theta_est_ns, stop, threads)
        else:
            for t in threads:
                t.start()
            rep = _robot_source(cfg, theta_ns, theta_est_ns, pipeline.playout_latency_ns,
                                lambda cam, payload: pipeline.on_payload(payload), progress=progress)
        # let the last frames play out (L after their capture), and stop before the end of the stream would be
        # taken for a freeze (less than one period after the last playout)
        L = pipeline.playout_latency_ns() or 0
        t_end_op = rep.t_last_capture_ns + theta_est_ns + L + int(0.3 * _S / cfg.fps)
        time.sleep(min(max(0.0, (t_end_op - op_clock.now_ns()) / _S), 10.0))
    finally:
        stop.set()
        for t in threads:
            if t.is_alive():
                t.join(timeout=2)
        try:
            stats = pipeline.stop()
        finally:
            stack.close()
    e = np.asarray(rep.release_error_ms) if rep.release_error_ms else np.zeros(1)
    return VideoBenchResult(
        stats=stats,
        frames_sent=rep.sent,
        frames_lost_by_link=rep.lost,
        frames_duplicated_by_link=rep.duplicated,
        release_error_ms=(float(np.median(e)), float(np.percentile(e, 99)), float(e.max())),
        capture_overrun=rep.overrun,
    )


def _run_over_zenoh(
    stack: contextlib.ExitStack,
    cfg: VideoBenchConfig,
    op_clock: MonotonicClock,
    pipeline: OperatorVideoPipeline,
    theta_ns: int,
    theta_est_ns: int,
    stop: threading.Event,
    threads: list[threading.Thread],
) -> _SourceReport:
    """Operator side on a listening Zenoh session (scouting and shared memory off), robot side in a child
    process connecting to it; announces L every 200 ms while the child runs; returns the child's report."""
    import multiprocessing as mp

    from operator_station.command_link import OperatorLink
    from shared.keys import Keys
    from shared.transport import TransportConfig, free_tcp_port, open_session

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    session = stack.enter_context(open_session(TransportConfig(listen=(endpoint,))))
    link = stack.enter_context(
        OperatorLink(session, Keys("videobench"), op_clock,
                     on_frame=lambda rf: pipeline.on_frame(rf.frame, rf.t_arrival_ns))
    )  # fmt: skip

    def announce() -> None:
        while not stop.wait(0.2):
            link.announce(pipeline.playout_latency_ns(), playout_effective_seq=pipeline.playout_effective_seq())

    threads.append(threading.Thread(target=announce, name="bench-announce", daemon=True))
    for t in threads:
        t.start()
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    child = ctx.Process(target=_robot_process, args=(cfg, endpoint, theta_ns, theta_est_ns, out), daemon=True)
    child.start()
    def stop_child() -> None:
        if child.is_alive():
            child.terminate()
        child.join(5)

    stack.callback(stop_child)
    try:
        status, rep = out.get(timeout=cfg.duration_s + cfg.delay_ms / 1e3 + 10 * cfg.jitter_ms / 1e3 + 30)
    except Exception as e:
        raise ConfigError(f"the robot-side process did not report back: {e!r}") from e
    if status != "ok":
        raise ConfigError(f"the robot-side process failed: {rep}")
    child.join(timeout=10)
    return rep


def summary(result: VideoBenchResult) -> dict[str, Any]:
    """The figures of a run as a flat dict (ms, cm, counts): the pipeline's and the source's."""
    out: dict[str, Any] = {
        "frames_sent": result.frames_sent,
        "link_lost": result.frames_lost_by_link,
        "link_duplicated": result.frames_duplicated_by_link,
    }
    out.update(result.stats.as_dict())
    out["delay_line_release_error_ms_p50_p99_max"] = list(result.release_error_ms)
    out["capture_overrun"] = result.capture_overrun
    return out


def _finite(x: Any) -> Any:
    """NaN/inf -> None, recursively (JSON has no NaN)."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return x


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="teleop bench video",
        description="Real-time benchmark of the operator's video path (jitter buffer, display loop, view) over a "
        "synthetic camera source and a jittery return path (per-frame delay ~ Normal(delay, jitter), which reorders "
        "frames). Prints the figures as JSON: times in ms, sync error in cm, counts in frames.",
    )
    p.add_argument("--duration-s", type=float, default=20.0, help="capture duration [s] (default 20)")
    p.add_argument("--fps", type=float, default=30.0, help="capture rate per camera [Hz] (default 30)")
    p.add_argument("--delay-ms", type=float, default=750.0, help="mean backward delay [ms] (default 750)")
    p.add_argument("--jitter-ms", type=float, default=30.0, help="std of the backward delay [ms] (default 30)")
    p.add_argument("--loss", type=float, default=0.0, help="frame loss probability [0-1] (default 0)")
    p.add_argument("--duplicate", type=float, default=0.0, help="frame duplication probability [0-1] (default 0)")
    p.add_argument("--latency-ms", type=float, default=None,
                   help="impose the playout latency L [ms] instead of choosing it from measured delays")
    p.add_argument("--no-compensation", action="store_true", help="the robot lags by tau_f instead of predicting")
    p.add_argument("--record", default=None, help="write the operator's view to this MP4 file")
    p.add_argument("--web-port", type=int, default=None, help="serve the live view on 127.0.0.1:PORT (0: any)")
    p.add_argument("--no-view", action="store_true", help="run only the jitter buffer and display loop")
    p.add_argument("--transport", choices=("inproc", "zenoh"), default="inproc",
                   help="deliver frames directly (inproc) or over real Zenoh sessions on 127.0.0.1 (zenoh)")
    p.add_argument("--switch-interval-ms", type=float, default=0.0,
                   help="Python thread switch interval while the pipeline runs [ms] (default 0: leave the "
                   "interpreter's 5 ms)")
    p.add_argument("--display-priority", type=int, default=None, metavar="N",
                   help="run the display thread with SCHED_FIFO priority N (1-99; needs root or CAP_SYS_NICE)")
    p.add_argument("--link-priority", type=int, default=None, metavar="N",
                   help="run the emulated link's release thread with SCHED_FIFO priority N (1-99)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    add_floor_arguments(p)
    a = p.parse_args(argv)
    floor_cfg = floor_config_from_args(a)
    lat = PlayoutLatencyConfig() if a.latency_ms is None else PlayoutLatencyConfig(fixed_latency_ns=int(a.latency_ms * 1e6))
    cfg = VideoBenchConfig(
        duration_s=a.duration_s, fps=a.fps, delay_ms=a.delay_ms, jitter_ms=a.jitter_ms, loss=a.loss,
        duplicate=a.duplicate, latency=lat, compensation=not a.no_compensation, record_path=a.record,
        web_port=a.web_port, compose=not a.no_view, seed=a.seed, tau_f_ms=a.delay_ms, transport=a.transport,
        gil_switch_interval_s=None if a.switch_interval_ms <= 0 else a.switch_interval_ms / 1e3,
        display_realtime_priority=a.display_priority, link_realtime_priority=a.link_priority,
    )
    with FloorRun(floor_cfg) as floor:
        result = run(cfg, progress=True)
    figures = summary(result)
    figures.update(machine_floor=floor.figures, load_processes=floor_cfg.load_processes)
    print("\n".join(floor_lines(floor.figures)))
    print(json.dumps(_finite(figures), indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
