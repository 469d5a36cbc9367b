"""The operator's video over a time window, from what its jitter buffer did (pure: arrays in, figures out).

The fault campaign (:mod:`lab.bench_faults`) needs the video figures of each fault's window, while the jitter
buffer (:mod:`operator_station.jitter_buffer`) keeps only counters since its start. The operator's session
recording holds every frame's arrival (``/video/<camera>``: arrival time, sequence number) and every display
event the buffer emitted (``/display``: ``kind`` "frame" or "freeze", ``scheduled_ns``, ``frame_seq``,
``latency_ns``). From these two streams of one camera (one buffer instance) the buffer's counters over any
window follow, with the buffer's own definitions:

* ``frames_received``: frames that arrived in the window (duplicates included, like ``received``);
* ``late_dropped``: frames that arrived in the window, were not duplicates, and were never shown although a later
  frame was (a frame newer than the stream's last shown one is ``unresolved``: queued or dropped); those older
  than the newest frame shown in pass-through (before L) count as ``unscheduled_dropped`` instead (a frame of
  the pass-through range that arrives after the first frame shown at L is counted late, the buffer counts it
  unscheduled: a rare case at L's start);
* ``frames_lost``: sequence numbers skipped over by a shown frame and never received, counted at the scheduled
  time of the shown frame that skipped them (when the buffer counts them lost);
* freezes: an episode starts at the scheduled time of the first ``freeze`` event after a shown frame and ends at
  the scheduled time of the next shown frame (the buffer's ``total_freeze_ms`` / ``longest_freeze_ms``); an
  episode belongs to the window it starts in; one still open when the stream ends lasts until ``t_stream_end_ns``.

A restarted robot numbers its frames from 0 again and the buffer starts the stream over
(:meth:`operator_station.jitter_buffer.JitterBuffer.push`): :func:`split_restarts` cuts a stream at the same
point (an arrival numbered at or below the highest so far but captured more than ``restart_after_ns`` after it,
robot clock; the display events at the first shown frame numbered below the previous one), and the figures are
summed over the pieces.

All times on one clock [ns] (the campaign converts the operator's clock to this machine's monotonic clock
first). Over a whole recording these figures equal the buffer's final counters (``late_dropped`` +
``overflow_dropped`` for drops: an eviction is not told apart; tested against the real buffer).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.errors import ValidationError

__all__ = ["CameraStream", "FreezeEpisode", "freeze_episodes", "split_restarts", "VideoWindowFigures",
           "video_window_figures"]


@dataclass(frozen=True)
class CameraStream:
    """What one jitter buffer instance did with one camera's frames.

    Attributes:
        camera: the camera's name.
        arrival_ns: arrival time of every frame pushed, shape (n,) [ns], in push order.
        arrival_seq: its sequence number, shape (n,).
        event_scheduled_ns: scheduled playout time of every display event, shape (m,) [ns], in emission order.
        event_kind_freeze: True for a ``freeze`` event (the last frame repeated), False for a shown frame, (m,).
        event_seq: the frame shown (for a freeze: the frame left on screen), shape (m,).
        event_scheduled: True when the event was played out at a fixed latency L (False in pass-through), (m,).
        t_stream_end_ns: when the stream's record ends (the process stopped) [ns].
        arrival_capture_ns: capture time of every frame pushed (robot clock), shape (n,) [ns]; None: the robot
            never restarted in this record (no :func:`split_restarts`).
    """

    camera: str
    arrival_ns: np.ndarray
    arrival_seq: np.ndarray
    event_scheduled_ns: np.ndarray
    event_kind_freeze: np.ndarray
    event_seq: np.ndarray
    event_scheduled: np.ndarray
    t_stream_end_ns: int
    arrival_capture_ns: np.ndarray | None = None

    def __post_init__(self) -> None:
        n, m = np.shape(self.arrival_ns), np.shape(self.event_scheduled_ns)
        if np.shape(self.arrival_seq) != n or len(n) != 1:
            raise ValidationError(f"camera {self.camera!r}: arrival_ns and arrival_seq must be (n,) arrays")
        for name in ("event_kind_freeze", "event_seq", "event_scheduled"):
            if np.shape(getattr(self, name)) != m or len(m) != 1:
                raise ValidationError(f"camera {self.camera!r}: {name} must have the shape of event_scheduled_ns {m}")


@dataclass(frozen=True)
class FreezeEpisode:
    """One freeze: the screen kept the last frame from ``t_start_ns`` for ``duration_ns`` [ns]."""

    camera: str
    t_start_ns: int
    duration_ns: int
    ended: bool


def split_restarts(stream: CameraStream, restart_after_ns: int = 1_000_000_000) -> list[CameraStream]:
    """The pieces of ``stream`` between robot restarts (module docstring), in order; ``[stream]`` when there is
    none or ``arrival_capture_ns`` is None."""
    if stream.arrival_capture_ns is None or len(stream.arrival_seq) == 0:
        return [stream]
    seq = np.asarray(stream.arrival_seq, dtype=np.int64)
    cap = np.asarray(stream.arrival_capture_ns, dtype=np.int64)
    cuts_a: list[int] = []
    top_seq, top_cap = int(seq[0]), int(cap[0])
    for i in range(1, seq.size):
        q, c = int(seq[i]), int(cap[i])
        if q <= top_seq and c > top_cap + restart_after_ns:
            cuts_a.append(i)
            top_seq, top_cap = q, c
        elif q > top_seq:
            top_seq, top_cap = q, c
    if not cuts_a:
        return [stream]
    ev_q = np.asarray(stream.event_seq, dtype=np.int64)
    ev_fz = np.asarray(stream.event_kind_freeze, dtype=bool)
    cuts_e: list[int] = []
    prev: int | None = None
    for j in range(ev_q.size):
        if ev_fz[j]:
            continue
        if prev is not None and int(ev_q[j]) < prev and len(cuts_e) < len(cuts_a):
            cuts_e.append(j)
        prev = int(ev_q[j])
    cuts_e += [ev_q.size] * (len(cuts_a) - len(cuts_e))  # a restart whose new frames were never shown
    pieces: list[CameraStream] = []
    a0 = e0 = 0
    ev_t = np.asarray(stream.event_scheduled_ns, dtype=np.int64)
    for a1, e1 in [*zip(cuts_a, cuts_e), (seq.size, ev_q.size)]:
        end = int(ev_t[e1]) if e1 < ev_q.size else int(stream.t_stream_end_ns)
        pieces.append(CameraStream(
            stream.camera, stream.arrival_ns[a0:a1], stream.arrival_seq[a0:a1], stream.event_scheduled_ns[e0:e1],
            stream.event_kind_freeze[e0:e1], stream.event_seq[e0:e1], stream.event_scheduled[e0:e1],
            end if (a1, e1) != (seq.size, ev_q.size) else int(stream.t_stream_end_ns), cap[a0:a1],
        ))  # fmt: skip
        a0, e0 = a1, e1
    return pieces


def freeze_episodes(stream: CameraStream) -> list[FreezeEpisode]:
    """The freeze episodes of a stream, in order (module docstring)."""
    out: list[FreezeEpisode] = []
    start: int | None = None
    for t, fz in zip(stream.event_scheduled_ns.tolist(), stream.event_kind_freeze.tolist()):
        if fz:
            if start is None:
                start = int(t)
        elif start is not None:
            out.append(FreezeEpisode(stream.camera, start, int(t) - start, True))
            start = None
    if start is not None:
        out.append(FreezeEpisode(stream.camera, start, max(0, int(stream.t_stream_end_ns) - start), False))
    return out


@dataclass(frozen=True)
class VideoWindowFigures:
    """The video figures of one window, summed over the streams given (module docstring for the definitions).

    Attributes:
        frames_received, late_dropped, unscheduled_dropped, duplicates, frames_lost: counts [frames].
        unresolved: frames not shown and newer than the last frame shown of their stream: still queued when the
            stream ended, or dropped late after its last shown frame (the recording cannot tell) [frames].
        late_dropped_fraction: late_dropped / frames_received (0 when nothing arrived) [-].
        freezes: episodes that started in the window.
        longest_freeze_s, total_freeze_s: of those episodes [s] (0 when none).
        frames_shown: frames shown (display events of kind "frame") scheduled in the window.
        episodes: those episodes, in time order.
    """

    frames_received: int
    late_dropped: int
    unscheduled_dropped: int
    duplicates: int
    unresolved: int
    frames_lost: int
    late_dropped_fraction: float
    freezes: int
    longest_freeze_s: float
    total_freeze_s: float
    frames_shown: int
    episodes: tuple[FreezeEpisode, ...]


def _stream_counts(s: CameraStream, t0: int, t1: int) -> dict[str, int]:
    arr_t = np.asarray(s.arrival_ns, dtype=np.int64)
    arr_q = np.asarray(s.arrival_seq, dtype=np.int64)
    ev_t = np.asarray(s.event_scheduled_ns, dtype=np.int64)
    ev_fz = np.asarray(s.event_kind_freeze, dtype=bool)
    ev_q = np.asarray(s.event_seq, dtype=np.int64)
    ev_sched = np.asarray(s.event_scheduled, dtype=bool)
    shown_q = ev_q[~ev_fz]
    shown_set = set(shown_q.tolist())
    max_shown = int(shown_q.max()) if shown_q.size else -1
    # the buffer applies L from a sequence number on, and in pass-through it drops only frames older than one
    # shown: a dropped frame older than the newest frame shown in pass-through was unscheduled, others were late
    pt = ev_q[~ev_sched & ~ev_fz]
    q_pass_through = int(pt.max()) if pt.size else -1
    in_w = (arr_t >= t0) & (arr_t < t1)
    seen: set[int] = set()
    late = unsched = dup = unresolved = 0
    for q, w in zip(arr_q.tolist(), in_w.tolist()):
        first = q not in seen
        seen.add(q)
        if not w:
            continue
        if not first:
            dup += 1
        elif q not in shown_set and q < max_shown:
            if q < q_pass_through:
                unsched += 1
            else:
                late += 1
        elif q not in shown_set:
            unresolved += 1
    # losses: gaps between consecutive shown frames never received, counted when the later frame is scheduled
    lost = 0
    received = set(arr_q.tolist())
    shown_t = ev_t[~ev_fz]
    for k in range(1, shown_q.size):
        a, b = int(shown_q[k - 1]), int(shown_q[k])
        if t0 <= int(shown_t[k]) < t1 and b > a + 1:
            lost += sum(1 for m in range(a + 1, b) if m not in received)
    return {"received": int(in_w.sum()), "late": late, "unsched": unsched, "dup": dup, "unresolved": unresolved, "lost": lost,
            "shown": int(((shown_t >= t0) & (shown_t < t1)).sum())}  # fmt: skip


def video_window_figures(streams: list[CameraStream], t_start_ns: int, t_end_ns: int) -> VideoWindowFigures:
    """The video figures of the window [t_start_ns, t_end_ns) [ns], summed over ``streams`` (several cameras,
    and several buffer instances when the operator station was restarted)."""
    if t_end_ns < t_start_ns:
        raise ValidationError(f"window end {t_end_ns} ns is before its start {t_start_ns} ns", reason="range")
    tot = {"received": 0, "late": 0, "unsched": 0, "dup": 0, "unresolved": 0, "lost": 0, "shown": 0}
    episodes: list[FreezeEpisode] = []
    for s in [piece for st in streams for piece in split_restarts(st)]:
        for k, v in _stream_counts(s, t_start_ns, t_end_ns).items():
            tot[k] += v
        episodes += [e for e in freeze_episodes(s) if t_start_ns <= e.t_start_ns < t_end_ns]
    episodes.sort(key=lambda e: e.t_start_ns)
    durs = [e.duration_ns * 1e-9 for e in episodes]
    return VideoWindowFigures(
        frames_received=tot["received"],
        late_dropped=tot["late"],
        unscheduled_dropped=tot["unsched"],
        duplicates=tot["dup"],
        unresolved=tot["unresolved"],
        frames_lost=tot["lost"],
        late_dropped_fraction=tot["late"] / tot["received"] if tot["received"] else 0.0,
        freezes=len(episodes),
        longest_freeze_s=max(durs) if durs else 0.0,
        total_freeze_s=float(sum(durs)),
        frames_shown=tot["shown"],
        episodes=tuple(episodes),
    )
