"""Cut demonstrations out of the operator's command stream with the robot's onset/end rule.

The paper's users first teleoperate without delay; "the retargeted motions are the demonstrations that train
the ProMPs". :class:`DemonstrationCutter` takes the commands as they are sent (operator-clock stamp, 20 values)
and applies :class:`shared.motion_segmentation.MotionSegmenter`, the rule the robot applies online: a
demonstration runs from the (back-dated) onset to the end (the hands still for ``end_min_duration_s``). Each
one is kept with ``pre_s`` of rest before its onset and ``post_s`` after its end, resampled to the dataset's
100 Hz (the newest command at or before each sample time), its boundaries in ``meta["motion_start_s"]`` and
``meta["motion_end_s"]`` (what ``teleop train`` cuts at).

A demonstration starts from rest: the pose of the first command (the person stands at rest when the recording
starts). A motion whose onset finds a hand further than ``rest_tolerance_m`` from there is not recorded (it is
the person going back to rest after a task that ends elsewhere, e.g. holding a box), nor one shorter than
``min_motion_s``; both are counted.

Pure: stamps in, trajectories out; no clock.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from shared.channels import CHANNEL_NAMES
from shared.dataset import RATE_HZ
from shared.errors import ConfigError
from shared.motion_segmentation import MotionSegmenter, SegmentationConfig

__all__ = ["CutterConfig", "Demonstration", "DemonstrationCutter", "resample_hold"]


@dataclass(frozen=True)
class CutterConfig:
    """Settings of the cutter.

    Attributes:
        segmentation: the onset/end rule (the robot's defaults).
        pre_s: rest kept before the onset [s].
        post_s: rest kept after the end [s] (at most ``segmentation.end_min_duration_s``: the end is known
            that long after it).
        min_motion_s: a motion shorter than this (onset to end) is dropped as a twitch [s].
        rest_tolerance_m: a motion starting with a hand further than this from its position in the first command
            is dropped (a return to rest) [m]; None: keep every motion.
    """

    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    pre_s: float = 1.0
    post_s: float = 1.0
    min_motion_s: float = 0.5
    rest_tolerance_m: float | None = 0.08

    def __post_init__(self) -> None:
        if not 0.0 <= self.pre_s <= 10.0:
            raise ConfigError(f"CutterConfig.pre_s = {self.pre_s!r} must be in [0, 10] s")
        if not 0.0 <= self.post_s <= self.segmentation.end_min_duration_s:
            raise ConfigError(f"CutterConfig.post_s = {self.post_s!r} must be in [0, end_min_duration_s = "
                              f"{self.segmentation.end_min_duration_s}] s")  # fmt: skip
        if self.rest_tolerance_m is not None and not self.rest_tolerance_m > 0:
            raise ConfigError(f"CutterConfig.rest_tolerance_m = {self.rest_tolerance_m!r} must be > 0 m (or None)")
        if not self.min_motion_s >= 0:
            raise ConfigError(f"CutterConfig.min_motion_s = {self.min_motion_s!r} must be >= 0 s")


@dataclass(frozen=True)
class Demonstration:
    """One cut demonstration.

    Attributes:
        t_s: sample times from 0, uniform at 100 Hz, shape (n,) [s].
        values: shape (n, C): the columns fed to :meth:`DemonstrationCutter.update` (the 20 command channels in
            CHANNEL_NAMES order first; m, rad).
        motion_start_s, motion_end_s: the onset and the end in ``t_s`` [s].
        t_onset_operator_ns: the onset on the operator clock [ns].
    """

    t_s: np.ndarray
    values: np.ndarray
    motion_start_s: float
    motion_end_s: float
    t_onset_operator_ns: int


def resample_hold(t_ns: np.ndarray, values: np.ndarray, t0_ns: int, t1_ns: int, rate_hz: float = RATE_HZ
                  ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Samples at t0 + k / rate_hz up to t1 [ns]: the newest input at or before each (the first one before it).

    Returns:
        (t_s from 0 (n,) [s], values (n, C)).
    """
    step = 1e9 / rate_hz
    grid = t0_ns + np.round(np.arange(int(np.floor((t1_ns - t0_ns) / step)) + 1) * step).astype(np.int64)
    i = np.clip(np.searchsorted(t_ns, grid, side="right") - 1, 0, len(t_ns) - 1)
    return (grid - t0_ns) * 1e-9, np.asarray(values)[i]


class DemonstrationCutter:
    """Online: feed every command, collect each demonstration once its end is known."""

    def __init__(self, config: CutterConfig = CutterConfig()) -> None:
        self.config = config
        self._seg = MotionSegmenter(config.segmentation, CHANNEL_NAMES)
        s = config.segmentation
        self._keep_ns = int((config.pre_s + s.max_backdate_s + s.speed_window_s + s.onset_min_duration_s + 1.0) * 1e9)
        self._buf: deque[tuple[int, np.ndarray]] = deque()
        self._onset_ns: int | None = None
        self._hand_idx = np.array([CHANNEL_NAMES.index(n) for tr in config.segmentation.hands for n in tr]).reshape(-1, 3)
        self._rest_hands: np.ndarray | None = None  # hand positions of the first command, (H, 3) [m]
        #: motions not recorded: too short, or not starting from rest
        self.dropped_short = 0
        self.dropped_away_from_rest = 0

    @property
    def in_motion(self) -> bool:
        """True between an onset and its end."""
        return self._onset_ns is not None

    def update(self, t_ns: int, values: np.ndarray) -> list[Demonstration]:
        """One command (operator time ``t_ns`` [ns], shape (C,): the 20 command channels first, then any columns
        to keep alongside, e.g. the human sample); returns the demonstrations it completed."""
        t = int(t_ns)
        if self._buf and t <= self._buf[-1][0]:
            return []
        self._buf.append((t, np.array(values, dtype=np.float64)))
        if self._rest_hands is None:
            self._rest_hands = self._buf[-1][1][self._hand_idx]
        out: list[Demonstration] = []
        for ev in self._seg.update(t, values):
            if ev.kind == "onset":
                self._onset_ns = ev.t_event_ns
            elif self._onset_ns is not None:
                d = self._cut(self._onset_ns, ev.t_event_ns, t)
                self._onset_ns = None
                if d is not None:
                    out.append(d)
        if self._onset_ns is None:
            while self._buf and self._buf[0][0] < t - self._keep_ns:
                self._buf.popleft()
        return out

    def _cut(self, onset_ns: int, end_ns: int, now_ns: int) -> Demonstration | None:
        c = self.config
        if (end_ns - onset_ns) * 1e-9 < c.min_motion_s:
            self.dropped_short += 1
            return None
        t0 = max(onset_ns - int(c.pre_s * 1e9), self._buf[0][0])
        t1 = min(end_ns + int(c.post_s * 1e9), now_ns)
        ts = np.array([b[0] for b in self._buf])
        vs = np.stack([b[1] for b in self._buf])
        at_onset = vs[max(int(np.searchsorted(ts, onset_ns, side="right")) - 1, 0)][self._hand_idx]
        assert self._rest_hands is not None
        away_m = float(np.max(np.linalg.norm(at_onset - self._rest_hands, axis=1)))
        if c.rest_tolerance_m is not None and away_m > c.rest_tolerance_m:
            self.dropped_away_from_rest += 1
            return None
        t_s, v = resample_hold(ts, vs, t0, t1)
        t_s.setflags(write=False)
        v.setflags(write=False)
        return Demonstration(t_s, v, (onset_ns - t0) * 1e-9, (end_ns - t0) * 1e-9, onset_ns)
