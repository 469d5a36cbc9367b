"""Checks on what enters the predictor: a clear :class:`PredictionError` instead of a silent wrong answer."""

from __future__ import annotations

import numpy as np

from shared.errors import PredictionError

__all__ = ["check_observations", "check_query_times"]


def check_observations(t_s: np.ndarray, values: np.ndarray, n_channels: int, *, what: str = "observations") -> tuple[np.ndarray, np.ndarray]:
    """Validate an observed motion.

    Args:
        t_s: sample times, shape (n,), strictly increasing [s].
        values: shape (n, n_channels), SI units.
        n_channels: the channel count the model was trained on.

    Returns:
        ``(t_s, values)`` as float64 arrays.

    Raises:
        PredictionError: wrong shapes or channel count, NaN/inf, or times that do not strictly increase.
    """
    t = np.asarray(t_s, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    if t.ndim != 1:
        raise PredictionError(f"{what}: t_s must have shape (n,), got {t.shape}")
    if v.ndim != 2 or v.shape[0] != t.shape[0]:
        raise PredictionError(f"{what}: values must have shape (n, channels) = ({t.shape[0]}, {n_channels}), got {v.shape}")
    if v.shape[1] != n_channels:
        raise PredictionError(
            f"{what}: values have {v.shape[1]} channels but the model was trained on {n_channels}; "
            "pass the channels in the model's order (TaskLibrary.channels)"
        )
    if not np.all(np.isfinite(t)) or not np.all(np.isfinite(v)):
        raise PredictionError(f"{what}: contains NaN or inf; drop or repair those samples before predicting")
    if t.shape[0] > 1 and not np.all(np.diff(t) > 0):
        i = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise PredictionError(
            f"{what}: sample times must strictly increase (t_s[{i}] = {float(t[i]):.9g} s, t_s[{i + 1}] = "
            f"{float(t[i + 1]):.9g} s); "
            "sort the samples by time and drop duplicates"
        )
    return t, v


def check_query_times(t_query_s: np.ndarray | float) -> np.ndarray:
    """Validate query times (any shape, finite) [s]; returns a float64 array of at least one dimension."""
    q = np.atleast_1d(np.asarray(t_query_s, dtype=np.float64))
    if not np.all(np.isfinite(q)):
        raise PredictionError("query times contain NaN or inf")
    return q
