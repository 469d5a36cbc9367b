"""A recorded or generated operator motion: sample times and named channel values.

This is the unit that datasets store, the predictor trains on and replay plays back. Channels are named, so a
trajectory may hold any channel set (the predictor is not tied to the 20 command channels); the operator's
command trajectories use :data:`shared.channels.CHANNEL_NAMES` in that order.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from shared.errors import DatasetError

__all__ = ["Trajectory"]


@dataclass(frozen=True)
class Trajectory:
    """One motion.

    Attributes:
        t_s: sample times, shape (n,), strictly increasing [s] (0 at the first sample for recorded motions).
        values: shape (n, len(channels)), SI units (m, rad), in the order of ``channels``.
        channels: channel names, e.g. :data:`shared.channels.CHANNEL_NAMES`.
        task: task label (e.g. ``"BottleTable"``), or ``None`` when unknown.
        name: identifier of the trajectory (e.g. file stem).
        meta: free-form metadata (split, seed, generator version, speed factor, ...).
    """

    t_s: np.ndarray
    values: np.ndarray
    channels: tuple[str, ...]
    task: str | None = None
    name: str = ""
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=np.float64)
        v = np.asarray(self.values, dtype=np.float64)
        if t.ndim != 1 or v.ndim != 2 or v.shape != (t.shape[0], len(self.channels)):
            raise DatasetError(
                f"trajectory {self.name!r}: t_s {t.shape} and values {v.shape} do not match "
                f"{len(self.channels)} channels (values must be (n, channels))"
            )
        if t.shape[0] > 1 and not np.all(np.diff(t) > 0):
            raise DatasetError(f"trajectory {self.name!r}: sample times must be strictly increasing")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise DatasetError(f"trajectory {self.name!r}: contains NaN or inf")
        t.setflags(write=False)
        v.setflags(write=False)
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "channels", tuple(self.channels))

    @property
    def n_samples(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if self.n_samples else 0.0

    def column(self, name: str) -> np.ndarray:
        """Values of channel ``name``, shape (n,)."""
        try:
            return self.values[:, self.channels.index(name)]
        except ValueError:
            raise KeyError(f"trajectory {self.name!r} has no channel {name!r}; it has {list(self.channels)}") from None

    def select(self, names: Sequence[str]) -> np.ndarray:
        """Values of channels ``names``, shape (n, len(names))."""
        return np.stack([self.column(n) for n in names], axis=1)

    def at(self, t_s: np.ndarray | float) -> np.ndarray:
        """Linear interpolation at times ``t_s`` (clamped to the ends); shape (..., channels)."""
        tq = np.asarray(t_s, dtype=np.float64)
        out = np.stack([np.interp(tq, self.t_s, self.values[:, j]) for j in range(len(self.channels))], axis=-1)
        return out
