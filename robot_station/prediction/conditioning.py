"""Conditioning a ProMP weight distribution on observed via-points (eq. 9 of the paper).

Observation model of one sample of channel c at phase z: y_c = psi(z)^T w_c + eps, eps ~ N(0, sigma_c^2),
psi(z) = Phi(z) of shape (m,). With w ~ N(mu_w, Sigma_w):

    K = Sigma_w psi (sigma^2 + psi^T Sigma_w psi)^-1
    mu_w <- mu_w + K (y - psi^T mu_w),   Sigma_w <- Sigma_w - K psi^T Sigma_w          (eq. 9)

Three equivalent forms live here, all without explicit inverses:

- :func:`condition_gaussian` — the closed-form Gaussian conditional for a general linear observation (the
  oracle of the tests, Cholesky of the innovation covariance);
- :func:`condition_blocks_batch` — all samples at once in information form, per channel (m x m solves);
- :class:`PerChannelKalman` / :class:`CorrelatedKalman` — the sequential (Kalman) form, one sample at a time,
  which is what the robot station runs each 100 Hz tick.

Conditioning is order independent: the posterior after a set of samples does not depend on the order they were
added in (an out-of-order sample can be conditioned when it arrives, as long as task and speed do not change).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = [
    "condition_gaussian",
    "condition_blocks_batch",
    "condition_full_batch",
    "PerChannelKalman",
    "CorrelatedKalman",
    "symmetrize",
]


def symmetrize(a: np.ndarray) -> np.ndarray:
    """(A + A^T) / 2 on the last two axes: removes the round-off asymmetry a subtraction update leaves."""
    return 0.5 * (a + np.swapaxes(a, -1, -2))


def condition_gaussian(
    mu: np.ndarray, sigma: np.ndarray, h: np.ndarray, y: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form posterior of x ~ N(mu, Sigma) given y = H x + e, e ~ N(0, R).

    Args:
        mu: prior mean, shape (d,).
        sigma: prior covariance, shape (d, d).
        h: observation matrix, shape (n, d).
        y: observations, shape (n,).
        r: observation covariance, shape (n, n), or its diagonal, shape (n,).

    Returns:
        posterior mean (d,) and covariance (d, d).
    """
    r2 = np.diag(r) if np.ndim(r) == 1 else np.asarray(r)
    sh = sigma @ h.T  # (d, n)
    s = h @ sh + r2  # innovation covariance (n, n)
    c = scipy.linalg.cho_factor(s, lower=True)
    kt = scipy.linalg.cho_solve(c, sh.T)  # K^T = S^-1 H Sigma, (n, d)
    mu_post = mu + kt.T @ (y - h @ mu)
    sigma_post = symmetrize(sigma - sh @ kt)
    return mu_post, sigma_post


