"""Fitting, length normalisation and the versioned save/load of a task library."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robot_station.prediction import PrompPredictor, TaskLibrary
from robot_station.prediction.basis import rbf_basis
from robot_station.prediction.config import PrompConfig
from robot_station.prediction.promp import fit_task_promp, fit_weights, length_normalise
from robot_station.prediction.synthetic import SyntheticTasks
from shared.errors import ConfigError, ModelError


def test_ridge_fit_recovers_a_trajectory_spanned_by_the_basis():
    rng = np.random.default_rng(0)
    m = 20
    w = rng.normal(size=(2, m))
    z = np.linspace(0, 1, 300)
    y = rbf_basis(z, m) @ w.T
    np.testing.assert_allclose(rbf_basis(z, m) @ fit_weights(z, y, m, 1e-10).T, y, atol=1e-7)


def test_mean_weights_equal_the_fit_of_the_mean_length_normalised_demo():
    """The ridge fit is linear in y, so mu_w must be the fit of the average of the resampled demos."""
    st = SyntheticTasks(n_tasks=1, n_channels=3)
    demos = st.demos(5, np.random.default_rng(1))["task0"]
    arrays = [(d.t_s, d.values) for d in demos]
    tp = fit_task_promp("task0", arrays, PrompConfig())
    resampled = [length_normalise(t, v, tp.n_samples) for t, v in arrays]
    mean_y = np.mean([v for _, v in resampled], axis=0)
    w = fit_weights(resampled[0][0], mean_y, 20, 1e-10)
    np.testing.assert_allclose(tp.mu_blocks, w, rtol=1e-8, atol=1e-10)
    assert tp.duration_s == pytest.approx(np.mean([d.duration_s for d in demos]))
    np.linalg.cholesky(tp.sigma_w)  # positive definite


def test_irregular_sampling_and_any_channel_set():
    st = SyntheticTasks(n_tasks=2, n_channels=2)
    rng = np.random.default_rng(2)
    demos = {}
    for k, name in enumerate(st.task_names):
        demos[name] = []
        for _ in range(4):
            d = st.demo(k, rng)
            keep = np.sort(rng.choice(d.n_samples, d.n_samples // 3, replace=False))
            keep[0], keep[-1] = 0, d.n_samples - 1
            demos[name].append((d.t_s[np.unique(keep)], d.values[np.unique(keep)]))
    lib = TaskLibrary.fit(demos, channels=("a", "b"))
    d = st.demo(1, rng)
    out = PrompPredictor(lib).predict(d.t_s[:150], d.values[:150], d.t_s[150:])
    assert out.recognition.task == "task1"
    assert np.abs(out.mean - d.values[150:]).max() < 0.02


def test_save_load_round_trip(tmp_path):
    st = SyntheticTasks()
    rng = np.random.default_rng(3)
    lib = TaskLibrary.fit(st.demos(4, rng), meta={"dataset": "synthetic"})
    path = str(tmp_path / "model.npz")
    lib.save(path)
    back = TaskLibrary.load(path)
    assert back.channels == lib.channels and back.task_names == lib.task_names and back.config == lib.config
    assert back.calibration == lib.calibration and back.meta["dataset"] == "synthetic"
    for a, b in zip(lib.tasks, back.tasks):
        np.testing.assert_array_equal(a.mu_w, b.mu_w)
        np.testing.assert_array_equal(a.sigma_w, b.sigma_w)
        np.testing.assert_allclose(a.mean_table, b.mean_table, rtol=1e-12, atol=1e-15)
    d = st.demo(2, rng, speed=1.2)
    p1 = PrompPredictor(lib).predict(d.t_s[:90], d.values[:90], d.t_s[90:])
    p2 = PrompPredictor(back).predict(d.t_s[:90], d.values[:90], d.t_s[90:])
    assert p1.recognition == p2.recognition
    np.testing.assert_array_equal(p1.mean, p2.mean)


def test_load_rejects_other_versions_and_files(tmp_path):
    st = SyntheticTasks(n_tasks=2)
    lib = TaskLibrary.fit(st.demos(2, np.random.default_rng(4)))
    path = str(tmp_path / "model.npz")
    lib.save(path)
    with np.load(path) as z:
        arrays = dict(z)
    header = json.loads(bytes(arrays["header"]).decode())
    header["version"] = 99
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    bad = str(tmp_path / "v99.npz")
    np.savez(bad, **arrays)
    with pytest.raises(ModelError, match="version 99"):
        TaskLibrary.load(bad)
    with pytest.raises(ModelError):
        TaskLibrary.load(str(tmp_path / "missing.npz"))
    np.savez(str(tmp_path / "other.npz"), x=np.zeros(3))
    with pytest.raises(ModelError):
        TaskLibrary.load(str(tmp_path / "other.npz"))


def test_config_is_validated():
    with pytest.raises(ConfigError, match="alpha_max"):
        PrompConfig(alpha_min=2.0, alpha_max=1.0)
    with pytest.raises(ConfigError, match="obs_var"):
        PrompConfig(obs_var=0.0)
