"""The operator station with its video pipeline and, optionally, a session recording.

:func:`run_with_video` runs :func:`operator_station.station.run` with

* the :class:`~operator_station.video_pipeline.OperatorVideoPipeline` on every received frame (jitter buffer,
  the choice of L, display loop, view with overlay, MP4, live page), fed with every command sent (for the sync
  error) and every telemetry message (overlay);
* the L chosen by the pipeline announced to the robot (its tau_b_hat); an imposed L
  (``video.latency.fixed_latency_ns``) is announced from the start;
* when ``record_session`` is given, a :class:`~shared.session_recorder.SessionRecorder` logging on the operator
  clock: the session's metadata, the source's start, every command sent, every telemetry message with its
  arrival time, every display event with the robot state of the frame on screen, the robot's clock estimate
  when it changes, the announcements, the JPEGs as received (``foxglove.CompressedImage``), the robot's hands
  and hand references of every telemetry message (``/hands``, ``/tf``), and the final statistics;
* when ``foxglove_live`` is given, the same messages served live to the Foxglove app
  (:class:`shared.foxglove_live.FoxgloveLive`), with or without a file.

Both ``teleop operator`` and the demo's operator process run the station through here.
All times are operator-clock nanoseconds; positions in metres in the robot frame (x forward, y left, z up).
"""

from __future__ import annotations

import json
import queue
import threading
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from operator_station.command_link import ReceivedFrame
from operator_station.inputs.base import InputSource
from operator_station.jitter_buffer import DisplayEvent
from operator_station.station import OperatorStationConfig, run
from operator_station.video_pipeline import OperatorVideoPipeline, VideoPipelineConfig
from shared.channels import LEFT_HAND, RIGHT_HAND, channel_indices
from shared.clock import MonotonicClock
from shared.foxglove_live import FoxgloveLive, FoxgloveLiveConfig
from shared.messages import Command, Telemetry, VideoFrame
from shared.session_recorder import SessionRecorder

if TYPE_CHECKING:
    from operator_station.console.security import ConsoleSecurity

__all__ = ["run_with_video"]

_L_REF, _R_REF = channel_indices(LEFT_HAND), channel_indices(RIGHT_HAND)


class _StartRecorded(InputSource):
    """Passes the source through and logs the operator time of its first sample."""

    def __init__(self, inner: InputSource, recorder: SessionRecorder) -> None:
        self._inner, self._rec = inner, recorder

    def start(self, t0_ns: int) -> None:
        self._inner.start(t0_ns)
        self._rec.write("/source_start", t0_ns, {"t0_operator_ns": int(t0_ns)})

    def sample(self, t_ns: int) -> np.ndarray | None:
        return self._inner.sample(t_ns)

    @property
    def finished(self) -> bool:
        return self._inner.finished


def _display_record(ev: DisplayEvent, t_display_ns: int) -> dict[str, Any] | None:
    """The ``/display`` message of a display event: when and which frame was shown, with its robot state."""
    frame = ev.frame.payload
    if not isinstance(frame, VideoFrame):
        return None
    s = frame.state
    return {
        "t_display_ns": int(t_display_ns), "camera": ev.camera, "kind": ev.kind, "frame_seq": int(frame.seq),
        "t_capture_ns": int(frame.t_capture_ns), "scheduled_ns": int(ev.scheduled_ns),
        "latency_ns": None if ev.latency_ns is None else int(ev.latency_ns),
        "state": {"t_robot_ns": int(s.t_robot_ns), "l_hand": s.l_hand, "r_hand": s.r_hand,
                  "l_hand_ref": s.l_hand_ref, "r_hand_ref": s.r_hand_ref, "mode": s.mode,
                  "reference_seq": int(s.reference_seq)},
    }  # fmt: skip


def _open_recorder(record_session: str | Path | None, foxglove_live: FoxgloveLiveConfig | None) -> SessionRecorder | None:
    """The session's recorder to a file and/or a Foxglove live server (its URL printed), or None for neither."""
    if record_session is None and foxglove_live is None:
        return None
    live = None if foxglove_live is None else FoxgloveLive(foxglove_live)
    if live is not None:
        print(f"operator: Foxglove live session at {live.url}", flush=True)
    return SessionRecorder(record_session, live=live)


def _record_telemetry(rec: SessionRecorder, tel: Telemetry, t_arrival_ns: int) -> None:
    """One telemetry message on ``/telemetry`` with its arrival time, and its hands on ``/hands`` and ``/tf``."""
    rec.write("/telemetry", t_arrival_ns, {
        "seq": tel.seq, "t_robot_ns": tel.t_robot_ns, "t_arrival_ns": int(t_arrival_ns),
        "reference": tel.reference, "l_hand": tel.l_hand, "r_hand": tel.r_hand, "com": tel.com,
        "reference_source": tel.reference_source, "info": dict(tel.info),
    })  # fmt: skip
    ref = np.asarray(tel.reference, dtype=float)
    rec.write_hands(t_arrival_ns, tel.t_robot_ns, l_hand=tel.l_hand, r_hand=tel.r_hand,
                    l_hand_ref=ref[_L_REF], r_hand_ref=ref[_R_REF])  # fmt: skip


