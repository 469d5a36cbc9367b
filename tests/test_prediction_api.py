"""The public predictor API (offline and per tick): validation, equivalence of the online and offline paths,
and that observations improve the prediction."""

from __future__ import annotations

import numpy as np
import pytest

from robot_station.prediction import OnlineConfig, OnlinePredictor, PrompPredictor, TaskLibrary
from robot_station.prediction.synthetic import SyntheticTasks
from shared.errors import PredictionError


@pytest.fixture(scope="module")
def setup():
    st = SyntheticTasks(n_tasks=3, n_channels=4)
    lib = TaskLibrary.fit(st.demos(6, np.random.default_rng(0)))
    return st, lib


def test_rejects_nan_wrong_channel_count_and_non_increasing_times(setup):
    st, lib = setup
    d = st.demo(0, np.random.default_rng(1))
    t, v = d.t_s[:50].copy(), d.values[:50].copy()
    pred = PrompPredictor(lib)
    bad = v.copy()
    bad[3, 1] = np.nan
    with pytest.raises(PredictionError, match="NaN"):
        pred.predict(t, bad, [2.0])
    with pytest.raises(PredictionError, match="channels"):
        pred.predict(t, v[:, :3], [2.0])
    t2 = t.copy()
    t2[10] = t2[9]
    with pytest.raises(PredictionError, match="strictly increase"):
        pred.predict(t2, v, [2.0])
    with pytest.raises(PredictionError, match="strictly increase"):
        lib.recognize(t[::-1], v)
    online = OnlinePredictor(lib)
    with pytest.raises(PredictionError, match="shape"):
        online.add_sample(0.0, np.zeros(3))
    with pytest.raises(PredictionError, match="NaN"):
        online.add_sample(float("nan"), np.zeros(4))
    online.add_sample(0.0, np.zeros(4))
    with pytest.raises(PredictionError, match="duplicate"):
        online.add_sample(0.0, np.zeros(4))


@pytest.mark.parametrize("correlated", [False, True])
def test_online_out_of_order_equals_offline_batch(setup, correlated):
    st, lib = setup
    rng = np.random.default_rng(2)
    d = st.demo(1, rng, speed=1.2)
    n = 120
    offline = PrompPredictor(lib, correlated=correlated)
    rec = lib.recognize(d.t_s[:40], d.values[:40])
    ref = offline.predict(d.t_s[:n], d.values[:n], d.t_s[n:], recognition=rec)
    online = OnlinePredictor(lib, OnlineConfig(correlated=correlated), auto_recognize=False)
    online.reset(t_onset_s=0.0)
    for i in range(40):
        online.add_sample(d.t_s[i], d.values[i])
    online.set_recognition(rec)
    for i in 40 + rng.permutation(n - 40):  # samples arriving out of order
        online.add_sample(d.t_s[i], d.values[i])
    for j in (0, 30, 80):
        p = online.predict(d.t_s[n + j])
        np.testing.assert_allclose(p.values, ref.mean[j], rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(p.std, ref.std[j], rtol=1e-4, atol=1e-9)
        assert p.is_recognized and p.task == "task1"


def test_observing_more_of_the_motion_reduces_the_error(setup):
    """On the same segment (the second half of each motion), conditioning on the first half beats both the
    prior mean and the prediction made from the first 10 %."""
    st, lib = setup
    rng = np.random.default_rng(3)
    err = {"prior": [], 0.1: [], 0.5: []}
    for k in range(3):
        for _ in range(3):
            d = st.demo(k, rng, speed=float(rng.uniform(0.85, 1.2)))
            half = int(0.5 * d.n_samples)
            target = d.values[half:]
            pred = PrompPredictor(lib)
            rec = lib.recognize(d.t_s[:half], d.values[:half])
            prior = pred.predict(d.t_s[:half], d.values[:half], d.t_s[half:], recognition=rec, condition=False)
            err["prior"].append(np.sqrt(np.mean((prior.mean - target) ** 2)))
            for f in (0.1, 0.5):
                n = int(f * d.n_samples)
                out = pred.predict(d.t_s[:n], d.values[:n], d.t_s[half:])  # recognised on its own prefix
                err[f].append(np.sqrt(np.mean((out.mean - target) ** 2)))
    m = {f: np.mean(e) for f, e in err.items()}
    assert m[0.5] < 0.8 * m[0.1] and m[0.5] < 0.8 * m["prior"]


def test_before_recognition_the_newest_sample_is_held_and_not_usable(setup):
    st, lib = setup
    d = st.demo(2, np.random.default_rng(4))
    online = OnlinePredictor(lib, OnlineConfig(recognize_after_s=0.5))
    for i in range(20):
        online.add_sample(d.t_s[i], d.values[i])
    p = online.predict(d.t_s[19] + 1.5)
    assert not p.is_recognized and not p.usable and p.confidence == 0.0
    np.testing.assert_array_equal(p.values, d.values[19])
    for i in range(20, 100):
        online.add_sample(d.t_s[i], d.values[i])
    p = online.predict(d.t_s[99] + 1.0)
    assert p.is_recognized and p.task == "task2" and p.usable
    assert np.abs(p.values - d.at(d.t_s[99] + 1.0)).max() < 0.03
    online.reset()
    assert online.recognition is None and online.n_samples == 0


def test_speed_mixture_moments_match_a_direct_computation():
    from robot_station.prediction.speed_mixture import mixture_mean_std, speed_factors

    rng = np.random.default_rng(7)
    means, stds = rng.normal(size=(5, 3)), rng.uniform(0.1, 1.0, (5, 3))
    # moments of the equal-weight mixture, from a large sample of it
    comp = rng.integers(0, 5, 400_000)
    draws = means[comp] + stds[comp] * rng.normal(size=(400_000, 3))
    m, s = mixture_mean_std(means, stds)
    np.testing.assert_allclose(m, draws.mean(axis=0), atol=0.01)
    np.testing.assert_allclose(s, draws.std(axis=0), atol=0.01)
    np.testing.assert_allclose(np.log(speed_factors(0.1, 5)), [-0.1, -0.05, 0.0, 0.05, 0.1])
    assert speed_factors(0.0, 5).tolist() == [1.0]
