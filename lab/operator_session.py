"""The operator station with its video pipeline and a session recording (what the demo runs as its operator).

``python -m lab.operator_session --connect EP --dataset DIR --motions NAME,NAME --record-session FILE.mcap
--record FILE.mp4``: plays the named test motions of a dataset one after another with rests (the operator's
session), through :func:`operator_station.video_session.run_with_video` (the video pipeline, the L it chooses
announced to the robot, and the session recorded to an MCAP file), the same wiring as ``teleop operator``; the
recording also holds the session's segments.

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

from operator_station.inputs.base import InputSource
from operator_station.inputs.replay import ReplaySource, Session, build_session
from operator_station.station import OperatorStationConfig
from operator_station.video_pipeline import VideoPipelineConfig
from operator_station.video_session import run_with_video
from shared.errors import ConfigError, PrescientError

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


def run_recorded(cfg: OperatorStationConfig, source: InputSource, video: VideoPipelineConfig,
                 record_session: str | Path, *, meta: dict[str, Any] | None = None, duration_s: float | None = None,
                 stop: threading.Event | None = None, secure_dir: str | None = None) -> dict[str, Any]:  # fmt: skip
    """Run the operator station with the video pipeline and the session recording: the same wiring as
    ``teleop operator`` (:func:`operator_station.video_session.run_with_video`), the recording mandatory.

    Returns:
        The station's statistics with ``"video"`` (the pipeline's flat statistics) and ``"recorded"`` (messages
        per topic).
    """
    return run_with_video(cfg, source, video, record_session=record_session, meta=meta, duration_s=duration_s,
                          stop=stop, secure_dir=secure_dir)  # fmt: skip


def _parser() -> argparse.ArgumentParser:
    from operator_station.video_options import add_video_arguments
    from shared.transport import add_transport_arguments

    p = argparse.ArgumentParser(
        prog="python -m lab.operator_session",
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
