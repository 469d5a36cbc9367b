"""The interface every forecaster shares with :class:`~robot_station.prediction.PrompPredictor`."""

from __future__ import annotations

from typing import Mapping, Protocol, Sequence

import numpy as np

from shared.trajectory import Trajectory

__all__ = ["Forecaster"]


class Forecaster(Protocol):
    """Predicts an ongoing motion's future values from its past samples.

    ``fit`` takes demonstrations grouped by task (labels may be ignored); ``predict`` takes the observed samples,
    times (n,) strictly increasing [s] and values (n, C), and returns the values at ``t_query_s`` (q,), shape (q, C).
    """

    name: str

    def fit(self, demos_by_task: Mapping[str, Sequence[Trajectory]]) -> "Forecaster": ...

    def predict(self, t_s: np.ndarray, values: np.ndarray, t_query_s: np.ndarray) -> np.ndarray: ...
