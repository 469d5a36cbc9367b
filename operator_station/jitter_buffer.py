"""The operator's fixed-latency video jitter buffer (pure: no I/O, no sleeping, time passed in).

Playout rule (METHOD.md, "Delays"; NETWORK.md, "A fixed-size video jitter buffer"): a frame of camera ``c``
with sequence number ``k``, captured at robot time ``t_capture_ns`` and carrying the offset estimate
``theta_ns`` (operator clock - robot clock), is scheduled on the operator's clock at

    due(k) = t_capture_ns(k) + theta_ns(k) + L(k)                                       [ns]

where L is the one fixed playout latency the robot uses as tau_b_hat (eq. 4 of the paper). ``L(k)`` is the
latency in force for that frame: a change of L is given with an effective sequence number per camera and
applies from that frame on (a frame boundary). Frames are shown strictly in sequence order; the scheduled
time is made non-decreasing along the stream (``max(due(k), scheduled(previous shown))``).

What the buffer does (GStreamer rtpjitterbuffer in "synced" mode / WebRTC video, with their names):

* reorder: frames leave in sequence order whatever order they arrived in;
* ``duplicates``: a sequence number already received is dropped;
* ``late_dropped``: a frame arriving after its playout time, or older than the last frame shown, is dropped
  (late frames are never shown); before L is known there is no playout time, and a frame older than the last
  one shown is counted apart (``unscheduled_dropped``);
* ``lost``: a sequence number skipped over when a later frame was shown and never received since;
* freeze: when a frame is missing at its expected playout time, the last frame stays on screen: the buffer
  emits a ``freeze`` display event (the repeated frame) at each missing frame's expected playout time,
  counts ``freezes`` (episodes), their total and ``longest_freeze_ms``;
* bounded: at most ``max_frames`` per camera; on overflow the oldest queued frame is evicted
  (``overflow_dropped``);
* before L is known (clock not converged yet) frames pass through: each is due when it arrives;
* a restarted robot (``stream_restarts``): its cameras number frames from 0 again. A frame whose sequence
  number is not above the last one shown but that was captured more than ``restart_after_ns`` later (operator
  clock) cannot belong to the same stream, so the stream starts over: sequence state and queue cleared
  (frames still queued are counted in ``overflow_dropped``), the L in force kept from the new stream's first
  frame on, counters and statistics kept. Without this every frame of the new run would be dropped as a
  duplicate or as older than the last one shown until its numbers caught up with the old run's.

The display loop asks :meth:`JitterBuffer.next_due_ns` when to wake, calls :meth:`JitterBuffer.pop_due` and
reports when it handed each event to the viewer with :meth:`JitterBuffer.record_display`, which gives the
display-time error (handed - scheduled) and the glass-to-glass latency (handed - capture on the operator
clock). The buffer is not thread-safe: its owner locks around it.
"""

from __future__ import annotations

import bisect
import heapq
import math
from collections import deque
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Iterable, Literal, Mapping, Sequence

import numpy as np

from shared.sample_ring import SampleRing
from shared.errors import ConfigError, ValidationError

__all__ = [
    "FrameMeta",
    "PushOutcome",
    "DisplayEvent",
    "Percentiles",
    "StreamStats",
    "JitterBufferStats",
    "StreamSnapshot",
    "BufferSnapshot",
    "JitterBufferConfig",
    "JitterBuffer",
]

_MS = 1e6


@dataclass(frozen=True, eq=False)
class FrameMeta:
    """What the buffer needs of a frame; ``payload`` (e.g. the decoded VideoFrame) travels along untouched.

    Attributes:
        camera: camera name (one of the configured streams).
        seq: per-camera sequence number.
        t_capture_ns: robot clock of the capture [ns].
        theta_ns: offset estimate carried by the frame, operator clock - robot clock [ns].
        payload: anything (not inspected).
    """

    camera: str
    seq: int
    t_capture_ns: int
    theta_ns: int
    payload: Any = None

    @property
    def t_capture_operator_ns(self) -> int:
        """Capture time converted to the operator's clock [ns]."""
        return self.t_capture_ns + self.theta_ns


class PushOutcome(str, Enum):
    """What :meth:`JitterBuffer.push` did with a frame."""

    QUEUED = "queued"
    DUPLICATE = "duplicate"
    LATE = "late"


