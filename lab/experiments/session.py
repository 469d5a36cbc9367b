"""An operator session for the experiments: the test motions one after another, with rest in between.

The operator's stream is continuous: rest, motion, rest, another motion. Each recorded motion already starts
and ends at rest; between two of them the hands move back from where one ended to where the next starts along
a slow minimum-jerk path (``bridge_s``), then hold still, for ``rest_s`` in all. The still part must outlast
the robot's end-of-motion rule (:class:`~robot_station.motion_segmentation.SegmentationConfig`,
``end_min_duration_s``, 2 s) for the motions to be told apart: the bridge itself can be fast enough to count
as motion (a few centimetres in 2 s).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from shared.errors import ConfigError
from shared.trajectory import Trajectory

__all__ = ["SessionSegment", "Session", "build_session"]


@dataclass(frozen=True)
class SessionSegment:
    """Where one recorded motion sits in the session.

    Attributes:
        name: the trajectory's name.
        task: its task label.
        t_start_s: session time of the trajectory's first sample [s].
        t_motion_start_s: session time where the operator's motion starts (the recording's
            ``meta["motion_start_s"]``, or its first sample) [s].
        t_motion_end_s: session time where it ends (``meta["motion_end_s"]``, or its last sample) [s].
        t_end_s: session time of the trajectory's last sample [s].
    """

    name: str
    task: str | None
    t_start_s: float
    t_motion_start_s: float
    t_motion_end_s: float
    t_end_s: float


@dataclass(frozen=True)
class Session:
    """The operator's commands over the whole session.

    Attributes:
        t_s: sample times from 0, shape (n,) [s], uniform at ``1 / rate_hz``.
        values: commands, shape (n, C).
        channels: channel names.
        segments: one per recorded motion, in order.
    """

    t_s: np.ndarray
    values: np.ndarray
    channels: tuple[str, ...]
    segments: tuple[SessionSegment, ...]

    def at(self, t_s: np.ndarray) -> np.ndarray:
        """Linear interpolation at session times ``t_s`` (clamped), shape (..., C)."""
        tq = np.asarray(t_s, dtype=np.float64)
        return np.stack([np.interp(tq, self.t_s, self.values[:, j]) for j in range(self.values.shape[1])], axis=-1)


def _min_jerk(tau: np.ndarray) -> np.ndarray:
    t = np.clip(tau, 0.0, 1.0)
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))


def build_session(
    motions: Sequence[Trajectory], *, rest_s: float = 4.5, bridge_s: float = 2.0, lead_in_s: float = 1.0,
    rate_hz: float = 100.0,
) -> Session:
    """Concatenate recorded motions into one continuous stream.

    Args:
        motions: recorded motions, same channels, each starting and ending at rest.
        rest_s: time between the end of one recording and the start of the next [s].
        bridge_s: part of the rest spent moving slowly from one recording's end to the next one's start [s].
        lead_in_s: rest before the first recording [s].
        rate_hz: sampling rate of the stream [Hz].
    """
    if not motions:
        raise ConfigError("build_session needs at least one motion")
    if not 0 < bridge_s <= rest_s:
        raise ConfigError(f"bridge_s must be in (0, rest_s], got {bridge_s!r} with rest_s = {rest_s!r}")
    dt = 1.0 / rate_hz
    ch = motions[0].channels
    parts: list[np.ndarray] = []
    segs: list[SessionSegment] = []
    n0 = int(round(lead_in_s * rate_hz))
    first = motions[0].values[0]
    parts.append(np.tile(first, (n0, 1)))
    n = n0
    prev_end: np.ndarray | None = None
    for m in motions:
        if m.channels != ch:
            raise ConfigError(f"motion {m.name!r} has other channels than {motions[0].name!r}")
        if prev_end is not None:
            nr = int(round(rest_s * rate_hz))
            nb = int(round(bridge_s * rate_hz))
            tau = np.arange(1, nr + 1) / nb
            s = _min_jerk(tau)[:, None]
            parts.append(prev_end + s * (m.values[0] - prev_end))
            n += nr
        grid = m.t_s[0] + np.arange(int(np.floor(m.duration_s * rate_hz + 1e-9)) + 1) * dt
        vals = m.at(grid)
        t0 = n * dt
        ms = float(m.meta.get("motion_start_s", 0.0)) if m.meta else 0.0
        me = float(m.meta.get("motion_end_s", m.duration_s)) if m.meta else m.duration_s
        segs.append(
            SessionSegment(m.name, m.task, t0, t0 + ms - m.t_s[0], t0 + me - m.t_s[0], t0 + (grid.shape[0] - 1) * dt)
        )
        parts.append(vals)
        n += grid.shape[0]
        prev_end = vals[-1]
    tail = int(round(rest_s * rate_hz))
    parts.append(np.tile(parts[-1][-1], (tail, 1)))  # the last motion's last sample
    values = np.vstack(parts)
    t = np.arange(values.shape[0]) * dt
    return Session(t_s=t, values=values, channels=tuple(ch), segments=tuple(segs))
