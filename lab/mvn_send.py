"""``teleop tools mvn-send FILE``: a simulated Xsens MVN suit streaming dataset motions as real MXTP02 datagrams.

FILE is a dataset directory (``teleop dataset generate``; its human-space files are streamed) or one human-space
trajectory CSV (``t_s,<HUMAN_CHANNELS>``). The motions are played one after another with rests in between (the
person moves back to the next motion's first pose over the first half of the rest, then waits), each
pose turned into the 23 segments of a suit (:func:`operator_station.inputs.skeleton.pose_from_human_channels`) and
encoded (:func:`operator_station.inputs.mvn_datagram.encode_mvn_datagram`), sent over UDP to 127.0.0.1 at about
60 Hz on absolute deadlines, as MVN's network streamer does.

:func:`human_session` and :func:`datagram_schedule` are pure; :func:`send` is the thin loop (clock and sleep
injected).
"""

from __future__ import annotations

import argparse
import socket
import sys
import time
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np

from operator_station.human_body import HumanBody
from operator_station.inputs.mvn import MVN_DEFAULT_PORT
from operator_station.inputs.mvn_datagram import encode_mvn_datagram
from operator_station.inputs.skeleton import pose_from_human_channels
from operator_station.retargeting import HUMAN_CHANNELS
from shared.errors import ConfigError, PrescientError
from shared.min_jerk import min_jerk_profile
from shared.trajectory import Trajectory

__all__ = ["load_human_motions", "human_session", "datagram_schedule", "send", "main"]


def load_human_motions(path: str | Path, *, split: str | None = None, tasks: Sequence[str] = (),
                       limit: int | None = None) -> list[Trajectory]:  # fmt: skip
    """The human-space motions of a dataset directory (``split`` train/test or both; only ``tasks`` if given;
    at most ``limit`` per task) or of one human-space CSV file."""
    from shared.dataset import load_dataset, read_trajectory_csv

    p = Path(path)
    if p.is_file():
        return [read_trajectory_csv(p, expected_channels=HUMAN_CHANNELS, name=p.stem)]
    ds = load_dataset(p, with_human=True)
    trajs = [t for s in (("train", "test") if split is None else (split,)) for t in ds.split(s)]
    out: list[Trajectory] = []
    count: dict[str, int] = {}
    for t in trajs:
        if tasks and t.task not in tasks:
            continue
        if limit is not None and count.get(str(t.task), 0) >= limit:
            continue
        h = ds.human.get(t.name)
        if h is None:
            raise ConfigError(f"dataset {p}: trajectory {t.name!r} has no human-space file; generate the dataset "
                              "with `teleop dataset generate` (it writes human/<name>.csv)")  # fmt: skip
        out.append(h)
        count[str(t.task)] = count.get(str(t.task), 0) + 1
    if not out:
        raise ConfigError(f"dataset {p}: no trajectories of tasks {list(tasks) or 'any'} in split {split or 'any'}; "
                          f"its tasks: {', '.join(ds.tasks)}")  # fmt: skip
    return out