@dataclass(frozen=True, eq=False)
class DisplayEvent:
    """One thing to put on screen.

    Attributes:
        camera: the stream.
        kind: "frame" (a new frame) or "freeze" (the missing frame ``missing_seq`` was due: repeat ``frame``).
        frame: the frame to show (for a freeze, the last one shown).
        scheduled_ns: playout time of the new frame, or the expected playout time of the missing one
            [ns, operator clock].
        latency_ns: L in force for the event's frame (None in pass-through, before L is chosen) [ns].
        missing_seq: the sequence number that was missing (freeze only).
    """

    camera: str
    kind: Literal["frame", "freeze"]
    frame: FrameMeta
    scheduled_ns: int
    latency_ns: int | None
    missing_seq: int | None = None


@dataclass(frozen=True)
class Percentiles:
    """Summary of a sample [ms]; NaN when empty."""

    n: int
    mean: float
    p50: float
    p95: float
    p99: float
    max: float

    @staticmethod
    def of(samples_ms: Iterable[float] | np.ndarray) -> "Percentiles":
        a = samples_ms if isinstance(samples_ms, np.ndarray) else np.fromiter(samples_ms, dtype=np.float64)
        a = np.asarray(a, dtype=np.float64).reshape(-1)
        if a.size == 0:
            nan = math.nan
            return Percentiles(0, nan, nan, nan, nan, nan)
        p50, p95, p99 = np.percentile(a, [50, 95, 99])
        return Percentiles(int(a.size), float(a.mean()), float(p50), float(p95), float(p99), float(a.max()))


@dataclass(frozen=True)
class StreamStats:
    """Statistics of one camera stream (WebRTC / GStreamer-like names).

    Attributes:
        camera: the stream.
        received: frames pushed (including duplicates and late ones).
        shown: distinct frames shown.
        late_dropped: frames dropped because they arrived after their playout time (or behind a shown one).
        lost: sequence numbers skipped over and never received.
        duplicates: frames whose sequence number had already been received.
        overflow_dropped: frames evicted because the buffer was full.
        unscheduled_dropped: frames dropped before L was known because a newer frame had been shown.
        freezes: freeze episodes (a frame missing at its playout time).
        freeze_events: repeated-frame display events.
        total_freeze_ms, longest_freeze_ms: time the screen stayed frozen, in total and the longest episode,
            until the next frame was scheduled [ms] (an ongoing freeze counts up to ``now_ns`` of the query).
        late_drop_rate: late_dropped / distinct frames received with a playout time (once L was known).
        display_error_ms: handed-to-viewer time - scheduled playout time, over display events played out at a
            fixed latency (pass-through events before L is known are not counted) [ms].
        glass_to_glass_ms: handed-to-viewer time - capture time (operator clock), new frames played out at a
            fixed latency [ms].
        arrival_margin_ms: scheduled playout - arrival, queued frames [ms] (slack the buffer had).
        occupancy_mean, occupancy_max: frames queued, sampled after each push (mean since start, max).
        occupancy_now: frames queued at the query.
        latency_ms: L in force for the newest frames (NaN before it is chosen) [ms].
    """

    camera: str
    received: int
    shown: int
    late_dropped: int
    lost: int
    duplicates: int
    overflow_dropped: int
    unscheduled_dropped: int
    freezes: int
    freeze_events: int
    total_freeze_ms: float
    longest_freeze_ms: float
    late_drop_rate: float
    display_error_ms: Percentiles
    glass_to_glass_ms: Percentiles
    arrival_margin_ms: Percentiles
    occupancy_mean: float
    occupancy_max: int
    occupancy_now: int
    latency_ms: float


@dataclass(frozen=True)
class JitterBufferStats:
    """Per-camera statistics and their pooled totals (same field meanings as :class:`StreamStats`)."""

    streams: tuple[StreamStats, ...]
    received: int
    shown: int
    late_dropped: int
    lost: int
    duplicates: int
    overflow_dropped: int
    unscheduled_dropped: int
    freezes: int
    freeze_events: int
    longest_freeze_ms: float
    late_drop_rate: float
    display_error_ms: Percentiles
    glass_to_glass_ms: Percentiles
    occupancy_max: int

    def stream(self, camera: str) -> StreamStats:
        for s in self.streams:
            if s.camera == camera:
                return s
        raise ValidationError(f"no stream {camera!r}; streams: {[s.camera for s in self.streams]}")


