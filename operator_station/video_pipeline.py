"""The operator's video path, end to end: arrival -> jitter buffer -> display loop -> view, recorder, web page.

:class:`OperatorVideoPipeline` is what the operator station drives:

* ``on_frame(VideoFrame, t_arrival_ns)`` from the Zenoh callback thread (with the operator link:
  ``OperatorLink(..., on_frame=lambda rf: pipeline.on_frame(rf.frame, rf.t_arrival_ns))``): measures the
  capture-to-arrival delay (once the robot's clock estimate has converged), chooses L once
  (:mod:`operator_station.playout_latency`), and pushes the frame into the fixed-latency
  :class:`~operator_station.jitter_buffer.JitterBuffer`;
* ``record_command(t_operator_ns, values)`` for every command the operator sends, so the sync error can be
  computed against "the operator's hand command at that moment" (:mod:`operator_station.sync_error`);
* ``on_telemetry(Telemetry)`` for the overlay (task, blend weight, round trip);
* ``playout_latency_ns()`` / ``playout_effective_seq()`` for the station's Announcement
  (``playout_latency_ns``, ``playout_effective_seq``: the robot uses L as tau_b_hat);
* ``start()`` / ``stop()`` / ``stats()``.

Threads: the caller's (pushes), the display loop (wakes at each playout time, hands events over and measures
the display-time error), and a view thread (decodes, composes both cameras with the overlay, writes the MP4,
feeds the web page). Before L is chosen frames pass straight through to the view (they are not scheduled).

The first L applies from the first frame not received yet when it is chosen (the robot, which had no tau_b_hat
before, starts compensating once the announcement reaches it); a later change, by
:meth:`OperatorVideoPipeline.request_playout_latency`, applies ``change_lead_frames`` after the newest frame
received, so that the announcement can reach the robot before the frames it concerns are captured.
"""

from __future__ import annotations

import logging
import math
import queue
import sys
import threading
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from operator_station.display_loop import DisplayLoop
from operator_station.jitter_buffer import (
    DisplayEvent,
    FrameMeta,
    JitterBuffer,
    JitterBufferConfig,
    JitterBufferStats,
    Percentiles,
    PushOutcome,
)
from operator_station.playout_latency import PlayoutLatencyChoice, PlayoutLatencyConfig, PlayoutLatencySelector
from operator_station.sync_error import CommandHistory, SyncErrorTracker, sync_error
from operator_station.video_recorder import RecordingSummary, VideoRecorder
from operator_station.view_compositor import OverlayInfo, ViewCompositor, ViewCompositorConfig
from operator_station.window_view import gui_available
from operator_station.window_view import WindowView
from shared.clock import Clock
from shared.errors import ConfigError, DecodeError, ValidationError
from shared.messages import Command, Telemetry, VideoFrame

