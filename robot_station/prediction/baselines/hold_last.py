"""Hold the newest sample: what the robot executes under delayed teleoperation without prediction."""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from robot_station.prediction.validation import check_observations, check_query_times
from shared.trajectory import Trajectory

__all__ = ["HoldLast"]


class HoldLast:
    """y_hat(t_query) = y(t_n) for every query time."""

    name = "hold_last"

    def fit(self, demos_by_task: Mapping[str, Sequence[Trajectory]]) -> "HoldLast":
        return self

    def predict(self, t_s: np.ndarray, values: np.ndarray, t_query_s: np.ndarray) -> np.ndarray:
        """values (n, C) at times t_s (n,) [s] -> (q, C) at t_query_s (q,)."""
        v = np.asarray(values, dtype=np.float64)
        _, v = check_observations(t_s, v, v.shape[1] if v.ndim == 2 else -1)
        q = check_query_times(t_query_s)
        return np.repeat(v[-1:], q.shape[0], axis=0)