@dataclass(frozen=True)
class JitterBufferConfig:
    """Jitter buffer settings.

    Attributes:
        cameras: names of the camera streams (each is buffered and scheduled on its own).
        max_frames: bound on queued frames per camera [frames].
        frame_period_ns: nominal capture period [ns] used to place freeze events; None: estimated from the
            stream (median over recent frames), starting from ``default_frame_period_ns``.
        default_frame_period_ns: period assumed before it can be estimated [ns] (30 Hz).
        seen_window: how many sequence numbers behind the last shown one are remembered for duplicate
            detection [frames].
        stats_window: samples kept per percentile statistic, the most recent (at 30 Hz about 9 min); a
            snapshot copies them under the owner's lock, so keep it moderate [samples].
        restart_after_ns: a frame numbered at or below the last one shown but captured this much later than
            it starts the stream over (a restarted robot) [ns]; longer than any reordering of one stream.
    """

    cameras: tuple[str, ...] = ("head",)
    max_frames: int = 256
    frame_period_ns: int | None = None
    default_frame_period_ns: int = 33_333_333
    seen_window: int = 4096
    stats_window: int = 16_384
    restart_after_ns: int = 1_000_000_000

    def __post_init__(self) -> None:
        if not self.cameras or len(set(self.cameras)) != len(self.cameras):
            raise ConfigError(f"cameras={self.cameras!r} must be a non-empty tuple of distinct names")
        if self.max_frames < 1:
            raise ConfigError(f"max_frames={self.max_frames!r} must be >= 1")
        if self.frame_period_ns is not None and self.frame_period_ns <= 0:
            raise ConfigError(f"frame_period_ns={self.frame_period_ns!r} must be > 0 ns (or None to estimate)")
        if self.default_frame_period_ns <= 0:
            raise ConfigError(f"default_frame_period_ns={self.default_frame_period_ns!r} must be > 0 ns")
        if self.seen_window < 1 or self.stats_window < 1:
            raise ConfigError("seen_window and stats_window must be >= 1")
        if self.restart_after_ns <= 0:
            raise ConfigError(f"restart_after_ns={self.restart_after_ns!r} must be > 0 ns")


@dataclass
class _Queued:
    meta: FrameMeta
    due_ns: int
    latency_ns: int | None


