"""Timing uncertainty of the remainder: the future progresses at the current phase rate, scattered.

The operator's phases each last a log-normally scattered time, so how far the motion will have got ``h``
seconds from now is uncertain, and more so the further ahead; what has been observed is not. With the motion
observed up to ``t_now`` (relative to the onset) at phase ``z_now = t_now alpha / D_k`` (eq. of
:mod:`.time_modulation`), a query ``t > t_now`` is read at the phases

    z_j(t) = clip(z_now + (t - t_now) alpha g_j / D_k, 0, 1),   g_j = exp(sd Phi^-1((j + 1/2) / J)),

the J equal-probability nodes of a log-normal rate factor with log-sd ``sd``; the prediction is the
equal-weight mixture of the posterior at those phases (:func:`.speed_mixture.mixture_mean_std`), the RMS-optimal
point under that uncertainty. Queries at or before ``t_now`` keep their phase. ``sd = 0`` gives the plain
phase.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import norm

__all__ = ["rate_factors", "future_phases"]


def rate_factors(sd_log: float, n: int) -> np.ndarray:
    """The n equal-probability nodes of a log-normal factor with median 1 and log-sd ``sd_log``, shape (n,)
    (``[1.0]`` when ``sd_log`` is 0 or n is 1)."""
    if sd_log <= 0 or n <= 1:
        return np.ones(1)
    return np.exp(sd_log * norm.ppf((np.arange(n) + 0.5) / n))


def future_phases(
    t_rel_s: np.ndarray | float, t_now_rel_s: float, duration_s: float, alpha: float, factors: np.ndarray
) -> np.ndarray:
    """Phases of the query times under each future rate factor.

    Args:
        t_rel_s: query times since the onset, shape (q,) [s].
        t_now_rel_s: the newest observed time since the onset [s].
        duration_s: the task's mean demo duration D_k [s].
        alpha: the speed of the conditioning (the observed part's phases) [-].
        factors: future rate factors g_j, shape (J,) [-].

    Returns:
        phases, shape (J, q), in [0, 1].
    """
    t = np.atleast_1d(np.asarray(t_rel_s, dtype=np.float64))
    z_now = min(max(t_now_rel_s * alpha / duration_s, 0.0), 1.0)
    ahead = np.maximum(t - t_now_rel_s, 0.0)
    z_past = t * alpha / duration_s
    z = np.where(t > t_now_rel_s, z_now + ahead[None, :] * alpha * np.asarray(factors)[:, None] / duration_s, z_past[None, :])
    return np.clip(z, 0.0, 1.0)
