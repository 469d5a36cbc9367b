"""The predictor does not depend on the sampling rate of its input, and a prefix in the wrong units is novel.

The same noise-free analytic motion (:mod:`robot_station.prediction.synthetic`) is sampled at 50, 100, 200 and
400 Hz: the predicted remainder must agree within 1 mm (maximum deviation over channels and query times). Before
conditioning was brought to a fixed observation rate, each sample counted as an independent observation and the
400 Hz prefix was followed like one with a four times smaller observation variance.
"""

from __future__ import annotations

import numpy as np
import pytest

from robot_station.prediction import OnlineConfig, OnlinePredictor, PrompPredictor, TaskLibrary
from robot_station.prediction.observation_rate import at_observation_rate, conditioned_mask
from robot_station.prediction.synthetic import SyntheticTasks
from shared.errors import PredictionError

RATES_HZ = (50.0, 100.0, 200.0, 400.0)
T_CUT_S = 1.2  # a multiple of every rate's period: each prefix ends on the same instant
SPEED = 1.1


@pytest.fixture(scope="module")
def library() -> TaskLibrary:
    st = SyntheticTasks(n_tasks=3, n_channels=4)
    return TaskLibrary.fit(st.demos(6, np.random.default_rng(0)))


def _motion(rate_hz: float):
    st = SyntheticTasks(n_tasks=3, n_channels=4, rate_hz=rate_hz)
    return st.demo(1, np.random.default_rng(5), speed=SPEED, goal_offset=np.array([0.02, -0.015, 0.01, 0.0]))


def _query_s() -> np.ndarray:
    d = _motion(100.0)
    return d.t_s[d.t_s > T_CUT_S + 1e-9]


def test_the_same_motion_at_50_to_400_hz_predicts_the_same_remainder(library: TaskLibrary) -> None:
    pred = PrompPredictor(library)
    q = _query_s()
    out = {}
    for r in RATES_HZ:
        d = _motion(r)
        n = int(np.searchsorted(d.t_s, T_CUT_S + 1e-9))
        assert abs(d.t_s[n - 1] - T_CUT_S) < 1e-9
        out[r] = pred.predict(d.t_s[:n], d.values[:n], q)
    ref = out[100.0]
    for r, p in out.items():
        assert p.recognition.task == ref.recognition.task == "task1"
        dev_m = float(np.max(np.abs(p.mean - ref.mean)))
        assert dev_m < 1e-3, (r, dev_m)
    # the rates above 100 Hz hold the 100 Hz samples themselves: the same observations, the same answer
    for r in (200.0, 400.0):
        assert np.max(np.abs(out[r].mean - ref.mean)) < 1e-9


def test_the_online_predictor_conditions_one_sample_per_observation_period(library: TaskLibrary) -> None:
    q = _query_s()
    means = {}
    for r in (100.0, 200.0, 400.0):
        d = _motion(r)
        online = OnlinePredictor(library, OnlineConfig())
        online.reset(t_onset_s=0.0)
        for t, v in zip(d.t_s, d.values):
            if t > T_CUT_S + 1e-9:
                break
            online.add_sample(float(t), v)
        online.recognize()
        means[r] = np.stack([online.predict(float(t)).values for t in q[::10]])
    for r in (200.0, 400.0):
        assert np.max(np.abs(means[r] - means[100.0])) < 1e-3, r


def test_a_prefix_in_millimetres_is_novel_with_low_confidence_and_says_why(library: TaskLibrary) -> None:
    d = _motion(100.0)
    n = int(np.searchsorted(d.t_s, T_CUT_S + 1e-9))
    metres = library.recognize(d.t_s[:n], d.values[:n])
    assert not metres.is_novel and metres.novelty_reason == ""
    mm = library.recognize(d.t_s[:n], d.values[:n] * 1000.0)
    assert mm.is_novel
    assert mm.confidence < OnlineConfig().min_confidence
    assert "training ranges outside" in mm.novelty_reason and "units" in mm.novelty_reason
    assert any(c in mm.novelty_reason for c in library.channels)
    online = OnlinePredictor(library, OnlineConfig())
    online.reset(t_onset_s=0.0)
    for t, v in zip(d.t_s[:n], d.values[:n] * 1000.0):
        online.add_sample(float(t), v)
    online.recognize()
    p = online.predict(T_CUT_S + 0.5)
    assert not p.usable and p.confidence < OnlineConfig().min_confidence


def test_error_messages_print_plain_numbers(library: TaskLibrary) -> None:
    d = _motion(100.0)
    t = d.t_s[:20].copy()
    t[9] = t[8]
    with pytest.raises(PredictionError) as e:
        PrompPredictor(library).predict(t, d.values[:20], [2.0])
    assert "np.float64" not in str(e.value) and "t_s[8] = 0.08 s" in str(e.value)


def test_resampling_keeps_a_prefix_at_the_observation_rate_and_ends_on_the_newest_sample() -> None:
    t = np.arange(0, 121) / 100.0
    v = np.column_stack([np.sin(t), np.cos(t)])
    t2, v2 = at_observation_rate(t, v, 100.0)
    assert t2 is t and v2 is v
    t4 = np.arange(0, 483) / 400.0  # ends at 1.205 s, not on a 100 Hz multiple
    v4 = np.column_stack([np.sin(t4), np.cos(t4)])
    tg, vg = at_observation_rate(t4, v4, 100.0)
    assert tg[-1] == t4[-1] and np.allclose(np.diff(tg), 0.01) and tg[0] >= t4[0]
    assert np.allclose(vg, np.column_stack([np.sin(tg), np.cos(tg)]), atol=1e-5)


def test_conditioned_mask_keeps_every_sample_of_a_jittered_100_hz_stream_and_one_in_four_at_400_hz() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(200) / 100.0 + rng.uniform(-0.0019, 0.0079, 200)  # up to 1.9 ms early, 7.9 ms late
    t[0] = 0.0
    assert conditioned_mask(np.sort(t), 100.0).all()
    m = conditioned_mask(np.arange(400) / 400.0, 100.0)
    assert m.sum() == 100 and np.array_equal(np.flatnonzero(m), np.arange(0, 400, 4))