@dataclass
class _Stream:
    camera: str
    cfg: JitterBufferConfig
    # latency schedule: effective seqs (sorted) and the L from each (None = pass-through)
    eff_seqs: list[int] = field(default_factory=lambda: [0])
    eff_latency: list[int | None] = field(default_factory=lambda: [None])
    heap: list[int] = field(default_factory=list)
    queued: dict[int, _Queued] = field(default_factory=dict)
    seen: set[int] = field(default_factory=set)
    max_seen_seq: int = -1
    skipped: set[int] = field(default_factory=set)
    last: FrameMeta | None = None
    last_scheduled_ns: int = 0
    freeze_repeats: int = 0  # missing frames after `last` for which a freeze event was emitted
    freeze_start_ns: int | None = None
    periods_ns: deque = field(default_factory=lambda: deque(maxlen=31))
    period_cache_ns: float | None = None  # median of periods_ns, recomputed when it changes
    # counters
    received: int = 0
    shown: int = 0
    late_dropped: int = 0
    duplicates: int = 0
    overflow_dropped: int = 0
    unscheduled_dropped: int = 0
    scheduled_received: int = 0
    freezes: int = 0
    freeze_events: int = 0
    total_freeze_ns: int = 0
    longest_freeze_ns: int = 0
    occupancy_max: int = 0
    occupancy_sum: int = 0
    occupancy_n: int = 0
    stream_restarts: int = 0
    lost_forgotten: int = 0  # lost frames no longer in `skipped` (pruned, or before a stream restart)
    display_error_ms: SampleRing = field(init=False)
    glass_to_glass_ms: SampleRing = field(init=False)
    arrival_margin_ms: SampleRing = field(init=False)

    def __post_init__(self) -> None:
        n = self.cfg.stats_window
        self.display_error_ms = SampleRing(n)
        self.glass_to_glass_ms = SampleRing(n)
        self.arrival_margin_ms = SampleRing(n)

    def latency_for(self, seq: int) -> int | None:
        i = bisect.bisect_right(self.eff_seqs, seq) - 1
        return self.eff_latency[max(i, 0)]

    def period_ns(self) -> float:
        if self.cfg.frame_period_ns is not None:
            return float(self.cfg.frame_period_ns)
        if not self.periods_ns:
            return float(self.cfg.default_frame_period_ns)
        if self.period_cache_ns is None:
            # floor at 1 ms: a degenerate estimate must not make freeze events fire in a burst
            self.period_cache_ns = max(float(np.median(np.asarray(self.periods_ns, dtype=np.float64))), 1e6)
        return self.period_cache_ns

    def head(self) -> _Queued | None:
        return self.queued[self.heap[0]] if self.heap else None

    def expected_due_ns(self, missing_seq: int) -> int | None:
        """Expected playout time of a missing frame, extrapolated from the last one shown (None: unknowable)."""
        if self.last is None:
            return None
        latency = self.latency_for(missing_seq)
        if latency is None:
            return None
        t = self.last.t_capture_operator_ns + (missing_seq - self.last.seq) * self.period_ns() + latency
        return max(int(round(t)), self.last_scheduled_ns)

    def next_freeze(self) -> tuple[int, int] | None:
        """(missing seq, its expected playout time) of the next freeze event, if the next frame is missing."""
        if self.last is None:
            return None
        missing = self.last.seq + 1 + self.freeze_repeats
        head = self.head()
        if head is not None and head.meta.seq <= missing:
            return None
        t = self.expected_due_ns(missing)
        return None if t is None else (missing, t)

    def prune_seen(self) -> None:
        if self.last is None or len(self.seen) <= 2 * self.cfg.seen_window:
            return
        floor = self.last.seq - self.cfg.seen_window
        self.seen = {s for s in self.seen if s >= floor}
        kept = {s for s in self.skipped if s >= floor}
        self.lost_forgotten += len(self.skipped) - len(kept)
        self.skipped = kept

    def restart(self) -> None:
        """Start the sequence over (a restarted sender), keeping the L in force, the counters and statistics."""
        self.stream_restarts += 1
        self.lost_forgotten += len(self.skipped)
        self.overflow_dropped += len(self.queued)
        current = self.eff_latency[-1]
        self.eff_seqs, self.eff_latency = [0], [current]
        self.heap, self.queued = [], {}
        self.seen, self.skipped = set(), set()
        self.max_seen_seq = -1
        self.last = None
        self.freeze_repeats = 0
        self.periods_ns.clear()
        self.period_cache_ns = None

    @property
    def lost(self) -> int:
        return len(self.skipped) + self.lost_forgotten


