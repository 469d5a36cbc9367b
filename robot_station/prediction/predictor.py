"""The public offline API: recognise, then condition on an observed motion and predict its future.

Used by the experiments and by any outside evaluation. Give it the ongoing motion as sample times (n,) and
values (n, C) (sorted by time, the library's channel order) and the times to predict; no task label or
duration is needed: both come out of the recognition.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_station.prediction.basis import rbf_basis
from robot_station.prediction.conditioning import condition_blocks_batch, condition_full_batch
from robot_station.prediction.future_timing import future_phases, rate_factors
from robot_station.prediction.observation_rate import at_observation_rate
from robot_station.prediction.recognition import Recognition
from robot_station.prediction.speed_mixture import mixture_mean_std, speed_factors
from robot_station.prediction.task_library import TaskLibrary
from robot_station.prediction.time_modulation import phase
from robot_station.prediction.validation import check_observations, check_query_times
from shared.errors import PredictionError

__all__ = ["MotionPrediction", "PrompPredictor"]


@dataclass(frozen=True)
class MotionPrediction:
    """Prediction of an ongoing motion.

    Attributes:
        recognition: task, speed, duration, confidence and novelty used.
        t_query_s: query times (q,) [s, same timeline as the observations].
        mean: posterior mean at the query times, shape (q, C) [channel units].
        std: posterior standard deviation of the underlying trajectory, shape (q, C) [channel units].
        channels: channel names of the columns.
    """

    recognition: Recognition
    t_query_s: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    channels: tuple[str, ...]


class PrompPredictor:
    """Task ProMPs with recognition (eq. 8), time modulation and conditioning (eq. 9).

    Args:
        library: the trained task library.
        correlated: condition the full covariance across channels instead of each channel alone.
        speed_spread, n_speeds: average the prediction over ``n_speeds`` speeds alpha x exp(u), u in
            [-speed_spread, speed_spread] (:mod:`.speed_mixture`); 0 gives the paper's single speed.
        future_sd, n_future: read the not-yet-observed queries at ``n_future`` future rates scattered
            log-normally with log-sd ``future_sd`` from the newest observation on (:mod:`.future_timing`);
            0 gives the plain phase (the paper's); the defaults are :class:`.config.OnlineConfig`'s.
    """

    name = "promp"

    def __init__(
        self, library: TaskLibrary, *, correlated: bool = False, speed_spread: float = 0.1, n_speeds: int = 5,
        future_sd: float = 0.15, n_future: int = 3,
    ) -> None:
        self.library = library
        self.correlated = correlated
        self.speed_factors = speed_factors(speed_spread, n_speeds)
        self.future_factors = rate_factors(future_sd, n_future)

    def posterior(
        self, t_rel_s: np.ndarray, values: np.ndarray, recognition: Recognition, alpha: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Weight posterior given the observations (t_rel_s (n,) since onset [s], values (n, C)) at speed
        ``alpha`` (default: the recognised one).

        Returns:
            mean (C, m) and covariance: (C, m, m) per channel, or (C m, C m) when ``correlated``.
        """
        tp = self.library.task(recognition.task)
        r = np.full(tp.n_channels, self.library.config.obs_var)
        if t_rel_s.shape[0] == 0:
            return tp.mu_blocks.copy(), (tp.sigma_w.copy() if self.correlated else tp.sigma_blocks.copy())
        psi = rbf_basis(phase(t_rel_s, tp.duration_s, recognition.alpha if alpha is None else alpha), tp.n_basis)
        if self.correlated:
            mu, sigma = condition_full_batch(tp.mu_w, tp.sigma_w, psi, values, r)
            return mu.reshape(tp.n_channels, tp.n_basis), sigma
        return condition_blocks_batch(tp.mu_blocks, tp.sigma_blocks, psi, values, r)

    def predict(
        self,
        t_s: np.ndarray,
        values: np.ndarray,
        t_query_s: np.ndarray | float,
        *,
        t_onset_s: float | None = None,
        recognition: Recognition | None = None,
        condition: bool = True,
    ) -> MotionPrediction:
        """Recognise (unless given) and predict.

        Args:
            t_s: observed sample times (n,), strictly increasing [s].
            values: observed values (n, C) in the library's channel order.
            t_query_s: times to predict, any shape (q,) [s, same timeline].
            t_onset_s: time of the motion's onset [s]; default ``t_s[0]``.
            recognition: reuse a recognition (e.g. the one made at 10 % of the motion) instead of recognising
                on all of ``t_s``.
            condition: False returns the prior mean of the recognised task at the recognised speed.

        Returns:
            a :class:`MotionPrediction`.
        """
        t_in, v_in = check_observations(t_s, values, self.library.n_channels)
        q = check_query_times(t_query_s)
        if t_in.shape[0] == 0 and recognition is None:
            raise PredictionError("no observations: at least one sample is needed to recognise the task")
        onset = float(t_in[0]) if t_onset_s is None else float(t_onset_s)
        # the observation model is per sample at the library's observation rate (module observation_rate)
        t, v = at_observation_rate(t_in, v_in, self.library.config.observation_rate_hz)
        t_rel = t - onset
        rec = recognition if recognition is not None else self.library.recognize(t_rel, v)
        tp = self.library.task(rec.task)
        means, stds = [], []
        for alpha in rec.alpha * self.speed_factors:
            if condition:
                mu, sigma = self.posterior(t_rel, v, rec, alpha)
            else:
                mu, sigma = tp.mu_blocks, (tp.sigma_w if self.correlated else tp.sigma_blocks)
            if condition and t_rel.shape[0] and self.future_factors.shape[0] > 1:
                zs = future_phases(q - onset, float(t_rel[-1]), tp.duration_s, alpha, self.future_factors)
            else:
                zs = phase(q - onset, tp.duration_s, alpha)[None, :]
            if self.correlated:
                c, m = tp.n_channels, tp.n_basis
                idx = np.arange(c)
                sigma = sigma.reshape(c, m, c, m)[idx, :, idx, :]
            for z in zs:
                psi_q = rbf_basis(z, tp.n_basis)
                means.append(psi_q @ mu.T)
                stds.append(np.sqrt(np.maximum(np.einsum("qi,cij,qj->qc", psi_q, sigma, psi_q), 0.0)))
        mean, std = mixture_mean_std(np.stack(means), np.stack(stds))
        return MotionPrediction(rec, q, mean, std, self.library.channels)
