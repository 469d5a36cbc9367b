"""Constant-velocity extrapolation from a least-squares line over the newest samples."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from robot_station.prediction.validation import check_observations, check_query_times
from shared.errors import ConfigError
from shared.trajectory import Trajectory

__all__ = ["ConstantVelocity"]


@dataclass
class ConstantVelocity:
    """y_hat(t) = y(t_n) + v (t - t_n), v = slope of a least-squares line through the samples of the last
    ``window_s`` seconds (robust to sample-to-sample noise).

    Attributes:
        window_s: length of the fitting window [s].
    """

    window_s: float = 0.2
    name: str = "constant_velocity"

    def __post_init__(self) -> None:
        if not self.window_s > 0:
            raise ConfigError(f"window_s must be > 0, got {self.window_s!r}")

    def fit(self, demos_by_task: Mapping[str, Sequence[Trajectory]]) -> "ConstantVelocity":
        return self

    def velocity(self, t_s: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Slope per channel (C,) [unit/s] over the last ``window_s``; zero with a single sample."""
        sel = t_s >= t_s[-1] - self.window_s
        t, v = t_s[sel], values[sel]
        if t.shape[0] < 2:
            return np.zeros(values.shape[1])
        tc = t - t.mean()
        return (tc @ (v - v.mean(axis=0))) / (tc @ tc)

    def predict(self, t_s: np.ndarray, values: np.ndarray, t_query_s: np.ndarray) -> np.ndarray:
        """values (n, C) at times t_s (n,) [s] -> (q, C) at t_query_s (q,)."""
        v0 = np.asarray(values, dtype=np.float64)
        t, v = check_observations(t_s, v0, v0.shape[1] if v0.ndim == 2 else -1)
        q = check_query_times(t_query_s)
        return v[-1] + np.outer(q - t[-1], self.velocity(t, v))
