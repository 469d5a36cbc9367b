"""``teleop record --task NAME --input KIND --out DIR``: record demonstrations of a task without delay.

    teleop robot --listen tcp/127.0.0.1:7447 &                       # the robot, no emulator in between
    teleop tools mvn-send DATASET --task BottleTable &              # or a real suit streaming to port 9763
    teleop record --connect tcp/127.0.0.1:7447 --task BottleTable --input mvn --out demos/ --demos 6
    teleop train demos/ --out library.npz

Only parses: the work is :func:`operator_station.record.run_record`.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading

from operator_station.cli import build_source
from operator_station.inputs.live import LiveSource
from operator_station.record import RecordConfig, run_record
from operator_station.station import OperatorStationConfig
from operator_station.video_options import add_video_arguments, video_config_from_args
from shared.errors import PrescientError
from shared.transport import add_transport_arguments, transport_from_args

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="teleop record",
        description="Teleoperate the robot without delay (connect to the robot directly, not through the emulator) "
        "and record each demonstration: the commands sent (20 channels, m and rad, robot frame, 100 Hz) are cut by "
        "the robot's onset/end rule (hands faster than 0.04 m/s to start, slower than 0.03 m/s for 2 s to end; "
        "1 s of rest kept on each side) and appended to the dataset in DIR with the task label, ready for "
        "`teleop train DIR`. Rest at least 2 s between demonstrations.",
    )
    add_transport_arguments(p)
    add_video_arguments(p, web_port=0)
    p.add_argument("--task", required=True, help="task label of the demonstrations (e.g. BottleTable)")
    p.add_argument("--input", default="mvn", metavar="KIND[:ARGS]",
                   help="input: mvn[:PORT] (Xsens MVN stream on udp 127.0.0.1, default 9763), bvh:FILE[:MAPPING.json], "
                   "synthetic or dataset (default mvn)")
    p.add_argument("--out", required=True, help="dataset directory (created, or appended to)")
    p.add_argument("--split", choices=("train", "test"), default="train", help="dataset split (default train)")
    p.add_argument("--demos", type=int, default=None, metavar="N", help="stop after N demonstrations (default: Ctrl-C)")
    p.add_argument("--duration-s", type=float, default=None, help="stop after this many seconds [s] (default: Ctrl-C)")
    p.add_argument("--robot-id", default="icub", help="robot to drive (default icub)")
    p.add_argument("--robot-wait-s", type=float, default=10.0,
                   help="wait at most this long for the robot to take this run [s] (default 10; 0 to record without "
                   "a robot)")
    p.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        cfg = OperatorStationConfig(transport=transport_from_args(args), robot_id=args.robot_id,
                                    robot_wait_s=args.robot_wait_s)  # fmt: skip
        rc = RecordConfig(args.out, args.task, input_kind=args.input, split=args.split, max_demos=args.demos)
        video = video_config_from_args(args)
        source = build_source(args.input)
    except PrescientError as e:
        print(f"teleop record: {e}", file=sys.stderr)
        return 2
    sys.setswitchinterval(2e-4)  # as teleop operator: pongs stamped promptly beside the command loop
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        with source:
            stats = run_record(cfg, source, video, rc, duration_s=args.duration_s, stop=stop)
    except PrescientError as e:
        print(f"teleop record: {e}", file=sys.stderr)
        return 1
    print(f"record: {len(stats['recorded'])} demonstrations of {args.task} written to {args.out} "
          f"({stats['commands_sent']} commands sent)", flush=True)  # fmt: skip
    if isinstance(source, LiveSource):
        print(f"record: input {json.dumps(source.stats())}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