class JitterBuffer:
    """Fixed-latency reordering buffer for several camera streams (see the module docstring).

    Args:
        cfg: settings (cameras, size bound, frame period).
        latency_ns: initial playout latency L [ns]; None for pass-through until :meth:`set_latency`.
    """

    def __init__(self, cfg: JitterBufferConfig | None = None, latency_ns: int | None = None) -> None:
        self.cfg = cfg or JitterBufferConfig()
        self._streams = {c: _Stream(c, self.cfg) for c in self.cfg.cameras}
        if latency_ns is not None:
            self.set_latency(latency_ns, {c: 0 for c in self.cfg.cameras})

    # ------------------------------------------------------------------ latency
    def _stream(self, camera: str) -> _Stream:
        try:
            return self._streams[camera]
        except KeyError:
            raise ValidationError(
                f"unknown camera stream {camera!r}; configured streams: {list(self._streams)}", reason="camera"
            ) from None

    def latency_ns(self, camera: str | None = None) -> int | None:
        """L in force for the next new frame of ``camera`` (first camera by default) [ns]."""
        s = self._stream(camera or self.cfg.cameras[0])
        return s.eff_latency[-1]

    def next_effective_seq(self, camera: str, lead_frames: int = 0) -> int:
        """The first sequence number not received yet, plus ``lead_frames`` (a frame boundary in the future)."""
        return self._stream(camera).max_seen_seq + 1 + max(0, int(lead_frames))

    def set_latency(self, latency_ns: int, effective_seq: Mapping[str, int] | None = None) -> dict[str, int]:
        """Change L from a frame boundary on.

        Args:
            latency_ns: the new L [ns], >= 0.
            effective_seq: per camera, the first sequence number played out with the new L; by default the
                first one not received yet (frames already received keep their schedule).

        Returns:
            The effective sequence number per camera.
        """
        if latency_ns < 0:
            raise ValidationError(f"playout latency {latency_ns!r} ns must be >= 0", reason="range")
        out: dict[str, int] = {}
        for c, s in self._streams.items():
            eff = int(effective_seq[c]) if effective_seq and c in effective_seq else s.max_seen_seq + 1
            if eff < s.eff_seqs[-1]:
                raise ValidationError(
                    f"camera {c!r}: a latency change cannot take effect at seq {eff}, before the previous change "
                    f"(seq {s.eff_seqs[-1]})",
                    reason="range",
                )
            if eff == s.eff_seqs[-1]:
                s.eff_latency[-1] = int(latency_ns)
            else:
                s.eff_seqs.append(eff)
                s.eff_latency.append(int(latency_ns))
            out[c] = eff
        return out

    # ------------------------------------------------------------------ input
    def push(self, frame: FrameMeta, now_ns: int) -> PushOutcome:
        """Offer an arrived frame at operator time ``now_ns`` [ns]."""
        s = self._stream(frame.camera)
        s.received += 1
        seq = int(frame.seq)
        if (s.last is not None and seq <= s.last.seq
                and frame.t_capture_operator_ns > s.last.t_capture_operator_ns + self.cfg.restart_after_ns):
            s.restart()  # a restarted robot numbering from 0 again (module docstring)
        if seq in s.seen:
            s.duplicates += 1
            return PushOutcome.DUPLICATE
        s.seen.add(seq)
        s.max_seen_seq = max(s.max_seen_seq, seq)
        latency = s.latency_for(seq)
        due = now_ns if latency is None else frame.t_capture_ns + frame.theta_ns + latency
        if latency is not None:
            s.scheduled_received += 1
        if latency is None and s.last is not None and seq <= s.last.seq:
            s.unscheduled_dropped += 1
            s.skipped.discard(seq)
            return PushOutcome.LATE
        if (s.last is not None and seq <= s.last.seq) or now_ns > due:
            s.late_dropped += 1
            s.skipped.discard(seq)  # it did arrive: late, not lost
            return PushOutcome.LATE
        if len(s.queued) >= self.cfg.max_frames:
            oldest = heapq.heappop(s.heap)
            del s.queued[oldest]
            s.overflow_dropped += 1
        heapq.heappush(s.heap, seq)
        s.queued[seq] = _Queued(frame, int(due), latency)
        if latency is not None:
            s.arrival_margin_ms.append((due - now_ns) / _MS)
        s.occupancy_sum += len(s.queued)
        s.occupancy_n += 1
        s.occupancy_max = max(s.occupancy_max, len(s.queued))
        return PushOutcome.QUEUED

    # ------------------------------------------------------------------ output
    def next_due_ns(self) -> int | None:
        """Earliest operator time at which :meth:`pop_due` has something to return (None: nothing queued)."""
        best: int | None = None
        for s in self._streams.values():
            head = s.head()
            if head is not None:
                t = max(head.due_ns, s.last_scheduled_ns) if s.last is not None else head.due_ns
                best = t if best is None else min(best, t)
            fz = s.next_freeze()
            if fz is not None:
                best = fz[1] if best is None else min(best, fz[1])
        return best

    def pop_due(self, now_ns: int) -> list[DisplayEvent]:
        """Every display event due at or before ``now_ns``, ordered by scheduled time."""
        events: list[DisplayEvent] = []
        for s in self._streams.values():
            events.extend(self._pop_stream(s, now_ns))
        events.sort(key=lambda e: e.scheduled_ns)
        return events

    def _pop_stream(self, s: _Stream, now_ns: int) -> list[DisplayEvent]:
        out: list[DisplayEvent] = []
        while True:
            head = s.head()
            fz = s.next_freeze()
            head_t = None
            if head is not None:
                head_t = max(head.due_ns, s.last_scheduled_ns) if s.last is not None else head.due_ns
            if head is not None and head_t is not None and head_t <= now_ns and (fz is None or head_t <= fz[1]):
                heapq.heappop(s.heap)
                del s.queued[head.meta.seq]
                out.append(self._show(s, head, head_t))
            elif fz is not None and fz[1] <= now_ns:
                missing, t = fz
                assert s.last is not None
                if s.freeze_start_ns is None:
                    s.freeze_start_ns = t
                    s.freezes += 1
                s.freeze_repeats += 1
                s.freeze_events += 1
                out.append(DisplayEvent(s.camera, "freeze", s.last, t, s.latency_for(missing), missing))
            else:
                return out

    def _show(self, s: _Stream, q: _Queued, scheduled_ns: int) -> DisplayEvent:
        seq = q.meta.seq
        if s.last is not None:
            for m in range(s.last.seq + 1, seq):
                if m not in s.seen:
                    s.skipped.add(m)
            dseq = seq - s.last.seq
            if q.latency_ns is not None and dseq > 0 and q.meta.t_capture_ns > s.last.t_capture_ns:
                s.periods_ns.append((q.meta.t_capture_ns - s.last.t_capture_ns) / dseq)
                s.period_cache_ns = None
        if s.freeze_start_ns is not None:
            dur = scheduled_ns - s.freeze_start_ns
            s.total_freeze_ns += dur
            s.longest_freeze_ns = max(s.longest_freeze_ns, dur)
            s.freeze_start_ns = None
        s.last = q.meta
        s.last_scheduled_ns = scheduled_ns
        s.freeze_repeats = 0
        s.shown += 1
        s.prune_seen()
        return DisplayEvent(s.camera, "frame", q.meta, scheduled_ns, q.latency_ns)

    def record_display(self, event: DisplayEvent, t_display_ns: int) -> None:
        """Report that ``event`` was handed to the viewer and recorder at operator time ``t_display_ns``."""
        s = self._stream(event.camera)
        if event.latency_ns is None:  # pass-through (before L): there is no playout schedule to measure against
            return
        s.display_error_ms.append((t_display_ns - event.scheduled_ns) / _MS)
        if event.kind == "frame":
            s.glass_to_glass_ms.append((t_display_ns - event.frame.t_capture_operator_ns) / _MS)

    # ------------------------------------------------------------------ statistics
    def occupancy(self, camera: str) -> int:
        """Frames queued for ``camera`` now."""
        return len(self._stream(camera).queued)

    def counters(self, camera: str) -> dict[str, int]:
        """The event counters of one stream (cheap: for an overlay drawn many times a second)."""
        s = self._stream(camera)
        return {
            "received": s.received, "shown": s.shown, "late_dropped": s.late_dropped, "lost": s.lost,
            "duplicates": s.duplicates, "overflow_dropped": s.overflow_dropped,
            "unscheduled_dropped": s.unscheduled_dropped, "scheduled_received": s.scheduled_received,
            "freezes": s.freezes, "freeze_events": s.freeze_events, "stream_restarts": s.stream_restarts,
        }  # fmt: skip

    def snapshot(self, now_ns: int | None = None) -> "BufferSnapshot":
        """Counters and copies of the samples (a few memcpy: cheap enough under a lock shared with the display
        thread); :meth:`BufferSnapshot.stats` then computes the percentiles outside it."""
        out = []
        for c in self.cfg.cameras:
            s = self._streams[c]
            longest, total = s.longest_freeze_ns, s.total_freeze_ns
            if s.freeze_start_ns is not None and now_ns is not None and now_ns > s.freeze_start_ns:
                longest = max(longest, now_ns - s.freeze_start_ns)
                total += now_ns - s.freeze_start_ns
            lat = s.eff_latency[-1]
            out.append(
                StreamSnapshot(
                    camera=c,
                    counters=self.counters(c),
                    total_freeze_ms=total / _MS,
                    longest_freeze_ms=longest / _MS,
                    display_error_ms=s.display_error_ms.values(),
                    glass_to_glass_ms=s.glass_to_glass_ms.values(),
                    arrival_margin_ms=s.arrival_margin_ms.values(),
                    occupancy_mean=s.occupancy_sum / s.occupancy_n if s.occupancy_n else math.nan,
                    occupancy_max=s.occupancy_max,
                    occupancy_now=len(s.queued),
                    latency_ms=math.nan if lat is None else lat / _MS,
                )
            )
        return BufferSnapshot(tuple(out))

    def stream_stats(self, camera: str, now_ns: int | None = None) -> StreamStats:
        """Statistics of one stream (an ongoing freeze counts up to ``now_ns``)."""
        self._stream(camera)
        return self.snapshot(now_ns).stream(camera).stats()

    def stats(self, now_ns: int | None = None) -> JitterBufferStats:
        """Statistics of every stream and pooled totals (an ongoing freeze counts up to ``now_ns``)."""
        return self.snapshot(now_ns).stats()

    @property
    def cameras(self) -> Sequence[str]:
        return self.cfg.cameras


