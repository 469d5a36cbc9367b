"""The ProMP of one task: a Gaussian over the basis weights of all its channels (METHOD.md, "ProMPs").

Every channel c of a demo is represented as y_c(z) = Phi(z) w_c with m basis functions; the task's weights
w = [w_1; ...; w_C] (channel-major, shape (C m,)) follow N(mu_w, Sigma_w) estimated from the demos. The full
covariance keeps the correlation between channels; its diagonal blocks are the per-channel ProMPs of the paper.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Sequence

import numpy as np

from robot_station.prediction.alignment import aligned_phases
from robot_station.prediction.basis import rbf_basis
from robot_station.prediction.config import PrompConfig
from shared.errors import PredictionError

__all__ = ["TaskPromp", "fit_weights", "fit_task_promp", "length_normalise"]


@dataclass(frozen=True)
class TaskPromp:
    """One task's weight distribution.

    Attributes:
        task: task label.
        n_channels: C.
        n_basis: m.
        duration_s: mean duration D_k of the task's demos [s] (speed alpha = 1).
        n_samples: the task's mean demo length s [samples] (length normalisation).
        n_demos: number of demos the distribution was estimated from.
        mu_w: mean weights, shape (C m,), channel-major.
        sigma_w: weight covariance, shape (C m, C m), positive definite.
        mean_table: prior mean at ``n_table`` evenly spaced phases in [0, 1], shape (n_table, C)
            (precomputed so that recognition interpolates instead of evaluating the basis).
        var_table: prior variance of each channel at the same phases, shape (n_table, C) [unit^2].
    """

    task: str
    n_channels: int
    n_basis: int
    duration_s: float
    n_samples: int
    n_demos: int
    mu_w: np.ndarray
    sigma_w: np.ndarray
    mean_table: np.ndarray = field(repr=False)
    var_table: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        for a in (self.mu_w, self.sigma_w, self.mean_table, self.var_table):
            a.setflags(write=False)

    @property
    def mu_blocks(self) -> np.ndarray:
        """Per-channel mean weights, shape (C, m)."""
        return self.mu_w.reshape(self.n_channels, self.n_basis)

    @property
    def sigma_blocks(self) -> np.ndarray:
        """Per-channel covariance blocks (the paper's independent ProMPs), shape (C, m, m)."""
        c, m = self.n_channels, self.n_basis
        idx = np.arange(c)
        return self.sigma_w.reshape(c, m, c, m)[idx, :, idx, :]

    @cached_property
    def envelope(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) per channel over the whole phase of the prior mean -/+ 4 prior standard deviations, each
        shape (C,) (the recognition's scale and units guard; computed once, the tables never change)."""
        sd = np.sqrt(np.maximum(self.var_table, 0.0))
        return (self.mean_table - 4.0 * sd).min(axis=0), (self.mean_table + 4.0 * sd).max(axis=0)

    def mean(self, z: np.ndarray) -> np.ndarray:
        """Prior mean at phases z (q,), shape (q, C)."""
        return rbf_basis(z, self.n_basis) @ self.mu_blocks.T

    def std(self, z: np.ndarray) -> np.ndarray:
        """Prior standard deviation at phases z (q,), shape (q, C)."""
        psi = rbf_basis(z, self.n_basis)
        return np.sqrt(np.einsum("qi,cij,qj->qc", psi, self.sigma_blocks, psi))


def length_normalise(t_s: np.ndarray, values: np.ndarray, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Resample one demo onto ``n_samples`` evenly spaced phases (linear interpolation).

    Args:
        t_s: sample times (n,), strictly increasing [s]; any spacing.
        values: (n, C).
        n_samples: the task's mean length s.

    Returns:
        phases (s,) in [0, 1] and values (s, C).
    """
    z_demo = (t_s - t_s[0]) / (t_s[-1] - t_s[0])
    z = np.linspace(0.0, 1.0, n_samples)
    return z, np.stack([np.interp(z, z_demo, values[:, c]) for c in range(values.shape[1])], axis=1)


def fit_weights(z: np.ndarray, values: np.ndarray, n_basis: int, ridge_lambda: float) -> np.ndarray:
    """Ridge fit of one demo: w = (Phi^T Phi + lambda I)^-1 Phi^T y for every channel (a solve, no inverse).

    Args:
        z: phases (n,); values: (n, C).

    Returns:
        weights, shape (C, m).
    """
    phi = rbf_basis(z, n_basis)
    a = phi.T @ phi + ridge_lambda * np.eye(n_basis)
    return np.linalg.solve(a, phi.T @ values).T


def fit_task_promp(
    task: str, demos: Sequence[tuple[np.ndarray, np.ndarray]], config: PrompConfig
) -> TaskPromp:
    """Estimate a task's ProMP from its demos (each resampled linearly onto the task's mean length, or warped
    onto the task's mean when ``config.align_demos``: :mod:`.alignment`).

    Args:
        task: label.
        demos: (t_s (n_i,), values (n_i, C)) per demo, each one whole motion (onset to end), any sampling.
        config: basis size, ridge lambda, covariance regularisation.

    Returns:
        the task's :class:`TaskPromp`.
    """
    if not demos:
        raise PredictionError(f"task {task!r} has no demonstrations")
    n_ch = demos[0][1].shape[1]
    m = config.n_basis
    for t, v in demos:
        if t.shape[0] < 2 or t[-1] <= t[0]:
            raise PredictionError(f"task {task!r}: a demo needs at least two samples spanning a positive duration")
        if v.shape[1] != n_ch:
            raise PredictionError(f"task {task!r}: demos have different channel counts ({v.shape[1]} != {n_ch})")
    n_samples = int(round(np.mean([t.shape[0] for t, _ in demos])))
    duration_s = float(np.mean([t[-1] - t[0] for t, _ in demos]))
    if config.align_demos and len(demos) >= 2:
        z = np.linspace(0.0, 1.0, max(n_samples, m))
        tau = aligned_phases(
            demos, z, step_s=config.align_step_s, stay_penalty=config.align_stay_penalty, iterations=config.align_iterations
        )  # (n_demos, s): when each demo reaches each canonical phase
        normalised = [(z, np.stack([np.interp(t[0] + tau_i, t, v[:, c]) for c in range(n_ch)], axis=1)) for (t, v), tau_i in zip(demos, tau)]
    else:
        normalised = [length_normalise(t, v, max(n_samples, m)) for t, v in demos]
    w = np.stack([fit_weights(z_d, v_d, m, config.ridge_lambda).reshape(-1) for z_d, v_d in normalised])  # (n_demos, C m)
    mu = w.mean(axis=0)
    if w.shape[0] >= 2:
        sigma = np.cov(w, rowvar=False).reshape(n_ch * m, n_ch * m)
    else:
        sigma = config.single_demo_var * np.eye(n_ch * m)
    sigma = 0.5 * (sigma + sigma.T) + config.cov_reg * np.eye(n_ch * m)
    mean_table, var_table = prior_tables(mu, sigma, n_ch, config)
    return TaskPromp(
        task=task,
        n_channels=n_ch,
        n_basis=m,
        duration_s=duration_s,
        n_samples=n_samples,
        n_demos=int(w.shape[0]),
        mu_w=mu,
        sigma_w=sigma,
        mean_table=mean_table,
        var_table=var_table,
    )


def prior_tables(mu_w: np.ndarray, sigma_w: np.ndarray, n_channels: int, config: PrompConfig) -> tuple[np.ndarray, np.ndarray]:
    """Prior mean and variance of every channel at ``config.n_mean_table`` evenly spaced phases, both of shape
    (n_table, C)."""
    m = config.n_basis
    phi = rbf_basis(np.linspace(0.0, 1.0, config.n_mean_table), m)
    idx = np.arange(n_channels)
    blocks = sigma_w.reshape(n_channels, m, n_channels, m)[idx, :, idx, :]
    return phi @ mu_w.reshape(n_channels, m).T, np.einsum("qi,cij,qj->qc", phi, blocks, phi)