def human_session(motions: Sequence[Trajectory], *, rest_s: float = 5.0, lead_in_s: float = 2.0,
                  tail_s: float = 3.0) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The motions as one stream: (t_s (n,) from 0 [s], values (n, len(HUMAN_CHANNELS)) [m, rad]).

    ``lead_in_s`` of the first pose before the first motion, ``rest_s`` between motions (a minimum-jerk move to the
    next first pose over its first half, then held: a person back at rest waits before the next demonstration,
    as the onset rule needs stillness before a motion), ``tail_s`` of the last pose at the end [s]. Each motion
    must be sampled uniformly; the stream keeps the first motion's rate.
    """
    if not motions:
        raise ConfigError("mvn-send needs at least one motion")
    dt = float(np.median(np.diff(motions[0].t_s))) if motions[0].n_samples > 1 else 0.01
    parts = [np.tile(motions[0].select(HUMAN_CHANNELS)[0], (int(round(lead_in_s / dt)), 1))]
    for i, m in enumerate(motions):
        v = m.select(HUMAN_CHANNELS)
        parts.append(v)
        nxt = motions[i + 1].select(HUMAN_CHANNELS)[0] if i + 1 < len(motions) else v[-1]
        n_gap = int(round((rest_s if i + 1 < len(motions) else tail_s) / dt))
        half = n_gap // 2
        s = min_jerk_profile(np.arange(1, n_gap + 1) / max(half, 1))[:, None]
        parts.append(v[-1][None, :] + s * (nxt - v[-1])[None, :])
    values = np.concatenate(parts)
    return np.arange(values.shape[0]) * dt, values


def datagram_schedule(t_s: np.ndarray, values: np.ndarray, *, rate_hz: float = 60.0, body: HumanBody = HumanBody(),
                      loop: bool = False) -> Iterator[tuple[float, bytes]]:  # fmt: skip
    """(send time from the start [s], datagram) at ``rate_hz``: at time k / rate_hz the newest sample at or before
    it, as a suit sampling the person. Endless with ``loop``."""
    if not 1.0 <= rate_hz <= 1000.0:
        raise ConfigError(f"mvn-send: rate {rate_hz!r} Hz must be in [1, 1000] Hz (MVN streams at 60 to 240 Hz)")
    span = float(t_s[-1] - t_s[0])
    n = int(np.floor(span * rate_hz)) + 1
    k = 0
    while loop or k < n:
        t = k / rate_hz
        i = int(np.searchsorted(t_s - t_s[0], t % (span + 1.0 / rate_hz) if loop else t, side="right") - 1)
        pose = pose_from_human_channels(values[max(i, 0)], body)
        yield t, encode_mvn_datagram(pose, sample_counter=k, time_code_ms=int(round(t * 1000)))
        k += 1


def send(schedule: Iterator[tuple[float, bytes]], sock: socket.socket, address: tuple[str, int], *,
         now_s: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
         duration_s: float | None = None) -> int:  # fmt: skip
    """Send each datagram of ``schedule`` at its time after the start (absolute deadlines); returns the count."""
    t0 = now_s()
    sent = 0
    for t, data in schedule:
        if duration_s is not None and t >= duration_s:
            break
        wait = t0 + t - now_s()
        if wait > 0:
            sleep(wait)
        sock.sendto(data, address)
        sent += 1
    return sent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="teleop tools mvn-send",
        description="A simulated Xsens MVN suit: stream the human-space motions of a dataset (or of one human-space "
        "CSV) as MVN network-stream datagrams (MXTP02: 23 segments, positions in m, quaternions) over UDP to "
        "127.0.0.1, for `teleop operator --input mvn` and `teleop record --input mvn` without a suit.",
    )
    ap.add_argument("file", help="dataset directory (with human/ files) or a human-space trajectory CSV")
    ap.add_argument("--port", type=int, default=MVN_DEFAULT_PORT, help=f"UDP port on 127.0.0.1 (default {MVN_DEFAULT_PORT})")
    ap.add_argument("--rate-hz", type=float, default=60.0, help="datagram rate [Hz] (default 60, MVN's usual rate)")
    ap.add_argument("--task", action="append", default=[], help="only this task's motions (repeatable; default all)")
    ap.add_argument("--split", choices=("train", "test"), default=None, help="dataset split (default both)")
    ap.add_argument("--limit", type=int, default=None, help="at most this many motions per task")
    ap.add_argument("--rest-s", type=float, default=5.0, help="rest between motions [s] (default 5: longer than the "
                    "2 s of stillness that end a demonstration)")
    ap.add_argument("--lead-in-s", type=float, default=2.0, help="hold the first pose this long first [s] (default 2)")
    ap.add_argument("--tail-s", type=float, default=3.0, help="hold the last pose this long at the end [s] (default 3)")
    ap.add_argument("--height-m", type=float, default=1.75, help="the simulated person's height [m] (default 1.75)")
    ap.add_argument("--loop", action="store_true", help="start again after the end (until Ctrl-C or --duration-s)")
    ap.add_argument("--duration-s", type=float, default=None, help="stop after this long [s]")
    args = ap.parse_args(argv)
    try:
        motions = load_human_motions(args.file, split=args.split, tasks=args.task, limit=args.limit)
        t, v = human_session(motions, rest_s=args.rest_s, lead_in_s=args.lead_in_s, tail_s=args.tail_s)
        schedule = datagram_schedule(t, v, rate_hz=args.rate_hz, body=HumanBody(args.height_m), loop=args.loop)
    except PrescientError as e:
        print(f"teleop tools mvn-send: {e}", file=sys.stderr)
        return 2
    print(f"mvn-send: {len(motions)} motions, {t[-1]:.1f} s, to udp 127.0.0.1:{args.port} at {args.rate_hz:g} Hz", flush=True)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            n = send(schedule, sock, ("127.0.0.1", args.port), duration_s=args.duration_s)
        except KeyboardInterrupt:
            return 0
    print(f"mvn-send: sent {n} datagrams", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