@dataclass(frozen=True, eq=False)
class StreamSnapshot:
    """Raw statistics of one stream at one instant (see :class:`StreamStats` for the meanings)."""

    camera: str
    counters: Mapping[str, int]
    total_freeze_ms: float
    longest_freeze_ms: float
    display_error_ms: np.ndarray
    glass_to_glass_ms: np.ndarray
    arrival_margin_ms: np.ndarray
    occupancy_mean: float
    occupancy_max: int
    occupancy_now: int
    latency_ms: float

    def stats(self) -> StreamStats:
        k = self.counters
        sched = k["scheduled_received"]
        return StreamStats(
            camera=self.camera,
            received=k["received"],
            shown=k["shown"],
            late_dropped=k["late_dropped"],
            lost=k["lost"],
            duplicates=k["duplicates"],
            overflow_dropped=k["overflow_dropped"],
            unscheduled_dropped=k["unscheduled_dropped"],
            freezes=k["freezes"],
            freeze_events=k["freeze_events"],
            total_freeze_ms=self.total_freeze_ms,
            longest_freeze_ms=self.longest_freeze_ms,
            late_drop_rate=k["late_dropped"] / sched if sched else 0.0,
            display_error_ms=Percentiles.of(self.display_error_ms),
            glass_to_glass_ms=Percentiles.of(self.glass_to_glass_ms),
            arrival_margin_ms=Percentiles.of(self.arrival_margin_ms),
            occupancy_mean=self.occupancy_mean,
            occupancy_max=self.occupancy_max,
            occupancy_now=self.occupancy_now,
            latency_ms=self.latency_ms,
        )


