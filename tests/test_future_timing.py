"""Future rate mixture: the nodes, the phases, and the online path equal to the offline one."""

from __future__ import annotations

import numpy as np
import pytest

from robot_station.prediction import OnlineConfig, OnlinePredictor, PrompPredictor, TaskLibrary
from robot_station.prediction.future_timing import future_phases, rate_factors
from robot_station.prediction.synthetic import SyntheticTasks


def test_rate_factors_are_log_normal_nodes():
    assert np.array_equal(rate_factors(0.0, 5), np.ones(1))
    g = rate_factors(0.2, 2001)
    assert np.median(g) == pytest.approx(1.0, abs=1e-12)
    assert np.mean(np.log(g)) == pytest.approx(0.0, abs=1e-12)
    assert np.std(np.log(g)) == pytest.approx(0.2, rel=0.01)  # equal-probability nodes of N(0, 0.2^2)


def test_future_phases_keep_the_past_and_scale_the_future():
    g = np.array([0.8, 1.0, 1.25])
    t = np.array([0.5, 1.0, 1.5, 2.0])
    z = future_phases(t, 1.0, 4.0, 1.2, g)
    assert z.shape == (3, 4)
    np.testing.assert_allclose(z[:, :2], np.broadcast_to(t[:2] * 1.2 / 4.0, (3, 2)))  # at or before now
    np.testing.assert_allclose(z[:, 2:] - 0.3, (t[2:] - 1.0)[None, :] * 1.2 * g[:, None] / 4.0)
    assert np.all(future_phases(np.array([100.0]), 1.0, 4.0, 1.2, g) == 1.0)


def test_online_equals_offline_with_future_rates():
    st = SyntheticTasks(n_tasks=3, n_channels=4)
    lib = TaskLibrary.fit(st.demos(6, np.random.default_rng(0)))
    d = st.demo(2, np.random.default_rng(5), speed=0.9)
    n = 100
    rec = lib.recognize(d.t_s[:n], d.values[:n])
    ref = PrompPredictor(lib, future_sd=0.2, n_future=3).predict(d.t_s[:n], d.values[:n], d.t_s[n:], recognition=rec)
    plain = PrompPredictor(lib, future_sd=0.0).predict(d.t_s[:n], d.values[:n], d.t_s[n:], recognition=rec)
    online = OnlinePredictor(lib, OnlineConfig(future_sd=0.2, n_future=3), auto_recognize=False)
    online.reset(t_onset_s=0.0)
    for i in range(n):
        online.add_sample(d.t_s[i], d.values[i])
    online.set_recognition(rec)
    for j in (5, 40, 90):
        p = online.predict(d.t_s[n + j])
        np.testing.assert_allclose(p.values, ref.mean[j], rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(p.std, ref.std[j], rtol=1e-4, atol=1e-9)
    # the rate mixture changes the future (and only the future)
    assert not np.allclose(ref.mean[40:], plain.mean[40:])
    past = PrompPredictor(lib, future_sd=0.2, n_future=3).predict(d.t_s[:n], d.values[:n], d.t_s[:n], recognition=rec)
    past0 = PrompPredictor(lib, future_sd=0.0).predict(d.t_s[:n], d.values[:n], d.t_s[:n], recognition=rec)
    np.testing.assert_allclose(past.mean, past0.mean, atol=1e-12)


def test_online_reports_the_plain_phase_of_the_query():
    st = SyntheticTasks(n_tasks=2, n_channels=3)
    lib = TaskLibrary.fit(st.demos(5, np.random.default_rng(0)))
    d = st.demo(1, np.random.default_rng(6))
    online = OnlinePredictor(lib, OnlineConfig(future_sd=0.2), auto_recognize=False)
    online.reset(t_onset_s=0.0)
    for i in range(80):
        online.add_sample(d.t_s[i], d.values[i])
    rec = online.recognize()
    p = online.predict(d.t_s[79] + 0.5)
    tp = lib.task(rec.task)
    assert isinstance(p.phase, float)
    assert p.phase == pytest.approx(min((d.t_s[79] + 0.5) * rec.alpha / tp.duration_s, 1.0))
