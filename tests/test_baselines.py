"""Baselines: hold-last and constant velocity against analytic motions; the batched LSTM trains each
(channel, seed) model independently and learns."""

from __future__ import annotations

import numpy as np
import pytest

from robot_station.prediction.baselines import ConstantVelocity, HoldLast
from shared.errors import PredictionError
from shared.trajectory import Trajectory


def test_hold_last_returns_the_newest_sample():
    t = np.linspace(0, 1, 11)
    v = np.stack([t, -t], axis=1)
    np.testing.assert_array_equal(HoldLast().predict(t, v, [1.5, 3.0]), [[1.0, -1.0], [1.0, -1.0]])


def test_constant_velocity_is_exact_on_a_linear_motion():
    t = np.linspace(0, 2, 201)
    v = np.stack([0.3 + 0.5 * t, -0.2 * t], axis=1)
    q = np.array([2.5, 4.0])
    np.testing.assert_allclose(ConstantVelocity(window_s=0.2).predict(t, v, q), np.stack([0.3 + 0.5 * q, -0.2 * q], 1), atol=1e-12)


def test_baselines_reject_bad_input():
    t = np.linspace(0, 1, 11)
    v = np.zeros((11, 2))
    v[2, 0] = np.nan
    with pytest.raises(PredictionError):
        ConstantVelocity().predict(t, v, [2.0])
    with pytest.raises(PredictionError):
        HoldLast().predict(t[::-1], np.zeros((11, 2)), [2.0])


def _sine_demos(n: int) -> dict[str, list[Trajectory]]:
    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        t = np.arange(0, 4.0, 0.01)
        ph = rng.uniform(0, 2 * np.pi)
        out.append(Trajectory(t, np.stack([np.sin(2 * t + ph), np.cos(2 * t + ph)], 1), ("a", "b"), task="sine"))
    return {"sine": out}


def test_lstm_models_are_independent_and_learn():
    pytest.importorskip("torch")
    from robot_station.prediction.baselines.lstm import LstmConfig, LstmForecaster, context_windows

    demos = _sine_demos(4)
    cfg = dict(horizon_s=0.5, epochs=4, batch_size=16)
    both = LstmForecaster(LstmConfig(seeds=(0, 1), **cfg)).fit(demos)
    alone = LstmForecaster(LstmConfig(seeds=(1,), **cfg)).fit(demos)
    d = demos["sine"][0]
    win = context_windows(d.t_s, d.values, np.array([1.0, 2.0, 3.0]), 5, 10.0)
    # seed 1 trained beside seed 0 is the same model as seed 1 trained alone
    np.testing.assert_allclose(both.forecast_windows(win)[1], alone.forecast_windows(win)[0], rtol=1e-4, atol=1e-5)
    # and it learns: better than holding the last sample on the 0.5 s ahead point of held-out motions
    trained = LstmForecaster(LstmConfig(seeds=(0,), horizon_s=0.5, epochs=25)).fit(_sine_demos(8))
    test = _sine_demos(10)["sine"][8:]
    errs_lstm, errs_hold = [], []
    for tr in test:
        for t_end in (1.0, 1.7, 2.4, 3.1):
            k = int(round(t_end * 100))
            truth = tr.at(t_end + 0.5)
            errs_lstm.append(np.abs(trained.predict(tr.t_s[: k + 1], tr.values[: k + 1], [t_end + 0.5])[0] - truth).mean())
            errs_hold.append(np.abs(tr.values[k] - truth).mean())
    assert np.mean(errs_lstm) < 0.7 * np.mean(errs_hold)
