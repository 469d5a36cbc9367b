"""The operator station with its video pipeline and a session recording (what the demo runs as its operator).

``python -m shared.operator_session --connect EP --dataset DIR --motions NAME,NAME --record-session FILE.mcap
--record FILE.mp4``: plays the named test motions of a dataset one after another with rests (the operator's
session), runs :func:`operator_station.station.run` with

* the :class:`~operator_station.video_pipeline.OperatorVideoPipeline` on every received frame (jitter buffer,
  the choice of L, display loop, view with overlay, MP4, live page), fed with every command sent (for the sync
  error) and every telemetry message (overlay);
* the L chosen by the pipeline announced to the robot (its tau_b_hat), instead of a fixed one;
* a :class:`~shared.session_recorder.SessionRecorder` logging on the operator clock: the session's segments,
  the stream's start, every command sent, every telemetry message with its arrival time, every display event
  with the robot state of the frame on screen, the robot's clock estimate when it changes, the announcements,
  the JPEGs as received, and the final statistics.

All times are operator-clock nanoseconds; positions in metres in the robot frame (x forward, y left, z up).
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from dataclasses import asdict
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from operator_station.command_link import ReceivedFrame
from operator_station.inputs.base import InputSource
from operator_station.inputs.replay import ReplaySource, Session, build_session
from operator_station.jitter_buffer import DisplayEvent
from operator_station.station import OperatorStationConfig, run
from operator_station.video_pipeline import OperatorVideoPipeline, VideoPipelineConfig
from shared.clock import MonotonicClock
from shared.errors import ConfigError, PrescientError
from shared.messages import Command, Telemetry, VideoFrame
from shared.session_recorder import SessionRecorder

__all__ = ["load_session", "run_recorded", "main"]

log = logging.getLogger("operator_session")


def load_session(dataset_dir: str | Path, motion_names: Sequence[str], *, rest_s: float, lead_in_s: float,
                 split: str = "test") -> Session:  # fmt: skip
    """The operator's session: the named trajectories of one split, in the given order, with rests.

    Raises:
        shared.errors.ConfigError: a name is not in the split (the message lists the valid ones).
    """
    from shared.dataset import load_dataset

    ds = load_dataset(dataset_dir, with_human=False)
    trajs = {t.name: t for t in (ds.test if split == "test" else ds.train)}
    missing = [n for n in motion_names if n not in trajs]
    if missing:
        raise ConfigError(f"motions {missing} are not in the {split} split of {dataset_dir}; valid: {sorted(trajs)}")
    return build_session([trajs[n] for n in motion_names], rest_s=rest_s, lead_in_s=lead_in_s)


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


class _RecordingPipeline(OperatorVideoPipeline):
    """The video pipeline whose display events are also logged with the robot state of the frame on screen."""

    def __init__(self, clock: MonotonicClock, cfg: VideoPipelineConfig, recorder: SessionRecorder) -> None:
        super().__init__(clock, cfg)
        self._rec = recorder

    def _on_display(self, ev: DisplayEvent, t_display_ns: int) -> None:
        super()._on_display(ev, t_display_ns)
        frame = ev.frame.payload
        if isinstance(frame, VideoFrame):
            s = frame.state
            self._rec.write("/display", t_display_ns, {
                "t_display_ns": int(t_display_ns), "camera": ev.camera, "kind": ev.kind, "frame_seq": int(frame.seq),
                "t_capture_ns": int(frame.t_capture_ns), "scheduled_ns": int(ev.scheduled_ns),
                "latency_ns": None if ev.latency_ns is None else int(ev.latency_ns),
                "state": {"t_robot_ns": int(s.t_robot_ns), "l_hand": s.l_hand, "r_hand": s.r_hand,
                          "l_hand_ref": s.l_hand_ref, "r_hand_ref": s.r_hand_ref, "mode": s.mode,
                          "reference_seq": int(s.reference_seq)},
            })  # fmt: skip


def run_recorded(cfg: OperatorStationConfig, source: InputSource, video: VideoPipelineConfig,
                 record_session: str | Path, *, meta: dict[str, Any] | None = None, duration_s: float | None = None,
                 stop: threading.Event | None = None, secure_dir: str | None = None) -> dict[str, Any]:  # fmt: skip
    """Run the operator station with the video pipeline and the session recording (module docstring).

    ``secure_dir``: the operator's folder of a secure deployment (TLS with mutual authentication, signed
    commands; see :func:`operator_station.station.run`).

    Returns:
        The station's statistics with ``"video"`` (the pipeline's flat statistics) and ``"recorded"`` (messages
        per topic).
    """
    clock = MonotonicClock(offset_ns=int(round(cfg.clock_offset_s * 1e9)), drift_ppm=cfg.clock_drift_ppm)
    with SessionRecorder(record_session) as rec:
        rec.write("/session", clock.now_ns(), {**(meta or {}), "operator_clock_offset_s": cfg.clock_offset_s})
        pipeline = _RecordingPipeline(clock, video, rec)
        last_clock: list[tuple[int, int] | None] = [None]
        last_announce: list[tuple[int | None, int | None] | None] = [None]

        def on_frame(rf: ReceivedFrame) -> None:
            f = rf.frame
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
            rec.write("/command", cmd.t_operator_ns, {"seq": cmd.seq, "t_operator_ns": cmd.t_operator_ns,
                                                      "values": cmd.values})  # fmt: skip

        def on_telemetry(tel: Telemetry, t_arrival_ns: int) -> None:
            pipeline.on_telemetry(tel)
            rec.write("/telemetry", t_arrival_ns, {
                "seq": tel.seq, "t_robot_ns": tel.t_robot_ns, "t_arrival_ns": int(t_arrival_ns),
                "reference": tel.reference, "l_hand": tel.l_hand, "r_hand": tel.r_hand, "com": tel.com,
                "reference_source": tel.reference_source, "info": dict(tel.info),
            })  # fmt: skip

        def playout_latency() -> tuple[int | None, int | None]:
            now = (pipeline.playout_latency_ns(), pipeline.playout_effective_seq())
            if now != last_announce[0]:
                last_announce[0] = now
                rec.write("/announce", clock.now_ns(), {"playout_latency_ns": now[0], "playout_effective_seq": now[1]})
            return now

        pipeline.start()
        if pipeline.web_url is not None:
            print(f"operator: live view at {pipeline.web_url}", flush=True)
        try:
            stats = run(cfg, _StartRecorded(source, rec), duration_s=duration_s, stop=stop, frame_sink=on_frame,
                        clock=clock, on_command=on_command, on_telemetry=on_telemetry,
                        playout_latency=playout_latency, secure_dir=secure_dir)  # fmt: skip
        finally:
            vstats = pipeline.stop()
        stats["video"] = vstats.as_dict()
        stats["video"]["recording"] = None if vstats.recording is None else asdict(vstats.recording)
        rec.write("/stats", clock.now_ns(), json.loads(json.dumps(stats, default=str)))
        stats["recorded"] = dict(rec.counts)
    return stats


def _parser() -> argparse.ArgumentParser:
    from operator_station.video_options import add_video_arguments
    from shared.transport import add_transport_arguments

    p = argparse.ArgumentParser(
        prog="python -m shared.operator_session",
        description="The operator station playing named motions of a dataset (commands: 20 channels, metres and "
        "radians, robot frame x forward / y left / z up), with the video jitter buffer and view, the L it "
        "chooses announced to the robot, and the whole session recorded to an MCAP file.",
    )
    add_transport_arguments(p)
    add_video_arguments(p)
    p.add_argument("--robot-id", default="icub", help="robot to drive (default icub)")
    p.add_argument("--dataset", required=True, help="dataset directory (teleop dataset generate)")
    p.add_argument("--split", choices=("train", "test"), default="test", help="split of the motions (default test)")
    p.add_argument("--motions", required=True, help="comma-separated trajectory names, played in this order")
    p.add_argument("--rest-s", type=float, default=5.0, help="rest between two motions [s] (default 5)")
    p.add_argument("--lead-in-s", type=float, default=8.0,
                   help="rest before the first motion [s] (clock sync and the choice of L happen here; default 8)")
    p.add_argument("--clock-offset-s", type=float, default=0.0, help="artificial offset of this station's clock [s]")
    p.add_argument("--duration-s", type=float, default=None, help="stop after this many seconds [s] (default: the session's length)")
    p.add_argument("--record-session", required=True, metavar="FILE.mcap", help="the session recording")
    p.add_argument("--meta", default="{}", help="JSON object stored in the recording's /session message")
    p.add_argument("--stats-json", default=None, metavar="PATH", help="write the final statistics here")
    p.add_argument("--secure", metavar="DIR", default=None,
                   help="secure mode with the operator folder written by `teleop certs`: TLS with mutual "
                   "authentication (endpoints tls/HOST:PORT), every command signed (default: plain)")
    p.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    return p


def main(argv: list[str] | None = None) -> int:
    from operator_station.video_options import video_config_from_args
    from shared.transport import transport_from_args

    args = _parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        session = load_session(args.dataset, [m for m in args.motions.split(",") if m], rest_s=args.rest_s,
                               lead_in_s=args.lead_in_s, split=args.split)  # fmt: skip
        cfg = OperatorStationConfig(transport=transport_from_args(args), robot_id=args.robot_id,
                                    clock_offset_s=args.clock_offset_s)  # fmt: skip
        video = video_config_from_args(args)
        meta = json.loads(args.meta)
        if not isinstance(meta, dict):
            raise ConfigError(f"--meta must be a JSON object, got {args.meta!r}")
    except (PrescientError, json.JSONDecodeError) as e:
        print(f"operator: {e}", file=sys.stderr)
        return 2
    seg = [asdict(s) for s in session.segments]
    meta.update(segments=seg, session_duration_s=float(session.trajectory.t_s[-1]), motions=args.motions.split(","))
    duration = args.duration_s if args.duration_s is not None else float(session.trajectory.t_s[-1]) + 0.5
    sys.setswitchinterval(2e-4)  # pongs are stamped in a callback thread (see the operator CLI)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        stats = run_recorded(cfg, ReplaySource(session, loop=False), video, args.record_session, meta=meta,
                             duration_s=duration, stop=stop, secure_dir=args.secure)  # fmt: skip
    except PrescientError as e:
        print(f"operator: {e}", file=sys.stderr)
        return 1
    v = stats["video"]
    print(f"operator: sent {stats['commands_sent']} commands, received {stats['frames_received']} frames, "
          f"L = {v['playout_latency_ms']:.0f} ms, display error p99 {v['display_error_ms_p99']:.2f} ms", flush=True)
    if args.stats_json:
        Path(args.stats_json).write_text(json.dumps(stats, indent=2, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