@dataclass(frozen=True, eq=False)
class BufferSnapshot:
    """Raw statistics of every stream at one instant."""

    streams: tuple[StreamSnapshot, ...]

    def stream(self, camera: str) -> StreamSnapshot:
        for s in self.streams:
            if s.camera == camera:
                return s
        raise ValidationError(f"no stream {camera!r}; streams: {[s.camera for s in self.streams]}")

    def stats(self) -> JitterBufferStats:
        streams = tuple(s.stats() for s in self.streams)
        late = sum(x.late_dropped for x in streams)
        scheduled = sum(s.counters["scheduled_received"] for s in self.streams)
        return JitterBufferStats(
            streams=streams,
            received=sum(x.received for x in streams),
            shown=sum(x.shown for x in streams),
            late_dropped=late,
            lost=sum(x.lost for x in streams),
            duplicates=sum(x.duplicates for x in streams),
            overflow_dropped=sum(x.overflow_dropped for x in streams),
            unscheduled_dropped=sum(x.unscheduled_dropped for x in streams),
            freezes=sum(x.freezes for x in streams),
            freeze_events=sum(x.freeze_events for x in streams),
            longest_freeze_ms=max(x.longest_freeze_ms for x in streams),
            late_drop_rate=late / scheduled if scheduled else 0.0,
            display_error_ms=Percentiles.of(np.concatenate([s.display_error_ms for s in self.streams])),
            glass_to_glass_ms=Percentiles.of(np.concatenate([s.glass_to_glass_ms for s in self.streams])),
            occupancy_max=max(s.occupancy_max for s in self.streams),
        )