__all__ = ["VideoPipelineConfig", "VideoPipelineStats", "OperatorVideoPipeline"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class VideoPipelineConfig:
    """Settings of the operator's video path.

    Attributes:
        cameras: camera streams, left to right in the view.
        reference_camera: the stream whose sequence numbers are announced (``playout_effective_seq``) and whose
            display events the sync-error summary uses.
        latency: how L is chosen (``fixed_latency_ns`` to impose it).
        max_frames: jitter buffer bound per camera [frames].
        frame_period_ns: nominal capture period for freeze placement [ns] (None: estimated).
        change_lead_frames: a later change of L takes effect this many frames after the newest received one,
            so the announcement reaches the robot before the frames it concerns [frames].
        compose: decode and compose the view when something takes it (the recording, a window, a view listener;
            off, or with none of them: only the jitter buffer and its statistics run).
        view: tile layout of the view (its cameras must equal ``cameras``).
        record_path: MP4 file of the view (None: no recording).
        record_fps: frame rate of the recording [Hz].
        record_backend: "auto", "ffmpeg" or "opencv".
        live_view: "auto" (a window where OpenCV has a GUI backend and a display is set, else the web page),
            "web", "window" or "none". The web page is the operator console (:mod:`operator_station.console`,
            served by :func:`operator_station.video_session.run_with_video`: view, figures and e-stop).
        web_port: port of that page on 127.0.0.1 (0: any free port).
        web_jpeg_quality: JPEG quality of the view sent to the page, 1..100.
        command_history: operator commands kept for the sync error (100 Hz: 512 = about 5 s).
        display_realtime_priority: SCHED_FIFO priority of the display thread, 1..99 (needs root or
            CAP_SYS_NICE; a failure is logged and counted, the thread then runs normally); None: off.
        gil_switch_interval_s: while running, the interpreter's thread switch interval (sys.setswitchinterval)
            [s]: a woken display thread may wait for the GIL up to this long when another thread is busy in
            Python. None (default) leaves the interpreter's 5 ms: on the shared 2-core test machine 0.5 ms made
            the display-time error's p99 worse (more GIL hand-offs), not better. Process-wide; restored by
            :meth:`OperatorVideoPipeline.stop`.
    """

    cameras: tuple[str, ...] = ("head", "external")
    reference_camera: str = "head"
    latency: PlayoutLatencyConfig = field(default_factory=PlayoutLatencyConfig)
    max_frames: int = 256
    frame_period_ns: int | None = None
    change_lead_frames: int = 60
    compose: bool = True
    view: ViewCompositorConfig | None = None
    record_path: str | None = None
    record_fps: float = 30.0
    record_backend: str = "auto"
    live_view: str = "auto"
    web_port: int = 0
    web_jpeg_quality: int = 80
    command_history: int = 512
    display_realtime_priority: int | None = None
    gil_switch_interval_s: float | None = None

    def __post_init__(self) -> None:
        if self.reference_camera not in self.cameras:
            raise ConfigError(f"reference_camera={self.reference_camera!r} is not one of cameras={self.cameras!r}")
        if self.view is not None and tuple(self.view.cameras) != tuple(self.cameras):
            raise ConfigError(f"view cameras {self.view.cameras!r} must equal cameras {self.cameras!r}")
        if self.record_backend not in ("auto", "ffmpeg", "opencv"):
            raise ConfigError(f"record_backend={self.record_backend!r} must be one of 'auto', 'ffmpeg', 'opencv'")
        if not 1.0 <= self.record_fps <= 240.0:
            raise ConfigError(f"record_fps={self.record_fps!r} must be in [1, 240] Hz")
        if not 1 <= self.web_jpeg_quality <= 100:
            raise ConfigError(f"web_jpeg_quality={self.web_jpeg_quality!r} must be in [1, 100]")
        if self.display_realtime_priority is not None and not 1 <= self.display_realtime_priority <= 99:
            raise ConfigError(f"display_realtime_priority={self.display_realtime_priority!r} must be in [1, 99] or None")
        if self.gil_switch_interval_s is not None and not 1e-5 <= self.gil_switch_interval_s <= 0.1:
            raise ConfigError(f"gil_switch_interval_s={self.gil_switch_interval_s!r} must be in [1e-5, 0.1] s or None")
        if self.change_lead_frames < 0:
            raise ConfigError(f"change_lead_frames={self.change_lead_frames!r} must be >= 0")
        if self.live_view not in ("auto", "web", "window", "none"):
            raise ConfigError(f"live_view={self.live_view!r} must be one of 'auto', 'web', 'window', 'none'")
        if not 0 <= self.web_port <= 65535:
            raise ConfigError(f"web_port={self.web_port!r} must be in [0, 65535] (0 picks a free port)")
        if (self.record_path is not None or self.live_view != "none") and not self.compose:
            raise ConfigError("recording and the live view need compose=True (or live_view='none')")
        JitterBufferConfig(cameras=self.cameras, max_frames=self.max_frames, frame_period_ns=self.frame_period_ns)

    def live_view_mode(self) -> str:
        """"window", "web" or "none": ``live_view`` with "auto" resolved for this host."""
        if self.live_view != "auto":
            return self.live_view
        return "window" if gui_available() else "web"

    def view_config(self) -> ViewCompositorConfig:
        return self.view or ViewCompositorConfig(cameras=self.cameras)


@dataclass(frozen=True)
class VideoPipelineStats:
    """Statistics of the video path.

    Attributes:
        buffer: the jitter buffer's (late drops, losses, freezes, display-time error, glass-to-glass, ...).
        latency_choice: how L was chosen (None while measuring).
        playout_latency_ms: L in force for new frames [ms] (NaN before it is chosen).
        playout_effective_seq: first reference-camera frame played out with that L (None before).
        capture_to_arrival_ms: measured delays of converged frames (the input of the choice of L) [ms].
        sync_error_cm: sync error at the reference camera's display events (frames and freezes) played out at
            the fixed latency (pass-through events before L is chosen are left out) [cm].
        sync_error_frame_cm, sync_error_freeze_cm: the same split by event kind [cm].
        tracking_cm: controller tracking error carried by the shown frames [cm].
        frames_decoded, decode_errors: JPEGs decoded into the view / that failed.
        payload_errors: payloads that did not decode, or frames of a camera that is not configured.
        views_composed: composed view images; view_lag_ms: hand-off -> composed, recorded and published [ms].
        recording: what was recorded (after stop; None otherwise).
        web_url: the live page (None when there is none).
    """

    buffer: JitterBufferStats
    latency_choice: PlayoutLatencyChoice | None
    playout_latency_ms: float
    playout_effective_seq: int | None
    capture_to_arrival_ms: Percentiles
    sync_error_cm: Percentiles
    sync_error_frame_cm: Percentiles
    sync_error_freeze_cm: Percentiles
    tracking_cm: Percentiles
    frames_decoded: int
    decode_errors: int
    payload_errors: int
    views_composed: int
    view_lag_ms: Percentiles
    recording: RecordingSummary | None
    web_url: str | None

    def as_dict(self) -> dict[str, Any]:
        """The headline figures as a flat dict (ms, cm, counts; NaN where there is no sample)."""
        b = self.buffer
        return {
            "received": b.received,
            "shown": b.shown,
            "late_dropped": b.late_dropped,
            "late_drop_pct": 100.0 * b.late_drop_rate,
            "lost": b.lost,
            "duplicates": b.duplicates,
            "overflow_dropped": b.overflow_dropped,
            "unscheduled_dropped": b.unscheduled_dropped,
            "freezes": b.freezes,
            "freeze_events": b.freeze_events,
            "longest_freeze_ms": b.longest_freeze_ms,
            "playout_latency_ms": self.playout_latency_ms,
            "playout_effective_seq": self.playout_effective_seq,
            "latency_choice": None if self.latency_choice is None else asdict(self.latency_choice),
            "capture_to_arrival_ms_p50": self.capture_to_arrival_ms.p50,
            "capture_to_arrival_ms_p99": self.capture_to_arrival_ms.p99,
            "display_error_ms_p50": b.display_error_ms.p50,
            "display_error_ms_p99": b.display_error_ms.p99,
            "display_error_ms_max": b.display_error_ms.max,
            "display_events": b.display_error_ms.n,
            "glass_to_glass_ms_p50": b.glass_to_glass_ms.p50,
            "glass_to_glass_ms_p99": b.glass_to_glass_ms.p99,
            "occupancy_max": b.occupancy_max,
            "sync_error_cm_p50": self.sync_error_cm.p50,
            "sync_error_cm_p95": self.sync_error_cm.p95,
            "sync_error_freeze_cm_p50": self.sync_error_freeze_cm.p50,
            "tracking_cm_p50": self.tracking_cm.p50,
            "frames_decoded": self.frames_decoded,
            "decode_errors": self.decode_errors,
            "payload_errors": self.payload_errors,
            "views_composed": self.views_composed,
            "view_lag_ms_p50": self.view_lag_ms.p50,
            "view_lag_ms_p99": self.view_lag_ms.p99,
            "recorded_frames": None if self.recording is None else self.recording.frames_written,
            "web_url": self.web_url,
        }


@dataclass(frozen=True)
class _ViewItem:
    event: DisplayEvent
    t_display_ns: int


class OperatorVideoPipeline:
    """The operator's video path (module docstring).

    Args:
        clock: the operator station's clock (commands, arrivals and display times are all on it).
        cfg: settings.
    """

    def __init__(self, clock: Clock, cfg: VideoPipelineConfig | None = None) -> None:
        self.cfg = cfg or VideoPipelineConfig()
        self._clock = clock
        self._cond = threading.Condition()
        self._buffer = JitterBuffer(
            JitterBufferConfig(cameras=self.cfg.cameras, max_frames=self.cfg.max_frames,
                               frame_period_ns=self.cfg.frame_period_ns)
        )
        self._selector = PlayoutLatencySelector(self.cfg.latency)
        self._effective_seq: int | None = None
        self._latency_requested = False  # an explicit request overrides the automatic first choice
        self._display = DisplayLoop(self._buffer, clock, [self._on_display], self._cond,
                                    realtime_priority=self.cfg.display_realtime_priority)
        self._info_lock = threading.Lock()
        self._commands = CommandHistory(self.cfg.command_history)
        self._sync = SyncErrorTracker()
        self._telemetry_info: dict[str, Any] = {}
        self._overlay_override: dict[str, Any] = {}
        self._payload_errors = 0
        self._view_queue: queue.SimpleQueue[_ViewItem | None] = queue.SimpleQueue()
        self._view_thread: threading.Thread | None = None
        self._compositor = ViewCompositor(self.cfg.view_config()) if self.cfg.compose else None
        self._recorder: VideoRecorder | None = None
        self._recording: RecordingSummary | None = None
        self._window: WindowView | None = None
        self._web_url: str | None = None
        self._frames_decoded = 0
        self._views_composed = 0
        self._view_lag_ms: deque[float] = deque(maxlen=16_384)
        self._frozen = {c: False for c in self.cfg.cameras}
        self._last_mode: str | None = None
        self._started = False
        self._saved_switch_interval: float | None = None
        self._display_listeners: list[Callable[[DisplayEvent, int], None]] = []
        self._view_listeners: list[Callable[[np.ndarray], None]] = []

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Start the display loop, and (if configured) the view thread, recorder and web page."""
        if self._started:
            raise ConfigError("video pipeline already started")
        self._started = True
        if self.cfg.gil_switch_interval_s is not None:
            self._saved_switch_interval = sys.getswitchinterval()
            sys.setswitchinterval(self.cfg.gil_switch_interval_s)
        try:
            if self.cfg.compose:
                if self.cfg.record_path is not None:
                    self._recorder = VideoRecorder(self.cfg.record_path, fps=self.cfg.record_fps,
                                                   backend=self.cfg.record_backend)  # type: ignore[arg-type]
                if self.cfg.live_view_mode() == "window":
                    self._window = WindowView()  # (the web view is the operator console: video_session)
                if self._recorder is not None or self._window is not None or self._view_listeners:
                    # decoding and composing cost a third of the operator's CPU: only for someone who looks
                    self._view_thread = threading.Thread(target=self._view_run, name="operator-view", daemon=True)
                    self._view_thread.start()
            self._display.start()
        except BaseException:
            self.stop()
            raise

    def stop(self) -> VideoPipelineStats:
        """Stop every thread, finish the recording and close the web page (idempotent); final statistics."""
        try:
            self._display.stop()
        finally:
            try:
                if self._view_thread is not None:
                    self._view_queue.put(None)
                    self._view_thread.join(timeout=10)
                    self._view_thread = None
            finally:
                try:
                    if self._recorder is not None:
                        self._recording = self._recorder.close()
                        self._recorder = None
                finally:
                    if self._window is not None:
                        self._window.close()
                    if self._saved_switch_interval is not None:
                        sys.setswitchinterval(self._saved_switch_interval)
                        self._saved_switch_interval = None
        return self.stats()

    def __enter__(self) -> "OperatorVideoPipeline":
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def web_url(self) -> str | None:
        """The live page: the operator console showing this pipeline's view (None when none is open)."""
        return self._web_url

    def set_web_url(self, url: str | None) -> None:
        """Name the page that shows this pipeline's view (the console does, :func:`operator_station.console.app.open_console`)."""
        self._web_url = url

    # ------------------------------------------------------------------ inputs
    def on_payload(self, payload: bytes | bytearray | memoryview) -> PushOutcome | None:
        """Decode a video payload and push it; a bad payload is counted and dropped (None)."""
        try:
            frame = VideoFrame.decode(bytes(payload))
        except DecodeError as e:
            self._payload_errors += 1
            log.warning("dropped a video payload: %s", e)
            return None
        return self.on_frame(frame)

    def on_frame(self, frame: VideoFrame, t_arrival_ns: int | None = None) -> PushOutcome | None:
        """A frame arrived (any thread). Returns what the jitter buffer did with it (None: a camera that is not
        configured; counted in ``payload_errors`` and dropped).

        Args:
            frame: the decoded frame.
            t_arrival_ns: operator clock when it arrived [ns] (e.g. ``ReceivedFrame.t_arrival_ns`` of the
                operator link); default: now.
        """
        now = self._clock.now_ns() if t_arrival_ns is None else int(t_arrival_ns)
        if frame.camera not in self.cfg.cameras:
            self._payload_errors += 1
            log.warning("dropped a frame of camera %r; configured cameras: %s", frame.camera, self.cfg.cameras)
            return None
        c = frame.clock
        meta = FrameMeta(frame.camera, frame.seq, frame.t_capture_ns, c.theta_ns, payload=frame)
        with self._cond:
            choice = self._selector.observe(
                t_arrival_ns=now, t_capture_ns=frame.t_capture_ns, theta_ns=c.theta_ns,
                theta_std_ns=c.theta_std_ns, converged=c.converged,
            )
            if choice is not None and not self._latency_requested:
                eff = self._buffer.set_latency(choice.latency_ns)
                self._effective_seq = eff[self.cfg.reference_camera]
                log.info("playout latency L = %.0f ms from frame %d on (%s)", choice.latency_ns / 1e6,
                         self._effective_seq, choice)
            outcome = self._buffer.push(meta, now)
            self._cond.notify_all()
        return outcome

    def record_command(self, t_operator_ns: int, values: np.ndarray) -> None:
        """The operator sent a command sampled at ``t_operator_ns`` (operator clock) [ns]; values (N_CHANNELS,)."""
        with self._info_lock:
            self._commands.push(t_operator_ns, values)

    def on_command(self, cmd: Command) -> None:
        self.record_command(cmd.t_operator_ns, cmd.values)

    def on_telemetry(self, tel: Telemetry) -> None:
        """Overlay facts from robot telemetry: ``info`` keys "task", "blend_weight", "tau_f_s",
        "tau_b_hat_s" and "round_trip_s" are used when present."""
        with self._info_lock:
            self._telemetry_info = dict(tel.info)

    def set_overlay(self, **values: Any) -> None:
        """Override overlay fields of :class:`OverlayInfo` (round_trip_s, task, blend_weight, mode, ...)."""
        allowed = set(OverlayInfo.__dataclass_fields__)
        bad = set(values) - allowed
        if bad:
            raise ConfigError(f"unknown overlay field(s) {sorted(bad)}; valid: {sorted(allowed)}")
        with self._info_lock:
            self._overlay_override.update(values)

    def request_playout_latency(self, latency_ns: int) -> int:
        """Change L from a future frame boundary on (``change_lead_frames`` ahead); returns the effective seq of
        the reference camera. Announce it with :meth:`playout_latency_ns` / :meth:`playout_effective_seq`."""
        if latency_ns < 0:
            raise ValidationError(f"playout latency {latency_ns!r} ns must be >= 0", reason="range")
        with self._cond:
            self._latency_requested = True
            lead = self.cfg.change_lead_frames
            eff = self._buffer.set_latency(
                int(latency_ns), {c: self._buffer.next_effective_seq(c, lead) for c in self.cfg.cameras}
            )
            self._effective_seq = eff[self.cfg.reference_camera]
            self._cond.notify_all()
        return self._effective_seq

    def recommended_playout_latency_ns(self) -> int | None:
        """What the recent capture-to-arrival delays call for now [ns] (None if too few measured); L itself
        changes only through :meth:`request_playout_latency`."""
        with self._cond:
            rec = self._selector.recommend()
        return None if rec is None else rec.latency_ns

    # ------------------------------------------------------------------ announcement
    def playout_latency_ns(self) -> int | None:
        """L announced to the robot as tau_b_hat [ns]; None until chosen."""
        with self._cond:
            return self._buffer.latency_ns(self.cfg.reference_camera)

    def playout_effective_seq(self) -> int | None:
        """First reference-camera frame shown with the announced L (None until chosen)."""
        with self._cond:
            return self._effective_seq

    # ------------------------------------------------------------------ display side
    def add_display_listener(self, listener: Callable[[DisplayEvent, int], None]) -> None:
        """Call ``listener(event, t_display_ns)`` on every display event (a frame shown, or a freeze), on the
        display thread, after the pipeline's own handling; ``t_display_ns`` is the operator-clock time it was
        shown [ns]. The listener must be quick (it delays the next display). Add listeners before :meth:`start`."""
        if self._started:
            raise ConfigError("add display listeners before the video pipeline starts")
        self._display_listeners.append(listener)

    def add_view_listener(self, listener: Callable[[np.ndarray], None]) -> None:
        """Call ``listener(image_bgr)`` with every composed view ((h, w, 3) uint8, both cameras and the overlay,
        as shown at the playout latency), on the view thread (the operator console plugs in here). Needs
        ``compose``; add listeners before :meth:`start`."""
        if self._started:
            raise ConfigError("add view listeners before the video pipeline starts")
        if not self.cfg.compose:
            raise ConfigError("view listeners need compose=True")
        self._view_listeners.append(listener)

    def _on_display(self, ev: DisplayEvent, t_display_ns: int) -> None:
        """Display sink (display thread): sync error now, then queue the event for the view thread."""
        frame = ev.frame.payload
        if isinstance(frame, VideoFrame):
            with self._info_lock:
                cmd = self._commands.at(t_display_ns)
            if cmd is not None:
                e = sync_error(frame.state, cmd, t_display_ns=t_display_ns, camera=ev.camera, kind=ev.kind,
                               scheduled=ev.latency_ns is not None)
                with self._info_lock:
                    self._sync.add(e)
        if self._view_thread is not None:
            self._view_queue.put(_ViewItem(ev, t_display_ns))
        for listener in self._display_listeners:
            listener(ev, t_display_ns)

    def overlay(self) -> OverlayInfo:
        """What the overlay shows now: round trip = tau_f_s + tau_b_hat_s of the newest telemetry (or its
        round_trip_s), its task and blend weight, the newest sync error of the reference camera, L, the late and
        freeze counts, the robot's mode in the frame on screen; :meth:`set_overlay` values take precedence."""
        with self._info_lock:
            info = dict(self._telemetry_info)
            over = dict(self._overlay_override)
            latest = self._sync.latest_for(self.cfg.reference_camera)
        with self._cond:
            lat = self._buffer.latency_ns(self.cfg.reference_camera)
            counts = self._buffer.counters(self.cfg.reference_camera)
        rtt = info.get("round_trip_s")
        if rtt is None and isinstance(info.get("tau_f_s"), (int, float)):
            # telemetry carries an unknown value as "" (the robot's tau_b_hat_s before L is announced)
            tau_b = info.get("tau_b_hat_s")
            tau_b = tau_b if isinstance(tau_b, (int, float)) else (None if lat is None else lat / 1e9)
            rtt = None if tau_b is None else float(info["tau_f_s"]) + float(tau_b)
        base: dict[str, Any] = dict(
            round_trip_s=None if rtt is None else float(rtt),
            task=None if info.get("task") in (None, "") else str(info["task"]),
            blend_weight=None if "blend_weight" not in info else float(info["blend_weight"]),
            sync_error_cm=None if latest is None else latest.sync_error_cm,
            playout_latency_ms=None if lat is None else lat / 1e6,
            late_dropped=counts["late_dropped"],
            freezes=counts["freezes"],
            mode=self._last_mode,
        )
        base.update(over)
        return OverlayInfo(**base)

    def _view_run(self) -> None:
        assert self._compositor is not None
        comp = self._compositor
        while True:
            item = self._view_queue.get()
            items = [item]
            while True:  # coalesce what piled up: compose once per batch
                try:
                    items.append(self._view_queue.get_nowait())
                except queue.Empty:
                    break
            stop = any(i is None for i in items)
            real = [i for i in items if i is not None]
            try:
                for it in real:
                    ev = it.event
                    self._frozen[ev.camera] = ev.kind == "freeze"
                    frame = ev.frame.payload
                    if ev.kind == "frame" and isinstance(frame, VideoFrame):
                        if comp.update(ev.camera, frame.jpeg):
                            self._frames_decoded += 1
                        if ev.camera == self.cfg.reference_camera:
                            self._last_mode = frame.state.mode
                if real:
                    img = comp.compose(self.overlay(), self._frozen)
                    t_last = real[-1].t_display_ns
                    if self._recorder is not None:
                        self._recorder.write(img, t_last)
                    if self._window is not None:
                        self._window.publish(img)
                    for listener in self._view_listeners:
                        listener(img)
                    self._views_composed += 1
                    with self._info_lock:
                        self._view_lag_ms.append((self._clock.now_ns() - t_last) / 1e6)
            except Exception:  # keep the view alive; the failure is in the log
                log.exception("operator view failed to compose/record a frame")
            if stop:
                return

    # ------------------------------------------------------------------ statistics
    def stats(self) -> VideoPipelineStats:
        now = self._clock.now_ns()
        ref = self.cfg.reference_camera
        with self._cond:  # copies only: the display thread needs this lock
            snap = self._buffer.snapshot(now)
            choice = self._selector.choice
            lat = self._buffer.latency_ns(ref)
            eff = self._effective_seq
            delays = self._selector.delays_ns()
        with self._info_lock:
            a = self._sync.arrays(ref)
            view_lag = np.asarray(self._view_lag_ms, dtype=np.float64)
        sched = a["scheduled"] > 0.5
        freeze = a["freeze"] > 0.5
        sync = a["sync_error_cm"]
        return VideoPipelineStats(
            buffer=snap.stats(),
            latency_choice=choice,
            playout_latency_ms=math.nan if lat is None else lat / 1e6,
            playout_effective_seq=eff,
            capture_to_arrival_ms=Percentiles.of(delays / 1e6),
            sync_error_cm=Percentiles.of(sync[sched]),
            sync_error_frame_cm=Percentiles.of(sync[sched & ~freeze]),
            sync_error_freeze_cm=Percentiles.of(sync[sched & freeze]),
            tracking_cm=Percentiles.of(a["tracking_cm"][sched]),
            frames_decoded=self._frames_decoded,
            decode_errors=0 if self._compositor is None else self._compositor.decode_errors,
            payload_errors=self._payload_errors,
            views_composed=self._views_composed,
            view_lag_ms=Percentiles.of(view_lag),
            recording=self._recording,
            web_url=self.web_url,
        )

