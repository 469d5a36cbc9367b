"""Configuration of the ProMP predictor: every parameter of the method in one frozen, validated dataclass.

Defaults follow the paper and its authors' code (METHOD.md): m = 20 basis functions, ridge lambda = 1e-10,
observation variance 1e-4 (m^2 for positions, rad^2 for angles), recognition after the early part of the motion,
a grid search over the time modulation alpha.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from shared.errors import ConfigError

__all__ = ["PrompConfig", "OnlineConfig"]


def _positive(name: str, value: float) -> None:
    if not value > 0:
        raise ConfigError(f"{name} must be > 0, got {value!r}")


@dataclass(frozen=True)
class PrompConfig:
    """Training and inference parameters of a task library.

    Attributes:
        n_basis: number m of normalised Gaussian RBFs on the phase z in [0, 1] (METHOD.md: 20).
        ridge_lambda: ridge regularisation of the per-demo weight fit (eq. 5 of Paraschos et al.; 1e-10).
        cov_reg: variance added to the diagonal of every task's weight covariance so it stays positive
            definite and lets conditioning move outside the span of the few demos [unit^2 of the channel].
        single_demo_var: isotropic weight variance used when a task has a single demo [unit^2].
        obs_var: observation variance sigma^2 of eq. 9 [m^2 for positions, rad^2 for angles] (1e-4), per sample
            at ``observation_rate_hz``.
        observation_rate_hz: the rate observations are conditioned at [Hz]: a prefix sampled at any other rate is
            brought to it first, so the same motion predicts the same whatever its sampling density
            (:mod:`.observation_rate`); 100 Hz, the rate of the operator's commands.
        alpha_min: smallest time modulation searched (alpha < 1: slower than the task's mean demo).
        alpha_max: largest time modulation searched (alpha > 1: faster).
        n_alpha: number of log-spaced alpha values of the coarse grid.
        n_alpha_fine: number of values of the fine grid around the best coarse value (0: no refinement).
        n_fine_tasks: the fine grid is searched for this many best tasks of the coarse search.
        recognition_weighting: ``"plain"`` is the paper's unweighted L1 distance of eq. 8; ``"scaled"``
            divides each channel's L1 residual by the channel's spread in the training data; ``"likelihood"``
            scores the prefix by its negative log-likelihood under the task's prior (see :mod:`.recognition`).
        velocity_weight_s: weight of the L1 distance on first differences (velocities) added to eq. 8's
            distance on positions [s] (0: positions only, the paper's form).
        max_recognition_samples: the observed prefix is subsampled to at most this many samples for eq. 8
            (bounds the cost of a recognition).
        n_mean_table: number of phase points of the precomputed mean trajectory used by recognition.
        align_demos: warp every training demo onto the task's mean by dynamic time warping before the ridge fit
            (:mod:`.alignment`) instead of the plain linear length normalisation; off by default (it did not win
            on Multiple Tasks, docs/predictor.md).
        align_iterations: alignment passes (template = mean of the aligned demos of the previous pass).
        align_step_s: resampling step of the alignment [s].
        align_stay_penalty: cost of a demo sample that does not advance the template [standardised L1 units].
    """

    n_basis: int = 20
    ridge_lambda: float = 1e-10
    cov_reg: float = 1e-4
    single_demo_var: float = 1e-4
    obs_var: float = 1e-4
    observation_rate_hz: float = 100.0
    alpha_min: float = 0.5
    alpha_max: float = 2.0
    n_alpha: int = 21
    n_alpha_fine: int = 15
    n_fine_tasks: int = 3
    recognition_weighting: Literal["plain", "scaled", "likelihood"] = "plain"
    velocity_weight_s: float = 0.5
    max_recognition_samples: int = 60
    n_mean_table: int = 501
    align_demos: bool = False
    align_iterations: int = 1
    align_step_s: float = 0.05
    align_stay_penalty: float = 0.5

    def __post_init__(self) -> None:
        if self.n_basis < 2:
            raise ConfigError(f"n_basis must be >= 2, got {self.n_basis!r}")
        for name in ("ridge_lambda", "cov_reg", "single_demo_var", "obs_var", "observation_rate_hz", "alpha_min"):
            _positive(name, getattr(self, name))
        if not self.alpha_max > self.alpha_min:
            raise ConfigError(f"alpha_max ({self.alpha_max!r}) must be > alpha_min ({self.alpha_min!r})")
        if self.n_alpha < 2 or self.n_alpha_fine < 0 or self.n_fine_tasks < 1:
            raise ConfigError(f"n_alpha must be >= 2 and n_alpha_fine >= 0, got {self.n_alpha!r}, {self.n_alpha_fine!r}")
        if self.recognition_weighting not in ("plain", "scaled", "likelihood"):
            raise ConfigError(f"recognition_weighting must be 'plain', 'scaled' or 'likelihood', got {self.recognition_weighting!r}")
        if self.velocity_weight_s < 0:
            raise ConfigError(f"velocity_weight_s must be >= 0, got {self.velocity_weight_s!r}")
        if self.max_recognition_samples < 2 or self.n_mean_table < 11:
            raise ConfigError("max_recognition_samples must be >= 2 and n_mean_table >= 11")
        if self.align_iterations < 1 or not self.align_step_s > 0 or self.align_stay_penalty < 0:
            raise ConfigError(
                f"align_iterations must be >= 1, align_step_s > 0 and align_stay_penalty >= 0, got "
                f"{self.align_iterations!r}, {self.align_step_s!r}, {self.align_stay_penalty!r}"
            )


@dataclass(frozen=True)
class OnlineConfig:
    """How the robot station runs the predictor each 100 Hz tick.

    Attributes:
        correlated: condition the full weight covariance over all channels (one (C m) x (C m) update per sample)
            instead of one independent m x m Kalman update per channel (the default: about 30x cheaper).
        recognize_after_s: recognition is made once this much of the motion has been received [s] (the offline
            experiments use 10 % of the motion's known duration instead).
        rerecognize_every_s: re-run recognition over the whole received prefix this often [s] after the first
            recognition (0 disables re-recognition: the paper's plain method). A changed task or speed restarts
            the conditioning from the prior on every received sample.
        min_confidence: below this recognition confidence, :meth:`Prediction.usable` is False.
        novelty_fallback: a novel motion (novelty >= 1) makes :meth:`Prediction.usable` False (Goals-like
            motions toward unseen targets are often flagged early, although the prediction still beats delay).
        speed_spread: the prediction averages ``n_speeds`` posteriors at speeds alpha x exp(u), u evenly spaced
            in [-speed_spread, +speed_spread] (0: the single estimated speed, the paper's method) [-].
        n_speeds: number of speeds of that mixture (1 when ``speed_spread`` is 0).
        future_sd: log-sd of the future rate: queries after the newest sample are read at ``n_future``
            equal-probability rates around the estimated one, from the current phase on
            (:mod:`.future_timing`; 0: the plain phase, the paper's) [-]. 0.15 won on Fig. 4 of the prediction
            experiment on all three datasets (docs/predictor.md).
        n_future: number of those rates.
    """

    correlated: bool = False
    recognize_after_s: float = 1.0
    rerecognize_every_s: float = 0.5
    min_confidence: float = 0.6
    novelty_fallback: bool = True
    speed_spread: float = 0.1
    n_speeds: int = 5
    future_sd: float = 0.15
    n_future: int = 3

    def __post_init__(self) -> None:
        _positive("recognize_after_s", self.recognize_after_s)
        if self.future_sd < 0 or self.n_future < 1:
            raise ConfigError(f"future_sd must be >= 0 and n_future >= 1, got {self.future_sd!r}, {self.n_future!r}")
        if self.speed_spread < 0 or self.n_speeds < 1:
            raise ConfigError(f"speed_spread must be >= 0 and n_speeds >= 1, got {self.speed_spread!r}, {self.n_speeds!r}")
        if self.rerecognize_every_s < 0:
            raise ConfigError(f"rerecognize_every_s must be >= 0, got {self.rerecognize_every_s!r}")
        if not 0.0 <= self.min_confidence <= 1.0:
            raise ConfigError(f"min_confidence must be in [0, 1], got {self.min_confidence!r}")
