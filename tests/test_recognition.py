"""Recognition (eq. 8) jointly with the speed, its calibrated confidence and the novelty signal."""

from __future__ import annotations

import numpy as np
import pytest

from robot_station.prediction import TaskLibrary
from robot_station.prediction.synthetic import SyntheticTasks


@pytest.fixture(scope="module")
def setup():
    st = SyntheticTasks(n_tasks=3, n_channels=4, duration_s=3.0)
    lib = TaskLibrary.fit(st.demos(8, np.random.default_rng(10)))
    return st, lib


@pytest.mark.parametrize("task,speed", [(0, 0.7), (1, 1.0), (2, 1.6), (1, 1.3)])
def test_recognises_a_time_scaled_demo_with_the_right_speed(setup, task, speed):
    st, lib = setup
    d = st.demo(task, np.random.default_rng(20 + task), speed=speed)
    n = int(0.3 * d.n_samples)
    rec = lib.recognize(d.t_s[:n], d.values[:n])
    assert rec.task == st.task_names[task]
    # the speed is relative to the task's mean demo; the duration is what a test can check independently
    assert rec.duration_s == pytest.approx(d.duration_s, rel=0.05)
    assert rec.alpha == pytest.approx(lib.task(rec.task).duration_s / d.duration_s, rel=0.05)
    assert rec.confidence > 0.9 and not rec.is_novel
    assert sum(rec.probabilities.values()) == pytest.approx(1.0)


def test_held_out_demos_are_rarely_novel_and_an_unseen_task_is(setup):
    st, lib = setup
    rng = np.random.default_rng(30)
    flags = []
    for k in range(3):
        for _ in range(5):
            d = st.demo(k, rng, speed=float(rng.uniform(0.8, 1.25)))
            n = int(0.5 * d.n_samples)
            flags.append(lib.recognize(d.t_s[:n], d.values[:n]).is_novel)
    assert np.mean(flags) <= 0.2
    other = SyntheticTasks(n_tasks=1, n_channels=4, duration_s=3.0, seed=99, goal_spread=0.6)
    d = other.demo(0, rng)
    n = int(0.5 * d.n_samples)
    rec = lib.recognize(d.t_s[:n], d.values[:n])
    assert rec.is_novel and rec.novelty > 1.0


def test_calibration_is_recorded(setup):
    _, lib = setup
    cal = lib.calibration
    assert cal is not None and cal.n_heldout == 24
    assert all(t > 0 for t in cal.temperatures) and all(np.isfinite(th) for th in cal.thresholds)
    assert list(cal.phases) == sorted(cal.phases)


def test_a_novel_motion_is_not_usable_unless_the_station_opts_out(setup):
    from robot_station.prediction import OnlineConfig, OnlinePredictor

    _, lib = setup
    other = SyntheticTasks(n_tasks=1, n_channels=4, duration_s=3.0, seed=99, goal_spread=0.6)
    d = other.demo(0, np.random.default_rng(31))
    for fallback in (True, False):
        op = OnlinePredictor(lib, OnlineConfig(recognize_after_s=1.5, novelty_fallback=fallback, min_confidence=0.0))
        for i in range(160):
            op.add_sample(d.t_s[i], d.values[i])
        p = op.predict(d.t_s[159] + 1.0)
        assert p.is_recognized and p.novelty >= 1.0
        assert p.usable is (not fallback)