def condition_blocks_batch(
    mu: np.ndarray, sigma: np.ndarray, psi: np.ndarray, y: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Condition independent per-channel weight distributions on many samples at once (information form).

    Sigma' = (Sigma^-1 + Psi^T Psi / r)^-1 = (I + Sigma Psi^T Psi / r)^-1 Sigma and
    mu' = (I + Sigma Psi^T Psi / r)^-1 (mu + Sigma Psi^T y / r): one m x m solve per channel, whatever the
    number of samples, and no inverse of Sigma.

    Args:
        mu: prior means, shape (C, m).
        sigma: prior covariances, shape (C, m, m).
        psi: basis rows of the samples, shape (n, m).
        y: observed values, shape (n, C).
        r: observation variance per channel, shape (C,).

    Returns:
        posterior means (C, m) and covariances (C, m, m).
    """
    m = mu.shape[1]
    p = psi.T @ psi  # (m, m)
    b = psi.T @ y  # (m, C)
    a = np.eye(m)[None] + sigma @ p[None] / r[:, None, None]  # (C, m, m)
    rhs_mu = mu + np.einsum("cij,jc->ci", sigma, b) / r[:, None]
    sol = np.linalg.solve(a, np.concatenate([rhs_mu[:, :, None], sigma], axis=2))
    return sol[:, :, 0], symmetrize(sol[:, :, 1:])


def condition_full_batch(
    mu: np.ndarray, sigma: np.ndarray, psi: np.ndarray, y: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Like :func:`condition_blocks_batch` for one weight distribution correlated across channels.

    Args:
        mu: prior mean, shape (C m,), channel-major (channel c owns entries c m .. c m + m - 1).
        sigma: prior covariance, shape (C m, C m).
        psi: (n, m); y: (n, C); r: (C,).

    Returns:
        posterior mean (C m,) and covariance (C m, C m).
    """
    n_ch = y.shape[1]
    m = psi.shape[1]
    p = psi.T @ psi
    # Sigma @ blockdiag(P / r_c): column block c of Sigma times P / r_c
    sp = (sigma.reshape(n_ch * m, n_ch, m) @ p).reshape(n_ch * m, n_ch * m)
    sp = sp / np.repeat(r, m)[None, :]
    a = np.eye(n_ch * m) + sp
    info_y = ((psi.T @ y) / r[None, :]).T.reshape(-1)  # (C m,)
    rhs = np.concatenate([(mu + sigma @ info_y)[:, None], sigma], axis=1)
    sol = np.linalg.solve(a, rhs)
    return sol[:, 0], symmetrize(sol[:, 1:])


class PerChannelKalman:
    """Sequential eq. 9 with independent channels: C rank-one m x m updates per sample (about 0.04 ms).

    Attributes:
        mu: current means, shape (C, m) (owned copy; the prior is not modified).
        sigma: current covariances, shape (C, m, m).
        r: observation variance per channel, shape (C,).
    """

    def __init__(self, mu: np.ndarray, sigma: np.ndarray, r: np.ndarray) -> None:
        self.mu = np.array(mu, dtype=np.float64)
        self.sigma = np.array(sigma, dtype=np.float64)
        self.r = np.asarray(r, dtype=np.float64)
        self.n_updates = 0

    def update(self, psi: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Condition on one sample.

        Args:
            psi: basis row at the sample's phase, shape (m,).
            y: observed values, shape (C,).

        Returns:
            the innovations y - psi^T mu (before the update), shape (C,).
        """
        sp = self.sigma @ psi  # (C, m)
        s = self.r + sp @ psi  # (C,)
        innov = y - self.mu @ psi
        self.mu += sp * (innov / s)[:, None]
        self.sigma -= sp[:, :, None] * (sp / s[:, None])[:, None, :]
        self.n_updates += 1
        if self.n_updates % 64 == 0:
            self.sigma = symmetrize(self.sigma)
        return innov

    def mean_std(self, psi_q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and standard deviation of every channel at query phases.

        Args:
            psi_q: basis rows, shape (q, m).

        Returns:
            mean (q, C) and std (q, C) [channel units].
        """
        mean = psi_q @ self.mu.T
        var = np.einsum("qi,cij,qj->qc", psi_q, self.sigma, psi_q)
        return mean, np.sqrt(np.maximum(var, 0.0))


class CorrelatedKalman:
    """Sequential eq. 9 with the full (C m) x (C m) covariance: a sample of one channel informs the others.

    Attributes:
        mu: current mean, shape (C m,), channel-major.
        sigma: current covariance, shape (C m, C m).
        r: observation variance per channel, shape (C,).
    """

    def __init__(self, mu: np.ndarray, sigma: np.ndarray, r: np.ndarray, n_channels: int) -> None:
        self.mu = np.array(mu, dtype=np.float64).reshape(-1)
        self.sigma = np.array(sigma, dtype=np.float64)
        self.r = np.asarray(r, dtype=np.float64)
        self.n_channels = n_channels
        self.m = self.mu.shape[0] // n_channels
        self.n_updates = 0

    def update(self, psi: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Condition on one sample of every channel (H = I_C kron psi^T); returns the innovations (C,)."""
        c, m = self.n_channels, self.m
        sht = self.sigma.reshape(c * m, c, m) @ psi  # Sigma H^T, (C m, C)
        s = sht.reshape(c, m, c).transpose(0, 2, 1) @ psi  # H Sigma H^T, (C, C)
        s[np.diag_indices(c)] += self.r
        innov = y - self.mu.reshape(c, m) @ psi
        cf = scipy.linalg.cho_factor(s, lower=True)
        kt = scipy.linalg.cho_solve(cf, sht.T)  # (C, C m)
        self.mu += kt.T @ innov
        self.sigma -= sht @ kt
        self.n_updates += 1
        if self.n_updates % 16 == 0:
            self.sigma = symmetrize(self.sigma)
        return innov

    def mean_std(self, psi_q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean (q, C) and std (q, C) at query phases with basis rows psi_q (q, m)."""
        c, m = self.n_channels, self.m
        mean = psi_q @ self.mu.reshape(c, m).T
        diag_blocks = self.sigma.reshape(c, m, c, m)[np.arange(c), :, np.arange(c), :]  # (C, m, m)
        var = np.einsum("qi,cij,qj->qc", psi_q, diag_blocks, psi_q)
        return mean, np.sqrt(np.maximum(var, 0.0))
