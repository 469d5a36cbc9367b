"""``teleop operator`` (also ``python -m operator_station``): run the operator station.

    teleop operator --connect tcp/127.0.0.1:7447 --input synthetic --task BottleTable --web-port 8080 \
        --record view.mp4 --record-session session.mcap

The station runs the video pipeline (jitter buffer, choice of L, live view, MP4) and, with --record-session,
the session recording, through :func:`operator_station.video_session.run_with_video` as the demo's operator does.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING


from operator_station.inputs.base import InputSource
from operator_station.inputs.live import LiveSource
from operator_station.station import ClockStep, OperatorStationConfig
from operator_station.video_options import add_video_arguments, video_config_from_args
from operator_station.video_session import run_with_video
from shared.errors import ConfigError, PrescientError
from shared.foxglove_live import DEFAULT_OPERATOR_PORT, add_foxglove_arguments, foxglove_config_from_args
from shared.realtime import try_realtime
from shared.transport import add_transport_arguments, transport_from_args

__all__ = ["build_source", "console_from_args", "main"]

if TYPE_CHECKING:
    from operator_station.console.security import ConsoleSecurity

log = logging.getLogger("operator")


def build_source(kind: str, *, task: str = "BottleTable", seed: int = 0, n_motions: int = 4,
                 dataset: str | None = None, split: str = "test", rest_s: float = 5.0,
                 input_timeout_s: float = 0.5) -> InputSource:
    """The input source named on the command line, ``KIND[:ARGS]``, from the registry
    (:func:`operator_station.inputs.make_source`).

    ``synthetic``: ``n_motions`` trials of ``task`` from the human operator model, retargeted to the robot and
    played with rests in between; ``dataset``: the trajectories of a dataset split played one after another
    (both looping: the station stops by duration or Ctrl-C); ``mvn[:PORT]``: the Xsens MVN network stream on
    udp 127.0.0.1:PORT (default 9763); ``bvh:FILE[:MAPPING.json]``: a BVH file played as a live operator;
    ``browser``: the person at the operator console (no input for ``input_timeout_s`` [s]: no commands).
    """
    import operator_station.humans.source  # noqa: F401  (registers "synthetic")
    import operator_station.inputs.browser  # noqa: F401  (registers "browser")
    import operator_station.inputs.bvh_source  # noqa: F401  (registers "bvh")
    import operator_station.inputs.mvn  # noqa: F401  (registers "mvn")
    from operator_station.inputs.base import make_source_from_spec

    return make_source_from_spec(kind, task=task, seed=seed, n_motions=n_motions, dataset=dataset, split=split,
                                 rest_s=rest_s, input_timeout_s=input_timeout_s)  # fmt: skip


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="teleop operator",
        description="The operator station: sends commands (20 channels, metres and radians, robot frame: x forward, "
        "y left, z up, origin on the floor between the feet) at a fixed rate, answers the robot's clock pings, "
        "receives video into a jitter buffer that shows each frame at its capture time + a playout latency L "
        "(announced to the robot as its tau_b_hat), with a live view (web page or window; its URL is printed), "
        "an optional MP4 of the view and an optional MCAP recording of the session.",
    )
    add_transport_arguments(p)
    # a free port by default (its URL is printed): several stations may run on one host
    add_video_arguments(p, web_port=0)
    p.add_argument("--record-session", default=None, metavar="FILE.mcap",
                   help="record the session (commands, telemetry, display events, clock, JPEGs; operator-clock "
                   "ns) to this MCAP file (default: none)")
    p.add_argument("--meta", default="{}", help="JSON object stored in the recording's /session message")
    add_foxglove_arguments(p, default_port=DEFAULT_OPERATOR_PORT)
    p.add_argument("--robot-id", default="icub", help="robot to drive (default icub)")
    p.add_argument("--input", default="synthetic", metavar="KIND[:ARGS]",
                   help="command source: synthetic, dataset, mvn[:PORT] (Xsens MVN stream, udp 127.0.0.1, default "
                   "port 9763), bvh:FILE[:MAPPING.json] (a BVH file played live), browser (the person at the operator "
                   "console: pointer, keyboard, gamepad or WebXR; turns the console on); default synthetic")
    _add_console_arguments(p)
    p.add_argument("--task", default="BottleTable", help="task of the synthetic operator (default BottleTable)")
    p.add_argument("--motions", type=int, default=4, help="synthetic trials played in a loop (default 4)")
    p.add_argument("--dataset", default=None, help="dataset directory (with --input dataset)")
    p.add_argument("--split", choices=("train", "test"), default="test", help="dataset split (default test)")
    p.add_argument("--rest-s", type=float, default=5.0,
                   help="rest between motions [s] (default 5: longer than the robot's end-of-motion rule, hands still "
                   "for 2 s, so that the prescient robot separates the motions)")
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic operator (default 0)")
    p.add_argument("--rate-hz", type=float, default=100.0, help="command rate [Hz] (default 100)")
    p.add_argument("--clock-offset-s", type=float, default=0.0,
                   help="artificial offset of this station's clock [s] (act like an unsynchronised host)")
    p.add_argument("--clock-drift-ppm", type=float, default=0.0, help="artificial drift of this station's clock [ppm]")
    p.add_argument("--clock-step", action="append", default=[], metavar="AT_S:DELTA_S",
                   help="step this station's clock by DELTA_S seconds AT_S seconds after start (repeatable)")
    p.add_argument("--duration-s", type=float, default=None, help="stop after this many seconds (default: Ctrl-C)")
    p.add_argument("--stats-json", default=None, metavar="PATH", help="write the final statistics here")
    p.add_argument("--realtime", action="store_true",
                   help="SCHED_FIFO scheduling when permitted (tighter command pacing and pong stamping)")
    p.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    p.add_argument("--secure", metavar="DIR", default=None,
                   help="secure mode with the operator folder written by `teleop certs`: TLS with mutual "
                   "authentication (endpoints tls/HOST:PORT) and every command signed with the operator's key "
                   "(default: plain)")
    p.add_argument("--estop-at", type=float, default=None, metavar="S",
                   help="send an emergency stop S seconds after start (category 1: the robot stops, then its actuators "
                   "are disabled until a reset). At any time a person can also type e + Enter (stop) or r + Enter "
                   "(reset) in this terminal, or send SIGUSR1 (stop) / SIGUSR2 (reset) to this process")
    p.add_argument("--estop-reset-at", type=float, default=None, metavar="S",
                   help="send the explicit reset of the emergency stop S seconds after start")
    return p


def _add_console_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("operator console (in the browser; docs/console.md)")
    g.add_argument("--console", action="store_true",
                   help="serve the operator console (view, figures, e-stop; with --input browser also the input); "
                   "its URL, with this run's token, is printed")
    g.add_argument("--console-host", default="127.0.0.1",
                   help="address of the console (default 127.0.0.1; any other needs the three --console-* TLS files)")
    g.add_argument("--console-port", type=int, default=0, help="port of the console (default 0: a free one)")
    g.add_argument("--console-cert", default=None, metavar="PEM", help="HTTPS: the console's server certificate")
    g.add_argument("--console-key", default=None, metavar="PEM", help="HTTPS: its private key")
    g.add_argument("--console-client-ca", default=None, metavar="PEM",
                   help="HTTPS: CA of the operators' browser client certificates (required), e.g. DIR/ca/operator-ca.pem")
    g.add_argument("--input-timeout-s", type=float, default=0.5, metavar="S",
                   help="browser input: no input message for S seconds and no command is sent (the robot's watchdog "
                   "stops it) (default 0.5)")


def console_from_args(args: argparse.Namespace) -> "ConsoleSecurity | None":
    """The console's settings from the options (None when it is off); raises ConfigError."""
    from operator_station.console.security import ConsoleSecurity, ConsoleTLS

    if not (args.console or args.input == "browser"):
        return None
    files = (args.console_cert, args.console_key, args.console_client_ca)
    if any(f is not None for f in files) and not all(f is not None for f in files):
        raise ConfigError("HTTPS for the console needs all three of --console-cert, --console-key, --console-client-ca")
    tls = ConsoleTLS(*files) if all(f is not None for f in files) else None
    return ConsoleSecurity(host=args.console_host, port=args.console_port, tls=tls)


