"""Conditioning (eq. 9): every form against the closed-form Gaussian conditional and against dfki-ric's
movement-primitives ProMP on a case without time modulation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_station.prediction.basis import rbf_basis, rbf_centres
from robot_station.prediction.conditioning import (
    CorrelatedKalman,
    PerChannelKalman,
    condition_blocks_batch,
    condition_full_batch,
    condition_gaussian,
)


def _random_spd(rng: np.random.Generator, d: int, scale: float = 1.0) -> np.ndarray:
    a = rng.normal(size=(d, d))
    return scale * (a @ a.T / d + 0.1 * np.eye(d))


def _joint_conditional(mu, sigma, h, y, r):
    """Textbook conditional of the joint Gaussian of (x, y), with explicit inverses (test oracle only)."""
    s_xy = sigma @ h.T
    s_yy = h @ sigma @ h.T + np.diag(r)
    inv = np.linalg.inv(s_yy)
    return mu + s_xy @ inv @ (y - h @ mu), sigma - s_xy @ inv @ s_xy.T


def test_basis_is_normalised_and_centred_as_in_the_method():
    m = 20
    h = 1.0 / m**2
    np.testing.assert_allclose(rbf_centres(m), np.linspace(-2 * h, 1 + 2 * h, m))
    z = np.linspace(0, 1, 37)
    phi = rbf_basis(z, m)
    assert phi.shape == (37, m)
    np.testing.assert_allclose(phi.sum(axis=1), 1.0)
    # the unnormalised definition, computed directly
    b = np.exp(-((z[:, None] - rbf_centres(m)[None]) ** 2) / (2 * h))
    np.testing.assert_allclose(phi, b / b.sum(axis=1, keepdims=True), rtol=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n_obs=st.integers(1, 30))
def test_closed_form_matches_joint_gaussian_conditional(seed, n_obs):
    rng = np.random.default_rng(seed)
    d = 8
    mu, sigma = rng.normal(size=d), _random_spd(rng, d)
    h = rng.normal(size=(n_obs, d))
    y, r = rng.normal(size=n_obs), rng.uniform(1e-3, 1.0, n_obs)
    m1, s1 = condition_gaussian(mu, sigma, h, y, r)
    m2, s2 = _joint_conditional(mu, sigma, h, y, r)
    np.testing.assert_allclose(m1, m2, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(s1, s2, rtol=1e-7, atol=1e-9)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_sequential_batch_and_closed_form_agree_per_channel(seed):
    rng = np.random.default_rng(seed)
    c, m, n = 3, 10, 25
    mu = rng.normal(size=(c, m))
    sigma = np.stack([_random_spd(rng, m, 0.1) for _ in range(c)])
    z = np.sort(rng.uniform(0, 1, n))
    psi = rbf_basis(z, m)
    y = rng.normal(size=(n, c))
    r = np.full(c, 1e-3)
    kf = PerChannelKalman(mu, sigma, r)
    for i in range(n):
        kf.update(psi[i], y[i])
    mb, sb = condition_blocks_batch(mu, sigma, psi, y, r)
    for ch in range(c):
        mc, sc = condition_gaussian(mu[ch], sigma[ch], psi, y[:, ch], np.full(n, r[ch]))
        np.testing.assert_allclose(kf.mu[ch], mc, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(mb[ch], mc, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(kf.sigma[ch], sc, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(sb[ch], sc, rtol=1e-6, atol=1e-9)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_correlated_sequential_batch_and_closed_form_agree(seed):
    rng = np.random.default_rng(seed)
    c, m, n = 3, 6, 12
    mu, sigma = rng.normal(size=c * m), _random_spd(rng, c * m, 0.1)
    psi = rbf_basis(np.sort(rng.uniform(0, 1, n)), m)
    y = rng.normal(size=(n, c))
    r = np.array([1e-3, 2e-3, 5e-4])
    kf = CorrelatedKalman(mu, sigma, r, c)
    for i in range(n):
        kf.update(psi[i], y[i])
    mb, sb = condition_full_batch(mu, sigma, psi, y, r)
    # stacked observation matrix: row (i, ch) observes channel ch at sample i
    h = np.zeros((n * c, c * m))
    for i in range(n):
        for ch in range(c):
            h[i * c + ch, ch * m : (ch + 1) * m] = psi[i]
    mc, sc = condition_gaussian(mu, sigma, h, y.reshape(-1), np.tile(r, n))
    np.testing.assert_allclose(kf.mu, mc, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(mb, mc, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(kf.sigma, sc, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(sb, sc, rtol=1e-6, atol=1e-9)


def test_conditioning_is_order_independent():
    rng = np.random.default_rng(3)
    c, m, n = 2, 20, 200
    mu = rng.normal(size=(c, m))
    sigma = np.stack([_random_spd(rng, m, 0.01) for _ in range(c)])
    psi = rbf_basis(np.linspace(0, 1, n), m)
    y = rng.normal(size=(n, c))
    a, b = PerChannelKalman(mu, sigma, np.full(c, 1e-4)), PerChannelKalman(mu, sigma, np.full(c, 1e-4))
    for i in range(n):
        a.update(psi[i], y[i])
    for i in rng.permutation(n):
        b.update(psi[i], y[i])
    np.testing.assert_allclose(a.mu, b.mu, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(a.sigma, b.sigma, rtol=1e-5, atol=1e-12)


def test_covariance_stays_positive_definite_over_a_long_motion():
    """1000 samples at 100 Hz with the method's tiny observation variance: the covariance must stay SPD."""
    rng = np.random.default_rng(4)
    c, m, n = 20, 20, 1000
    sigma = np.stack([_random_spd(rng, m, 1e-3) for _ in range(c)])
    kf = PerChannelKalman(np.zeros((c, m)), sigma, np.full(c, 1e-4))
    psi = rbf_basis(np.linspace(0, 1, n), m)
    for i in range(n):
        kf.update(psi[i], rng.normal(size=c) * 0.01)
    for ch in range(c):
        np.linalg.cholesky(0.5 * (kf.sigma[ch] + kf.sigma[ch].T))  # raises if not SPD
        np.testing.assert_allclose(kf.sigma[ch], kf.sigma[ch].T, atol=1e-15)


