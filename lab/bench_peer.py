"""One end of ``teleop bench netem`` (a separate process): send one stream, record what arrives of the other.

``--role operator`` sends :class:`shared.messages.Command` at ``--rate-hz`` on the command key and records the
video frames that arrive; ``--role robot`` sends :class:`shared.messages.VideoFrame` (a real JPEG of about
``--frame-bytes``) at ``--rate-hz`` and records the commands that arrive. Send and arrival times are
``time.monotonic_ns()`` (one machine, one monotonic clock for both processes), so the one-way delay of each
message is exact. The emulator must run with ``--annotate``: each arrival's intended delay comes from the
Zenoh attachment. Writes a JSON file with the sent count and one row per arrival. With ``--secure DIR`` (the
role's folder written by ``teleop certs``) it joins the emulator over mutual TLS, as the stations do.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from pathlib import Path

import cv2
import msgpack
import numpy as np
import zenoh

from shared.channels import COMMAND_CHANNELS
from shared.errors import DecodeError
from shared.keys import Keys
from shared.messages import Command, VideoFrame, decode, new_run_id
from shared.realtime import try_realtime
from shared.transport import TransportConfig, open_session

__all__ = ["make_jpeg", "main"]


def make_jpeg(target_bytes: int, rng: np.random.Generator) -> tuple[bytes, int, int]:
    """A real JPEG of smooth noise of about ``target_bytes`` (quality searched), with its width and height."""
    h, w = 240, 320
    base = rng.integers(0, 256, (h // 8, w // 8, 3), dtype=np.uint8)
    img = cv2.resize(base, (w, h), interpolation=cv2.INTER_CUBIC)
    img = cv2.add(img, rng.integers(0, 40, (h, w, 3), dtype=np.uint8))
    best = b""
    for q in range(5, 101, 5):
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, q])
        if ok:
            best = buf.tobytes()
            if len(best) >= target_bytes:
                break
    return best, w, h


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lab.bench_peer", description=__doc__)
    p.add_argument("--role", choices=("operator", "robot"), required=True)
    p.add_argument("--connect", action="append", required=True, metavar="ENDPOINT")
    p.add_argument("--rate-hz", type=float, required=True, help="send rate [Hz]")
    p.add_argument("--frame-bytes", type=int, default=25_000, help="JPEG size (robot role) [bytes]")
    p.add_argument("--duration-s", type=float, required=True, help="sending time [s]")
    p.add_argument("--drain-s", type=float, default=3.0, help="time to keep receiving after sending stops [s]")
    p.add_argument("--warmup-s", type=float, default=1.0, help="wait after opening before sending [s]")
    p.add_argument("--out", required=True, help="result JSON file")
    p.add_argument("--robot-id", default="icub")
    p.add_argument("--realtime", action=argparse.BooleanOptionalAction, default=False,
                   help="SCHED_FIFO scheduling if permitted")
    p.add_argument("--secure", metavar="DIR", default=None,
                   help="the role's folder written by `teleop certs` (operator or robot): mutual TLS to the emulator, "
                   "endpoints tls/HOST:PORT (default: plain)")
    args = p.parse_args(argv)

    keys = Keys(args.robot_id)
    if args.realtime:
        try_realtime(10)  # before the session opens, so Zenoh's threads inherit it
    sys.setswitchinterval(2e-4)  # arrival stamps must not wait 5 ms for the GIL behind the sending loop
    arrivals: list[tuple[int, int, int, int, bool]] = []  # seq, t_send_ns, t_arrival_ns, intended_ns, dup
    rejected = {"n": 0}
    lock = threading.Lock()
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    def on_sample(sample: zenoh.Sample) -> None:
        t_arr = time.monotonic_ns()
        try:
            msg = decode(sample.payload.to_bytes())
            att = sample.attachment
            meta = msgpack.unpackb(att.to_bytes()) if att is not None else {}
        except (DecodeError, ValueError):
            rejected["n"] += 1
            return
        if isinstance(msg, Command):
            seq, t_send = msg.seq, msg.t_operator_ns
        elif isinstance(msg, VideoFrame):
            seq, t_send = msg.seq, msg.t_capture_ns
        else:
            return
        with lock:
            arrivals.append((seq, t_send, t_arr, int(meta.get("intended_delay_ns", -1)), bool(meta.get("duplicate", False))))

    transport = TransportConfig(connect=tuple(args.connect))
    if args.secure is not None:
        from shared.secure_transport import SecureDeployment, open_secure_session, secure_transport

        dep = SecureDeployment.load(args.secure)
        session_cm = open_secure_session(dep, secure_transport(dep, transport, side=args.role))
    else:
        session_cm = open_session(transport)
    with session_cm as s:
        if args.role == "operator":
            s.declare_subscriber(keys.video_all, on_sample)
            pub = s.declare_publisher(
                keys.command, priority=zenoh.Priority.REAL_TIME, express=True, congestion_control=zenoh.CongestionControl.DROP
            )
            values = np.array([0.5 * (c.lower + c.upper) for c in COMMAND_CHANNELS])
            run_id = new_run_id()

            def make(seq: int, t_ns: int) -> bytes:
                return Command(seq=seq, t_operator_ns=t_ns, values=values, run_id=run_id).encode()

        else:
            s.declare_subscriber(keys.command, on_sample)
            pub = s.declare_publisher(
                keys.video("head"), priority=zenoh.Priority.DATA_LOW, congestion_control=zenoh.CongestionControl.DROP
            )
            jpeg, w, h = make_jpeg(args.frame_bytes, np.random.default_rng(0))

            def make(seq: int, t_ns: int) -> bytes:
                return VideoFrame(seq=seq, camera="head", t_capture_ns=t_ns, width=w, height=h, jpeg=jpeg).encode()

        stop.wait(args.warmup_s)
        period_ns = int(1e9 / args.rate_hz)
        t0 = time.monotonic_ns()
        n_sent = 0
        payload_bytes = 0
        while not stop.is_set():
            due = t0 + n_sent * period_ns
            if due - t0 >= args.duration_s * 1e9:
                break
            wait = (due - time.monotonic_ns()) * 1e-9
            if wait > 0:
                stop.wait(wait)
            t_send = time.monotonic_ns()
            payload = make(n_sent, t_send)
            payload_bytes = len(payload)
            pub.put(payload)
            n_sent += 1
        stop.wait(args.drain_s)
        with lock:
            rows = list(arrivals)
    Path(args.out).write_text(
        json.dumps({"role": args.role, "sent": n_sent, "payload_bytes": payload_bytes, "rejected": rejected["n"], "arrivals": rows})
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