def _estop_keys(requests, stop: threading.Event) -> None:
    """Typed lines on a terminal: ``e`` = emergency stop, ``r`` = its reset (daemon thread)."""
    import select

    while not stop.is_set():
        try:
            ready, _, _ = select.select([sys.stdin], [], [], 0.2)
            if not ready:
                continue
            line = sys.stdin.readline()
        except (OSError, ValueError):
            return
        if not line:
            return
        key = line.strip().lower()
        if key in ("e", "estop", "stop"):
            requests.put(True)
        elif key in ("r", "reset"):
            requests.put(False)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        steps = []
        for s in args.clock_step:
            try:
                at, delta = (float(x) for x in s.split(":"))
            except ValueError:
                raise ConfigError(f"--clock-step {s!r} must be AT_S:DELTA_S, e.g. 20:0.5") from None
            steps.append(ClockStep(at_s=at, delta_s=delta))
        cfg = OperatorStationConfig(
            transport=transport_from_args(args),
            robot_id=args.robot_id,
            command_rate_hz=args.rate_hz,
            clock_offset_s=args.clock_offset_s,
            clock_drift_ppm=args.clock_drift_ppm,
            clock_steps=tuple(steps),
            estop_at_s=args.estop_at,
            estop_reset_at_s=args.estop_reset_at,
        )
        console = console_from_args(args)
        if console is not None and args.live_view == "auto":
            args.live_view = "none"  # the console shows the view
        video = video_config_from_args(args)
        foxglove_live = foxglove_config_from_args(args, name=f"prescient operator {args.robot_id}")
        meta = json.loads(args.meta)
        if not isinstance(meta, dict):
            raise ConfigError(f"--meta must be a JSON object, got {args.meta!r}")
        source = build_source(args.input, task=args.task, seed=args.seed, n_motions=args.motions,
                              dataset=args.dataset, split=args.split, rest_s=args.rest_s,
                              input_timeout_s=args.input_timeout_s)  # fmt: skip
    except (PrescientError, json.JSONDecodeError) as e:
        print(f"teleop operator: {e}", file=sys.stderr)
        return 2
    # pongs are stamped in a Zenoh callback thread: it must not wait 5 ms (CPython's default switch
    # interval) for the GIL behind the command loop, or the wait shows up as delay asymmetry
    sys.setswitchinterval(2e-4)
    if args.realtime:
        try_realtime(10)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    import queue

    estop_requests: "queue.SimpleQueue[bool]" = queue.SimpleQueue()
    signal.signal(signal.SIGUSR1, lambda *_: estop_requests.put(True))
    signal.signal(signal.SIGUSR2, lambda *_: estop_requests.put(False))
    if sys.stdin is not None and sys.stdin.isatty():
        threading.Thread(target=_estop_keys, args=(estop_requests, stop), daemon=True, name="estop-keys").start()
        print("operator: type e + Enter for an emergency stop, r + Enter to reset it", flush=True)
    try:
        with source:
            stats = run_with_video(cfg, source, video, record_session=args.record_session, meta=meta,
                                   duration_s=args.duration_s, stop=stop, secure_dir=args.secure,
                                   estop_requests=estop_requests, foxglove_live=foxglove_live,
                                   console=console)  # fmt: skip
    except PrescientError as e:
        print(f"teleop operator: {e}", file=sys.stderr)
        return 1
    print(f"operator: sent {stats['commands_sent']} commands, answered {stats['pongs_sent']} pings, "
          f"received {stats['frames_received']} frames and {stats['telemetry_received']} telemetry messages")
    if isinstance(source, LiveSource):  # samples accepted, rejected by reason, polls while stale
        print(f"operator: input {json.dumps(source.stats())}")
    v = stats["video"]
    if v.get("playout_latency_ms") is not None:
        print(f"operator: L = {v['playout_latency_ms']:.0f} ms, display error p99 {v['display_error_ms_p99']:.2f} ms")
    if args.stats_json:
        Path(args.stats_json).write_text(json.dumps(stats, indent=2, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