def test_matches_movement_primitives_promp_without_time_modulation():
    """dfki-ric movement-primitives conditions a 2-D ProMP on via-points; the same prior, basis rows and
    observations through our Kalman and batch forms must give the same posterior."""
    mp = pytest.importorskip("movement_primitives.promp")
    rng = np.random.default_rng(5)
    n_dims, m = 2, 10
    ref = mp.ProMP(n_dims=n_dims, n_weights_per_dim=m)
    mu = rng.normal(size=n_dims * m)
    sigma = _random_spd(rng, n_dims * m, 0.05)
    ref.from_weight_distribution(mu, sigma)
    ts = [0.2, 0.45, 0.8]
    ys = rng.normal(size=(3, n_dims))
    y_var = 1e-3
    posterior = ref
    for t, y in zip(ts, ys):
        posterior = posterior.condition_position(y, y_cov=y_var * np.eye(n_dims), t=t, t_max=1.0)
    psi = np.stack([ref._rbfs_1d_point(t, 1.0) for t in ts])  # their basis rows, (3, m)
    kf = CorrelatedKalman(mu, sigma, np.full(n_dims, y_var), n_dims)
    for i in range(3):
        kf.update(psi[i], ys[i])
    np.testing.assert_allclose(kf.mu, posterior.weight_mean, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(kf.sigma, posterior.weight_cov, rtol=1e-6, atol=1e-10)
    mb, sb = condition_full_batch(mu, sigma, psi, ys, np.full(n_dims, y_var))
    np.testing.assert_allclose(mb, posterior.weight_mean, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(sb, posterior.weight_cov, rtol=1e-6, atol=1e-10)
    # and with a block-diagonal prior, the per-channel filter is the same computation
    sigma_bd = np.zeros_like(sigma)
    for d in range(n_dims):
        sigma_bd[d * m : (d + 1) * m, d * m : (d + 1) * m] = sigma[d * m : (d + 1) * m, d * m : (d + 1) * m]
    ref.from_weight_distribution(mu, sigma_bd)
    posterior = ref
    for t, y in zip(ts, ys):
        posterior = posterior.condition_position(y, y_cov=y_var * np.eye(n_dims), t=t, t_max=1.0)
    pk = PerChannelKalman(mu.reshape(n_dims, m), np.stack([sigma_bd[d * m : (d + 1) * m, d * m : (d + 1) * m] for d in range(n_dims)]), np.full(n_dims, y_var))
    for i in range(3):
        pk.update(psi[i], ys[i])
    np.testing.assert_allclose(pk.mu.reshape(-1), posterior.weight_mean, rtol=1e-6, atol=1e-9)