def run_with_video(cfg: OperatorStationConfig, source: InputSource, video: VideoPipelineConfig, *,
                   record_session: str | Path | None = None, meta: dict[str, Any] | None = None,
                   duration_s: float | None = None, stop: threading.Event | None = None,
                   secure_dir: str | None = None,
                   estop_requests: "queue.SimpleQueue[bool] | None" = None,
                   foxglove_live: FoxgloveLiveConfig | None = None,
                   console: "ConsoleSecurity | None" = None) -> dict[str, Any]:  # fmt: skip
    """Run the operator station with the video pipeline and, if asked, the session recording (module docstring).

    Args:
        cfg: the station's settings; its ``playout_latency_ms`` is not used (``video.latency`` sets L).
        source: the command source.
        video: the video pipeline's settings (live view, MP4, how L is chosen).
        record_session: MCAP file of the session recording, or None for none.
        meta: JSON-able object stored in the recording's ``/session`` message.
        duration_s, stop: when to stop (see :func:`operator_station.station.run`).
        secure_dir: the operator's folder of a secure deployment (TLS with mutual authentication, signed
            commands; see :func:`operator_station.station.run`).
        estop_requests: emergency stop (True) and reset (False) requests to send (see
            :func:`operator_station.station.run`).
        foxglove_live: serve the session live to the Foxglove app (the recorded messages; with or without
            ``record_session``); None: no live server.
        console: serve the operator console (:mod:`operator_station.console`) with these settings; its page
            shows the view and the session's state, sends e-stops and, with the ``browser`` source, the input.

    Returns:
        The station's statistics with ``"video"`` (the pipeline's flat statistics) and, when recording,
        ``"recorded"`` (messages per topic).
    """
    clock = MonotonicClock(offset_ns=int(round(cfg.clock_offset_s * 1e9)), drift_ppm=cfg.clock_drift_ppm)
    rec = _open_recorder(record_session, foxglove_live)
    try:
        if rec is not None:
            rec.write("/session", clock.now_ns(), {**(meta or {}), "operator_clock_offset_s": cfg.clock_offset_s})
        pipeline = OperatorVideoPipeline(clock, video)
        if rec is not None:
            recorder = rec

            def on_display(ev: DisplayEvent, t_display_ns: int) -> None:
                msg = _display_record(ev, t_display_ns)
                if msg is not None:
                    recorder.write("/display", t_display_ns, msg)

            pipeline.add_display_listener(on_display)
        last_clock: list[tuple[int, int] | None] = [None]
        last_announce: list[tuple[int | None, int | None] | None] = [None]

        def on_frame(rf: ReceivedFrame) -> None:
            f = rf.frame
            if rec is not None:
                rec.write_jpeg(f.camera, rf.t_arrival_ns, f.jpeg, t_capture_ns=f.t_capture_ns, seq=f.seq)
                c = f.clock
                key = (c.theta_ns, int(c.converged))
                if key != last_clock[0]:
                    last_clock[0] = key
                    rec.write("/clock", rf.t_arrival_ns, {"theta_ns": int(c.theta_ns), "theta_std_ns": int(c.theta_std_ns),
                                                          "converged": bool(c.converged), "t_robot_ns": int(c.t_robot_ns)})  # fmt: skip
            pipeline.on_frame(f, rf.t_arrival_ns)

        def on_command(cmd: Command) -> None:
            pipeline.record_command(cmd.t_operator_ns, cmd.values)
            if rec is not None:
                rec.write("/command", cmd.t_operator_ns, {"seq": cmd.seq, "t_operator_ns": cmd.t_operator_ns,
                                                          "values": cmd.values})  # fmt: skip

        def on_telemetry(tel: Telemetry, t_arrival_ns: int) -> None:
            pipeline.on_telemetry(tel)
            if rec is not None:
                _record_telemetry(rec, tel, t_arrival_ns)

        imposed_ns = video.latency.fixed_latency_ns

        def playout_latency() -> tuple[int | None, int | None]:
            now = (pipeline.playout_latency_ns(), pipeline.playout_effective_seq())
            if now[0] is None and imposed_ns is not None:
                # an imposed L is the robot's tau_b_hat from the start, before the first frame (or with no video)
                now = (int(imposed_ns), None)
            if now != last_announce[0]:
                last_announce[0] = now
                if rec is not None:
                    rec.write("/announce", clock.now_ns(), {"playout_latency_ns": now[0], "playout_effective_seq": now[1]})
            return now

        server = on_event = None
        telemetry_sink: Callable[[Telemetry, int], None] = on_telemetry  # the console hears telemetry too
        as_live_view = console is None and video.compose and video.live_view_mode() == "web"
        if as_live_view:  # the web live view is the console: view, figures and e-stop, on loopback
            from operator_station.console.security import ConsoleSecurity

            console = ConsoleSecurity(host="127.0.0.1", port=video.web_port)
        if console is not None:
            from operator_station.console.app import attach_console

            server, on_event, telemetry_sink, estop_requests = attach_console(
                console, source, pipeline, estop_requests, on_telemetry, jpeg_quality=video.web_jpeg_quality)
        try:
            pipeline.start()
            if server is not None:
                print(f"operator: {'live view' if as_live_view else 'console'} at {server.url}", flush=True)
            stats = run(cfg, source if rec is None else _StartRecorded(source, rec), duration_s=duration_s,
                        stop=stop, frame_sink=on_frame, clock=clock, on_command=on_command,
                        on_telemetry=telemetry_sink, playout_latency=playout_latency, secure_dir=secure_dir,
                        estop_requests=estop_requests, on_event=on_event)  # fmt: skip
        finally:
            vstats = pipeline.stop()
            if server is not None:
                server.close()
        stats["video"] = vstats.as_dict()
        if server is not None:
            stats.update(server.final_stats())
        stats["video"]["recording"] = None if vstats.recording is None else asdict(vstats.recording)
        if rec is not None:
            rec.write("/stats", clock.now_ns(), json.loads(json.dumps(stats, default=str)))
            stats["recorded"] = dict(rec.counts)
    finally:
        if rec is not None:
            rec.close()
    return stats
