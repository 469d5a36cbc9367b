"""Where a motion starts and ends in the operator's continuous stream (rest, motion, rest, another motion).

The robot only sees the received (delayed, reordered) commands. The rule, applied to the samples in operator-time
order (a sample older than the last one processed is skipped here; it still goes to the predictor):

- **hand speed** s(t) = max over the two hands of |p(t) - p(t')| / (t - t'), with t' the newest sample at least
  ``speed_window_s`` before t (a finite difference over a window, robust to per-sample noise) [m/s];
- **onset**: s > ``onset_speed_m_s`` on every sample for at least ``onset_min_duration_s``. The onset is
  **back-dated** to the last sample before the crossing with s <= ``rest_speed_m_s``, minus half the speed
  window (the finite difference describes the middle of its window), at most ``max_backdate_s`` before the
  crossing: the motion's time origin is where the hand left rest, not where it became fast;
- **end**: after an onset, s < ``end_speed_m_s`` on every sample for at least ``end_min_duration_s``; the end is
  dated at the first of those samples. ``end_speed_m_s < onset_speed_m_s`` gives hysteresis, and the minimum
  durations keep a brief pause (a grasp) or a noise spike from splitting or starting a motion.

Defaults: an operator at rest has tremor and sensor noise; on the generated operator motions
(:mod:`operator_station.inputs`) the windowed rest speed stays below 0.021 m/s with a 0.3 s window while the
slowest motions peak above 0.12 m/s, and holds inside a task (grasping, waiting) last up to about 2 s: hence a
0.3 s window, onset above 0.04 m/s, end below 0.03 m/s for 2 s. A stream must rest longer than
``end_min_duration_s`` between two motions for them to be told apart.

Pure: times are the commands' operator timestamps, nothing reads a clock.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np

from shared.channels import CHANNEL_NAMES, LEFT_HAND, RIGHT_HAND
from shared.errors import ConfigError

__all__ = ["SegmentationConfig", "SegmentEvent", "MotionSegmenter", "find_motion"]


@dataclass(frozen=True)
class SegmentationConfig:
    """Thresholds of the onset/end rule (module docstring).

    Attributes:
        speed_window_s: finite-difference window of the hand speed [s].
        onset_speed_m_s: speed above which a motion may start [m/s].
        onset_min_duration_s: how long the speed must stay above it [s].
        rest_speed_m_s: speed at or below which the hand counts as at rest, for back-dating the onset [m/s].
        max_backdate_s: the onset is back-dated at most this far before the crossing [s].
        end_speed_m_s: speed below which a motion may end [m/s] (< onset_speed_m_s: hysteresis).
        end_min_duration_s: how long the speed must stay below it [s].
        hands: the channel names of the hands, one (x, y, z) triple per hand.
    """

    speed_window_s: float = 0.3
    onset_speed_m_s: float = 0.04
    onset_min_duration_s: float = 0.1
    rest_speed_m_s: float = 0.025
    max_backdate_s: float = 1.0
    end_speed_m_s: float = 0.03
    end_min_duration_s: float = 2.0
    hands: tuple[tuple[str, str, str], ...] = (LEFT_HAND, RIGHT_HAND)

    def __post_init__(self) -> None:
        for name in ("speed_window_s", "onset_speed_m_s", "end_speed_m_s", "rest_speed_m_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("onset_min_duration_s", "end_min_duration_s", "max_backdate_s"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.end_speed_m_s < self.onset_speed_m_s:
            raise ConfigError(
                f"end_speed_m_s ({self.end_speed_m_s!r}) must be < onset_speed_m_s ({self.onset_speed_m_s!r}) "
                "(hysteresis)"
            )
        if not self.rest_speed_m_s <= self.onset_speed_m_s:
            raise ConfigError("rest_speed_m_s must be <= onset_speed_m_s")
        for triple in self.hands:
            for n in triple:
                if n not in CHANNEL_NAMES:
                    raise ConfigError(f"unknown hand channel {n!r}; valid channels: {', '.join(CHANNEL_NAMES)}")


@dataclass(frozen=True)
class SegmentEvent:
    """A detected onset or end.

    Attributes:
        kind: ``"onset"`` or ``"end"``.
        t_event_ns: when the motion started (back-dated) or ended, operator clock [ns].
        t_detected_ns: timestamp of the sample that made the rule fire, operator clock [ns].
    """

    kind: Literal["onset", "end"]
    t_event_ns: int
    t_detected_ns: int


class MotionSegmenter:
    """Online onset/end detection on the received command stream (rule in the module docstring).

    Args:
        config: thresholds.
        channels: the channel order of the values passed to :meth:`update` (default: the command channels).
    """

    def __init__(self, config: SegmentationConfig = SegmentationConfig(), channels: Sequence[str] = CHANNEL_NAMES):
        self.config = config
        self._channels = tuple(channels)
        ch = list(channels)
        self._hand_idx = [np.array([ch.index(n) for n in triple]) for triple in config.hands]
        keep_s = config.speed_window_s + config.max_backdate_s + config.onset_min_duration_s + 0.5
        self._keep_ns = int(keep_s * 1e9)
        self._samples: deque[tuple[int, np.ndarray]] = deque()  # (t_ns, hand positions (H, 3))
        self._speeds: deque[tuple[int, float]] = deque()  # (t_ns, speed)
        self._in_motion = False
        self._above_since_ns: int | None = None
        self._below_since_ns: int | None = None
        self._last_t_ns: int | None = None
        self.onset_ns: int | None = None

    @property
    def in_motion(self) -> bool:
        """True between a detected onset and its end."""
        return self._in_motion

    @property
    def last_speed_m_s(self) -> float:
        """The hand speed of the newest processed sample [m/s] (0 before two samples)."""
        return self._speeds[-1][1] if self._speeds else 0.0

    def update(self, t_ns: int, values: np.ndarray) -> list[SegmentEvent]:
        """Process one sample (operator time ``t_ns`` [ns], ``values`` in the configured channel order).

        Returns:
            the events this sample triggered (empty, one onset, or one end). A sample not newer than the last
            one processed is ignored.
        """
        t = int(t_ns)
        if self._last_t_ns is not None and t <= self._last_t_ns:
            return []
        self._last_t_ns = t
        v = np.asarray(values, dtype=np.float64)
        pos = np.stack([v[i] for i in self._hand_idx])
        self._samples.append((t, pos))
        while self._samples and self._samples[0][0] < t - self._keep_ns:
            self._samples.popleft()
        speed = self._speed(t, pos)
        self._speeds.append((t, speed))
        while self._speeds and self._speeds[0][0] < t - self._keep_ns:
            self._speeds.popleft()
        c = self.config
        events: list[SegmentEvent] = []
        if not self._in_motion:
            if speed > c.onset_speed_m_s:
                if self._above_since_ns is None:
                    self._above_since_ns = t
                if t - self._above_since_ns >= int(c.onset_min_duration_s * 1e9):
                    onset = self._backdate(self._above_since_ns)
                    self._in_motion = True
                    self._below_since_ns = None
                    self.onset_ns = onset
                    events.append(SegmentEvent("onset", onset, t))
            else:
                self._above_since_ns = None
        else:
            if speed < c.end_speed_m_s:
                if self._below_since_ns is None:
                    self._below_since_ns = t
                if t - self._below_since_ns >= int(c.end_min_duration_s * 1e9):
                    self._in_motion = False
                    self._above_since_ns = None
                    events.append(SegmentEvent("end", self._below_since_ns, t))
                    self.onset_ns = None
            else:
                self._below_since_ns = None
        return events

    def _speed(self, t: int, pos: np.ndarray) -> float:
        w = int(self.config.speed_window_s * 1e9)
        ref = None
        for ts, p in reversed(self._samples):
            if ts <= t - w:
                ref = (ts, p)
                break
        if ref is None:
            if len(self._samples) < 2:
                return 0.0
            ref = self._samples[0]
        dt = (t - ref[0]) * 1e-9
        if dt <= 0:
            return 0.0
        return float(np.max(np.linalg.norm(pos - ref[1], axis=1)) / dt)

    def _backdate(self, t_cross_ns: int) -> int:
        c = self.config
        lo = t_cross_ns - int(c.max_backdate_s * 1e9)
        onset = None
        for ts, s in reversed(self._speeds):
            if ts >= t_cross_ns:
                continue
            if ts < lo:
                break
            if s <= c.rest_speed_m_s:
                onset = ts
                break
        if onset is None:
            # never at rest within the window: the earliest sample inside it
            earlier = [ts for ts, _ in self._speeds if lo <= ts < t_cross_ns]
            return earlier[0] if earlier else t_cross_ns
        return max(lo, onset - int(c.speed_window_s * 0.5e9))

    def reset(self) -> None:
        """Forget everything (a new session)."""
        self.__init__(self.config, self._channels)  # type: ignore[misc]


def find_motion(
    t_s: np.ndarray, values: np.ndarray, config: SegmentationConfig = SegmentationConfig(),
    channels: Sequence[str] = CHANNEL_NAMES,
) -> tuple[float, float] | None:
    """Where the rule of this module puts the motion of a recorded trajectory: (onset, end) [s], with the end
    at the last detected end; when the recording stops before an end is confirmed, at the first sample of the
    final stretch below ``end_speed_m_s`` (the last sample if there is none); None without an onset.

    Training demonstrations are cut with this, so the ProMPs' time origin is the same instant the robot
    finds online on the received stream.

    Args:
        t_s: sample times, shape (n,) [s], increasing.
        values: shape (n, C) in the order of ``channels``.
    """
    seg = MotionSegmenter(config, channels)
    onset: float | None = None
    end: float | None = None
    t_below: float | None = None
    for t, v in zip(np.asarray(t_s, dtype=np.float64), np.asarray(values, dtype=np.float64)):
        for ev in seg.update(int(round(t * 1e9)), v):
            if ev.kind == "onset" and onset is None:
                onset = ev.t_event_ns * 1e-9
            elif ev.kind == "end":
                end = ev.t_event_ns * 1e-9
        if seg.in_motion:
            if seg.last_speed_m_s < config.end_speed_m_s:
                t_below = float(t) if t_below is None else t_below
            else:
                t_below = None
    if onset is None:
        return None
    if seg.in_motion:
        end = t_below if t_below is not None else float(t_s[-1])
    if end is None or end <= onset:
        end = float(t_s[-1])
    return onset, end
