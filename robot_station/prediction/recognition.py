"""Task recognition jointly with the speed (eq. 8 of the paper), with a calibrated confidence and novelty.

For every task k and speed alpha on a grid, the observed prefix (t_rel, y) is compared with the task's prior
mean replayed at that speed:

    s_k(alpha) = 1/(n C) sum_t sum_c | y_c(t) - Phi(z_k,alpha(t)) mu_{c,w_k} | / scale_c,   z = t_rel alpha / D_k

(eq. 8 sums the same L1 residuals; ``scale_c`` = 1 for the paper's ``"plain"`` weighting, the channel's spread in
the training data for ``"scaled"``), plus ``velocity_weight_s`` times the same L1 distance on first differences
(velocities between consecutive prefix samples), as one of the authors' code bases does: early in a motion the
direction of the hands tells tasks apart before their positions do. The ``"likelihood"`` weighting replaces the L1 residual by the negative
log-likelihood under the task's prior at that phase, 0.5 (r^2 / v + log v) with v = psi^T Sigma_c psi + sigma^2,
so channels that vary little within a task weigh more. k_hat, alpha_hat = argmin. The motion's expected
duration is D_k / alpha.

Confidence: p(k | prefix) = softmax_k(-s_k / T), where the temperature T is fitted on held-out training demos
(leave-one-out) so that these probabilities are calibrated (:mod:`.calibration`).

Novelty: the mean negative log-likelihood of the prefix under the recognised task's prior at the recognised
speed, l = 1/(n C) sum_t sum_c 0.5 (r^2 / v + log v) with v = psi^T Sigma_c psi + sigma^2 [nats], compared with
the calibrated threshold l_th (a high quantile of the same quantity on held-out demos of their own task, plus a
margin): novelty = exp(l - l_th), >= 1 means the motion fits its best task worse than (nearly) every held-out
demo fitted its own. The likelihood, unlike the L1 distance of eq. 8, knows how much each channel varies within
the task at each phase; on held-out tasks it separates unseen from known motions far better (see
docs/predictor.md).

Scale and units guard: a prefix lying far outside the range the library was trained on (every task's prior mean
+/- 4 prior standard deviations, per channel) is novel whatever the scores say, and
:attr:`Recognition.novelty_reason` names the channel and how far outside it lies: a prefix in millimetres
against a library in metres, or degrees against radians, is caught there instead of being recognised with a
confidence the temperature (calibrated in training units) cannot judge. A novel prefix's confidence is capped at
1 / novelty: a motion unlike every demonstration cannot be confidently given to one task.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from robot_station.prediction.config import PrompConfig
from robot_station.prediction.promp import TaskPromp
from robot_station.prediction.time_modulation import alpha_grid, fine_alpha_grid, phase

if TYPE_CHECKING:
    from robot_station.prediction.calibration import Calibration

__all__ = ["Recognition", "score_tasks", "recognize"]


@dataclass(frozen=True)
class Recognition:
    """Result of a recognition.

    Attributes:
        task: recognised task k_hat.
        alpha: estimated speed (1 = the task's mean demo speed; 2 = twice as fast).
        duration_s: expected duration of the whole motion, D_k / alpha [s].
        confidence: calibrated probability that ``task`` is right, in [0, 1].
        novelty: exp(NLL of the prefix under the best task - calibrated threshold); >= 1 means novel
            (0 without calibration).
        is_novel: ``novelty >= 1``.
        observed_phase: fraction of the motion the prefix covers under (task, alpha), in [0, 1].
        scores: per task, the residual s_k at its best speed [dimensionless if scaled, else channel units].
        alphas: per task, its best speed.
        probabilities: per task, the calibrated probability.
        novelty_reason: why the prefix is novel, in words ("" when it is not).
    """

    task: str
    alpha: float
    duration_s: float
    confidence: float
    novelty: float
    is_novel: bool
    observed_phase: float
    scores: Mapping[str, float]
    alphas: Mapping[str, float]
    probabilities: Mapping[str, float]
    novelty_reason: str = ""


#: a prefix more than this many training ranges outside the training range on some channel is novel
RANGE_EXCESS_MAX = 1.0
#: the smallest training range a channel is given [channel units: m, rad]: a channel constant in training
#: (the prior's spread is then ~0) is not flagged for millimetres of difference
MIN_RANGE_WIDTH = 0.1
#: novelty given to a prefix outside the training range (the largest the calibrated statistic reports)
OUT_OF_RANGE_NOVELTY = float(np.exp(50.0))


def range_excess(tasks: Sequence[TaskPromp], values: np.ndarray) -> tuple[float, int]:
    """How far the prefix ``values`` (n, C) lies outside the training range, in units of the range's width,
    and on which channel: (excess, channel index); 0 when inside. The range of a channel is the span of every
    task's prior mean +/- 4 prior standard deviations over the whole phase, at least :data:`MIN_RANGE_WIDTH` wide."""
    lo = np.min([tp.envelope[0] for tp in tasks], axis=0)
    hi = np.max([tp.envelope[1] for tp in tasks], axis=0)
    width = np.maximum(hi - lo, MIN_RANGE_WIDTH)
    outside = np.maximum(lo - values.min(axis=0), 0.0) + np.maximum(values.max(axis=0) - hi, 0.0)
    excess = outside / width
    c = int(np.argmax(excess))
    return float(excess[c]), c


def _out_of_range_reason(excess: float, channel: str, values: np.ndarray, tasks: Sequence[TaskPromp], c: int) -> str:
    lo = min(float(tp.mean_table[:, c].min()) for tp in tasks)
    hi = max(float(tp.mean_table[:, c].max()) for tp in tasks)
    return (f"the prefix lies {excess:.3g} training ranges outside the training data on channel {channel} "
            f"(observed {float(values[:, c].min()):.4g} to {float(values[:, c].max()):.4g}, trained "
            f"{lo:.4g} to {hi:.4g}): give the values in the library's units (m, rad) and frame")  # fmt: skip


def _subsample(t_rel_s: np.ndarray, values: np.ndarray, n_max: int) -> tuple[np.ndarray, np.ndarray]:
    n = t_rel_s.shape[0]
    if n <= n_max:
        return t_rel_s, values
    idx = np.unique(np.linspace(0, n - 1, n_max).round().astype(int))
    return t_rel_s[idx], values[idx]


def _residuals(
    tp: TaskPromp, alphas: np.ndarray, t_rel_s: np.ndarray, y_scaled: np.ndarray, inv_scale: np.ndarray, config: PrompConfig
) -> np.ndarray:
    """s_k(alpha) for every alpha, shape (A,), by linear interpolation in the task's prior tables."""
    g = tp.mean_table.shape[0] - 1
    x = phase(t_rel_s[None, :], tp.duration_s, alphas[:, None]) * g  # (A, n)
    i0 = np.minimum(x.astype(int), g - 1)
    f = (x - i0)[..., None]
    table = tp.mean_table * inv_scale
    mean = table[i0] * (1.0 - f) + table[i0 + 1] * f  # (A, n, C)
    if config.recognition_weighting != "likelihood":
        r = mean - y_scaled[None]
        s = np.abs(r).mean(axis=(1, 2))
        if config.velocity_weight_s > 0 and t_rel_s.shape[0] > 1:
            # first differences: the residual's rate of change between consecutive samples [unit/s]
            dr = np.diff(r, axis=1) / np.diff(t_rel_s)[None, :, None]
            s = s + config.velocity_weight_s * np.abs(dr).mean(axis=(1, 2))
        return s
    var = tp.var_table[i0] * (1.0 - f) + tp.var_table[i0 + 1] * f + config.obs_var
    r = mean - y_scaled[None]
    return 0.5 * (r * r / var + np.log(var)).mean(axis=(1, 2))


def novelty_nll(tp: TaskPromp, alpha: float, t_rel_s: np.ndarray, values: np.ndarray, config: PrompConfig) -> float:
    """Mean negative log-likelihood per sample and channel of the prefix under ``tp`` at speed ``alpha`` [nats]
    (the novelty statistic; the prefix is subsampled as for recognition)."""
    t, y = _subsample(t_rel_s, values, config.max_recognition_samples)
    lik = config if config.recognition_weighting == "likelihood" else _LIKELIHOOD.get(config)
    return float(_residuals(tp, np.array([alpha]), t, y, np.ones(y.shape[1]), lik)[0])


class _LikelihoodConfigs(dict):
    """Cache of ``config`` copies with the likelihood weighting (configs are frozen, hence hashable)."""

    def get(self, config: PrompConfig) -> PrompConfig:  # type: ignore[override]
        if config not in self:
            import dataclasses

            self[config] = dataclasses.replace(config, recognition_weighting="likelihood")
        return self[config]


_LIKELIHOOD = _LikelihoodConfigs()


def score_tasks(
    tasks: Sequence[TaskPromp],
    channel_scale: np.ndarray,
    config: PrompConfig,
    t_rel_s: np.ndarray,
    values: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 8 for every task: best residual and the speed that gives it.

    Args:
        tasks: the K task ProMPs.
        channel_scale: per-channel divisor of the residual, shape (C,).
        config: speed grid and subsampling.
        t_rel_s: sample times since the motion's onset, shape (n,) [s].
        values: (n, C).

    Returns:
        scores (K,) and alphas (K,).
    """
    t, y = _subsample(t_rel_s, values, config.max_recognition_samples)
    inv_scale = 1.0 / channel_scale
    y_scaled = y * inv_scale
    coarse = alpha_grid(config.alpha_min, config.alpha_max, config.n_alpha)
    scores = np.empty(len(tasks))
    alphas = np.empty(len(tasks))
    for k, tp in enumerate(tasks):
        s = _residuals(tp, coarse, t, y_scaled, inv_scale, config)
        j = int(np.argmin(s))
        scores[k], alphas[k] = float(s[j]), float(coarse[j])
    if config.n_alpha_fine > 0:
        # refine the speed of the few best tasks only: the others cannot win
        for k in np.argsort(scores)[: config.n_fine_tasks]:
            fine = fine_alpha_grid(float(alphas[k]), coarse, config.n_alpha_fine)
            sf = _residuals(tasks[k], fine, t, y_scaled, inv_scale, config)
            jf = int(np.argmin(sf))
            if sf[jf] < scores[k]:
                scores[k], alphas[k] = float(sf[jf]), float(fine[jf])
    return scores, alphas


def recognize(
    tasks: Sequence[TaskPromp],
    channel_scale: np.ndarray,
    config: PrompConfig,
    calibration: "Calibration | None",
    t_rel_s: np.ndarray,
    values: np.ndarray,
    channels: Sequence[str] | None = None,
) -> Recognition:
    """Recognise the ongoing motion's task and speed from its observed prefix (eq. 8).

    Args:
        tasks, channel_scale, config: as in :func:`score_tasks`.
        calibration: temperature and novelty thresholds; ``None`` gives an uncalibrated softmax (T = 0.1) and
            no novelty detection from the scores (novelty 0; the range guard still applies).
        t_rel_s: (n,) times since onset [s], strictly increasing; values: (n, C).
        channels: the C channel names, for the novelty reason (default: their indices).
    """
    scores, alphas = score_tasks(tasks, channel_scale, config, t_rel_s, values)
    k = int(np.argmin(scores))
    tp = tasks[k]
    observed_phase = float(phase(t_rel_s[-1], tp.duration_s, alphas[k]))
    if calibration is not None:
        temperature = calibration.temperature_at(observed_phase)
        nll = novelty_nll(tp, float(alphas[k]), t_rel_s, values, config)
        novelty = float(np.exp(min(nll - calibration.threshold_at(observed_phase), 50.0)))
    else:
        temperature, novelty = 0.1, 0.0
    reason = f"it fits its best task {tp.task!r} worse than the held-out demonstrations did (novelty {novelty:.3g})" \
        if novelty >= 1.0 else ""  # fmt: skip
    excess, c = range_excess(tasks, values)
    if excess > RANGE_EXCESS_MAX:
        novelty = max(novelty, OUT_OF_RANGE_NOVELTY)
        reason = _out_of_range_reason(excess, channels[c] if channels is not None else f"#{c}", values, tasks, c)
    logits = -(scores - scores[k]) / temperature
    p = np.exp(logits)
    p /= p.sum()
    if novelty >= 1.0:
        p = p * min(1.0, 1.0 / novelty)  # a novel prefix cannot be confidently given to any task
    names = [t.task for t in tasks]
    return Recognition(
        task=tp.task,
        alpha=float(alphas[k]),
        duration_s=float(tp.duration_s / alphas[k]),
        confidence=float(p[k]),
        novelty=novelty,
        is_novel=bool(novelty >= 1.0),
        observed_phase=observed_phase,
        scores=dict(zip(names, scores.tolist())),
        alphas=dict(zip(names, alphas.tolist())),
        probabilities=dict(zip(names, p.tolist())),
        novelty_reason=reason,
    )
