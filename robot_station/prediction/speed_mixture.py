"""Averaging the prediction over a few speeds around the estimated one.

The recognised speed alpha is an estimate and a person's future timing scatters (phases last longer or shorter
than the average demo). Predicting with the equal-weight mixture of the posteriors at alpha x exp(u_j),
u_j evenly spaced in [-s, s], gives the mean of the mixture as the prediction (the RMS-optimal point under that
timing uncertainty) and its spread as part of the standard deviation:

    mean = 1/J sum_j mean_j,   var = 1/J sum_j (std_j^2 + mean_j^2) - mean^2.
"""

from __future__ import annotations

import numpy as np

__all__ = ["speed_factors", "mixture_mean_std"]


def speed_factors(spread: float, n: int) -> np.ndarray:
    """Multipliers of the estimated speed, shape (n,) (``[1.0]`` when spread is 0 or n is 1)."""
    if spread <= 0 or n <= 1:
        return np.ones(1)
    return np.exp(np.linspace(-spread, spread, n))


def mixture_mean_std(means: np.ndarray, stds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std of an equal-weight mixture along axis 0: means, stds (J, ...) -> (...), (...)."""
    mean = means.mean(axis=0)
    var = (stds**2 + means**2).mean(axis=0) - mean**2
    return mean, np.sqrt(np.maximum(var, 0.0))
