"""Conditioning at a fixed observation rate, so that a prediction does not depend on how densely the same motion
was sampled.

Eq. 9 treats every observed sample as an independent measurement of the trajectory with variance
``obs_var``. Fed the same motion at 400 Hz instead of 100 Hz, it would take four times as many such
measurements, which acts like a four times smaller observation variance: the posterior would follow the prefix
more tightly and predict differently. ``obs_var`` is therefore defined per sample *at*
:attr:`~robot_station.prediction.config.PrompConfig.observation_rate_hz` (100 Hz, the rate of the operator's
commands and of the training demonstrations), and what is conditioned on is brought to that rate first:

* offline (:func:`at_observation_rate`): the observations are linearly interpolated onto a uniform grid at the
  observation rate that ends at the newest sample (the newest observation matters most for what comes next);
  a prefix already uniform at that rate (within 1 % of its period) is used as it is, sample for sample;
* online (:func:`observation_bin`, used by :class:`~robot_station.prediction.online.OnlinePredictor`): time
  since the onset is cut into bins of one observation period, each starting :data:`BIN_LEAD` of a period
  before a multiple of the period, and one sample per bin is conditioned on (the first to arrive): at 100 Hz
  that is every sample, also when a timestamp is up to 2 ms early or 8 ms late; at 200 and 400 Hz the samples
  on the 100 Hz multiples, every second and fourth. Recognition there uses the same samples.

Recognition (eq. 8) and the novelty statistic are means over the prefix's samples, so they do not grow with the
sampling density either.
"""

from __future__ import annotations

import numpy as np

__all__ = ["at_observation_rate", "observation_bin", "conditioned_mask", "BIN_LEAD"]

#: how far before a multiple of the observation period its bin starts [fraction of the period]: less than the
#: spacing of faster streams (1/4 period at 400 Hz), so that their sample on the multiple is the first in the bin
BIN_LEAD = 0.2


def at_observation_rate(t_s: np.ndarray, values: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """The observations on the conditioning grid.

    Args:
        t_s: sample times (n,), strictly increasing [s].
        values: (n, C) [channel units].
        rate_hz: the observation rate ``obs_var`` is defined at [Hz].

    Returns:
        ``(t_grid, values_grid)``: (n', ), (n', C); the inputs themselves when already uniform at ``rate_hz``
        or shorter than two samples. The grid ends at ``t_s[-1]`` and starts at or after ``t_s[0]``.
    """
    t = np.asarray(t_s, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    if t.shape[0] < 2:
        return t, v
    period_s = 1.0 / rate_hz
    if np.all(np.abs(np.diff(t) - period_s) <= 0.01 * period_s):
        return t, v
    n_grid = int(np.floor((t[-1] - t[0]) / period_s + 1e-6)) + 1
    grid = t[-1] - np.arange(n_grid - 1, -1, -1) * period_s
    grid[0] = max(grid[0], t[0])  # rounding must not put the first point before the first sample
    out = np.empty((n_grid, v.shape[1]))
    for c in range(v.shape[1]):
        out[:, c] = np.interp(grid, t, v[:, c])
    return grid, out


def observation_bin(t_rel_s: float, rate_hz: float) -> int:
    """The observation period a sample ``t_rel_s`` [s] after the onset falls in (bins start :data:`BIN_LEAD`
    of a period before each multiple of ``1 / rate_hz``)."""
    return int(np.floor(t_rel_s * rate_hz + BIN_LEAD))


def conditioned_mask(t_rel_s: np.ndarray, rate_hz: float) -> np.ndarray:
    """Which of the sorted sample times ``t_rel_s`` (n,) [s since the onset] are conditioned on: the first of
    each observation period (:func:`observation_bin`). Returns a boolean mask (n,)."""
    bins = np.array([observation_bin(float(t), rate_hz) for t in np.asarray(t_rel_s, dtype=np.float64)], dtype=np.int64)
    keep = np.ones(bins.shape[0], dtype=bool)
    keep[1:] = bins[1:] != bins[:-1]
    return keep
