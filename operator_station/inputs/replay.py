"""Replay of recorded or generated motions as if the person were performing them.

* :class:`ReplaySource` plays a :class:`shared.trajectory.Trajectory` (robot space, the 20 command channels)
  against the operator's clock: at time t it returns the newest sample recorded at or before t - t0, as a
  100 Hz motion-capture device would (the last one for one sample period, then ``None``).
* :func:`build_session` concatenates several motions into one continuous operator stream: rest, motion, rest,
  another motion, ... and returns the ground-truth motion boundaries with it.
* The real-time pacing is the operator station's loop (:mod:`operator_station.station`, with :mod:`shared.pacer`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from operator_station.inputs.base import InputSource, register_source
from shared.min_jerk import min_jerk_profile
from shared.channels import CHANNEL_NAMES
from shared.errors import ConfigError
from shared.trajectory import Trajectory

__all__ = ["Segment", "Session", "build_session", "ReplaySource"]


@dataclass(frozen=True)
class Segment:
    """Where one motion lies in a session stream.

    Attributes:
        name: the motion's trajectory name.
        task: its task label.
        t_start_s: session time of its first sample [s].
        t_end_s: session time of its last sample [s].
        motion_start_s: session time the person starts moving (the trajectory's ``meta["motion_start_s"]``
            when known, else ``t_start_s``) [s].
        motion_end_s: session time the person stops moving (``meta["motion_end_s"]``, else ``t_end_s``) [s].
    """

    name: str
    task: str | None
    t_start_s: float
    t_end_s: float
    motion_start_s: float = float("nan")
    motion_end_s: float = float("nan")


@dataclass(frozen=True)
class Session:
    """A continuous operator stream and the ground truth of which motion is where.

    Attributes:
        trajectory: the stream, channels :data:`shared.channels.CHANNEL_NAMES`, uniform rate, t_s from 0.
        segments: one per motion, in time order.
        meta: how it was built (rest durations, rate).
    """

    trajectory: Trajectory
    segments: tuple[Segment, ...]
    meta: dict[str, Any] = field(default_factory=dict)

    def segment_at(self, t_s: float) -> Segment | None:
        """The motion being performed at session time ``t_s`` [s], or ``None`` during a rest."""
        for s in self.segments:
            if s.t_start_s <= t_s <= s.t_end_s:
                return s
        return None


def build_session(
    motions: Sequence[Trajectory],
    *,
    rest_s: float | Sequence[float] = 2.0,
    lead_in_s: float = 1.0,
    rate_hz: float = 100.0,
) -> Session:
    """Concatenate motions with rests in between.

    During a rest the person holds the last pose, then moves to the next motion's first pose with a
    minimum-jerk transition over the second half of the rest (people settle, then get ready).

    Args:
        motions: robot-space trajectories (CHANNEL_NAMES), each sampled at ``rate_hz`` from 0.
        rest_s: rest between consecutive motions [s], one value or one per gap (len(motions) - 1).
        lead_in_s: rest holding the first pose before the first motion [s].
        rate_hz: sample rate of the motions and of the stream [Hz].

    Returns:
        The session stream and its segments.
    """
    if not motions:
        raise ConfigError("build_session needs at least one motion")
    gaps = [float(rest_s)] * (len(motions) - 1) if isinstance(rest_s, (int, float, np.number)) else [float(x) for x in rest_s]
    if len(gaps) != len(motions) - 1 or any(g < 0 for g in gaps) or lead_in_s < 0:
        raise ConfigError(f"rest_s must be >= 0 s, one value or {len(motions) - 1} values; lead_in_s >= 0 s")
    dt = 1.0 / rate_hz
    parts: list[np.ndarray] = []
    segments: list[Segment] = []
    for m in motions:
        if m.channels != CHANNEL_NAMES:
            raise ConfigError(f"motion {m.name!r}: a session needs robot-space trajectories on CHANNEL_NAMES")
        if m.n_samples > 1 and abs(float(np.median(np.diff(m.t_s))) - dt) > 1e-6:
            raise ConfigError(f"motion {m.name!r} is not sampled at {rate_hz} Hz")
    n_lead = int(round(lead_in_s * rate_hz))
    parts.append(np.tile(motions[0].values[0], (n_lead, 1)))
    k = n_lead
    for i, m in enumerate(motions):
        t_a, t_b = k * dt, (k + m.n_samples - 1) * dt
        ms = float(m.meta.get("motion_start_s", 0.0))
        me = float(m.meta.get("motion_end_s", m.duration_s))
        segments.append(Segment(m.name, m.task, t_a, t_b, t_a + ms, t_a + me))
        parts.append(np.asarray(m.values))
        k += m.n_samples
        if i + 1 < len(motions):
            n_gap = int(round(gaps[i] * rate_hz))
            a, b = m.values[-1], motions[i + 1].values[0]
            half = n_gap // 2
            s = min_jerk_profile((np.arange(n_gap) - half + 1) / max(n_gap - half, 1))[:, None]
            parts.append(a[None, :] + s * (b - a)[None, :])
            k += n_gap
    values = np.concatenate(parts, axis=0)
    t = np.arange(values.shape[0]) * dt
    traj = Trajectory(t, values, CHANNEL_NAMES, task=None, name="session", meta={"kind": "session"})
    return Session(traj, tuple(segments), {"rest_s": gaps, "lead_in_s": lead_in_s, "rate_hz": rate_hz})


@register_source("replay")
class ReplaySource(InputSource):
    """Plays a trajectory or a session in real time on the operator's clock.

    Args:
        motion: a robot-space Trajectory (CHANNEL_NAMES) or a :class:`Session`.
        loop: start again from the beginning after the end (never finishes).
    """

    def __init__(self, motion: Trajectory | Session, *, loop: bool = False) -> None:
        traj = motion.trajectory if isinstance(motion, Session) else motion
        if traj.channels != CHANNEL_NAMES:
            raise ConfigError(
                f"ReplaySource plays robot-space commands on shared.channels.CHANNEL_NAMES; {traj.name!r} has "
                f"{len(traj.channels)} other channels (retarget it first)"
            )
        self.trajectory = traj
        self.session = motion if isinstance(motion, Session) else None
        self.loop = loop
        self._t_rel = np.asarray(traj.t_s) - float(traj.t_s[0])
        #: sample times from the first one in integer nanoseconds, so that lookups are exact
        self._t_rel_ns = np.round(self._t_rel * 1e9).astype(np.int64)
        self._t0_ns: int | None = None
        self._done = False
        self._rows = [np.asarray(r) for r in traj.values]  # read-only views of the trajectory's rows

    def start(self, t0_ns: int) -> None:
        self._t0_ns = int(t0_ns)
        self._done = False

    @property
    def t0_ns(self) -> int | None:
        """Operator time of the first sample [ns], once started."""
        return self._t0_ns

    def index_at(self, t_ns: int) -> int | None:
        """Index of the sample played at ``t_ns`` (the newest one at or before it), or None."""
        if self._t0_ns is None:
            return None
        dt_ns = int(t_ns) - self._t0_ns
        if dt_ns < 0:
            return None
        span_ns = int(self._t_rel_ns[-1])
        # the last sample is held for one sample period, as a device would until its next sample
        step_ns = int(np.median(np.diff(self._t_rel_ns))) if self._t_rel_ns.size > 1 else 10_000_000
        if self.loop:
            dt_ns %= span_ns + step_ns
        elif dt_ns >= span_ns + step_ns:
            return None
        return int(np.searchsorted(self._t_rel_ns, dt_ns, side="right") - 1)

    def sample(self, t_ns: int) -> np.ndarray | None:
        """The command played at ``t_ns``; the first call starts the source if :meth:`start` was not called."""
        if self._t0_ns is None:
            self.start(t_ns)
        i = self.index_at(t_ns)
        if i is None:
            if self._t0_ns is not None and t_ns > self._t0_ns:
                self._done = True
            return None
        return self._rows[i]

    @property
    def finished(self) -> bool:
        return self._done and not self.loop

    @property
    def duration_s(self) -> float:
        return float(self._t_rel[-1])


@register_source("dataset")
def dataset_source(*, dataset: str | None = None, split: str = "test", rest_s: float = 5.0, loop: bool = True) -> InputSource:
    """The trajectories of a dataset split (``teleop dataset``) played one after another, ``rest_s`` [s] apart."""
    from shared.dataset import load_dataset

    if not dataset:
        raise ConfigError("--input dataset needs --dataset PATH")
    ds = load_dataset(dataset, with_human=False)
    trajs = ds.test if split == "test" else ds.train
    if not trajs:
        raise ConfigError(f"dataset {dataset!r} has no {split!r} trajectories")
    return ReplaySource(build_session(list(trajs), rest_s=rest_s), loop=loop)
