"""Temporal alignment of the training demos (robot_station.prediction.alignment) and the aligned ProMP fit."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_station.prediction.alignment import aligned_phases, dtw_path
from robot_station.prediction.config import PrompConfig
from robot_station.prediction.promp import fit_task_promp
from robot_station.prediction.synthetic import minimum_jerk
from shared.errors import ConfigError


def _path_cost(x, tmpl, path, stay):
    cost = float(np.abs(x - tmpl[path]).sum())
    return cost + stay * int(np.count_nonzero(np.diff(path) == 0))


def _all_paths(n, g):
    """Every path 0 = j_0 <= ... <= j_{n-1} = g - 1 with steps in {0, 1, 2} (exhaustive enumeration)."""
    for steps in itertools.product((0, 1, 2), repeat=n - 1):
        path = np.concatenate([[0], np.cumsum(steps)])
        if path[-1] == g - 1:
            yield path


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(2, 7),
    g=st.integers(1, 8),
    stay=st.sampled_from([0.0, 0.3, 2.0]),
    seed=st.integers(0, 10_000),
)
def test_dtw_path_is_the_cheapest_of_all_paths(n, g, stay, seed):
    """The dynamic programme against exhaustive enumeration of every admissible path."""
    if g > 2 * n - 1:
        return
    rng = np.random.default_rng(seed)
    x, tmpl = rng.normal(size=(n, 2)), rng.normal(size=(g, 2))
    path = dtw_path(x, tmpl, stay_penalty=stay)
    assert path[0] == 0 and path[-1] == g - 1
    assert set(np.diff(path).tolist()) <= {0, 1, 2}
    best = min(_path_cost(x, tmpl, p, stay) for p in _all_paths(n, g))
    assert _path_cost(x, tmpl, path, stay) == pytest.approx(best, abs=1e-9)


def test_dtw_path_rejects_a_template_too_long_for_the_sequence():
    with pytest.raises(ValueError, match="too long"):
        dtw_path(np.zeros((3, 1)), np.zeros((6, 1)))


def _two_step_demo(t_first_s: float, t_second_s: float, rate_hz: float = 100.0):
    """Two minimum-jerk steps (0 -> 1 over t_first_s, then 1 -> 0.4 over t_second_s) on two channels; the
    steps' durations differ per demo, their shapes do not: the timing is all there is to align."""
    t = np.arange(0.0, t_first_s + t_second_s + 1e-9, 1.0 / rate_hz)
    y = minimum_jerk(t / t_first_s) - 0.6 * minimum_jerk((t - t_first_s) / t_second_s)
    return t, np.stack([y, 0.5 * y], axis=1)


DEMO_TIMES = [(1.0, 2.0), (1.6, 1.4), (1.3, 1.7), (0.9, 2.2), (1.5, 1.5)]


def test_alignment_maps_the_same_event_of_every_demo_to_the_same_phase():
    """The middle of the first step happens at t_first / 2 in each demo, the middle of the second at
    t_first + t_second / 2: after alignment every demo reaches each at (nearly) one canonical phase; linearly
    normalised they reach them at t / T, which scatters."""
    demos = [_two_step_demo(a, b) for a, b in DEMO_TIMES]
    z = np.linspace(0.0, 1.0, 301)
    tau = aligned_phases(demos, z, iterations=2)
    for event in (lambda a, b: 0.5 * a, lambda a, b: a + 0.5 * b):
        z_event = np.array([np.interp(event(a, b), tau_i, z) for (a, b), tau_i in zip(DEMO_TIMES, tau)])
        z_linear = np.array([event(a, b) / (a + b) for a, b in DEMO_TIMES])
        assert np.ptp(z_event) < 0.03
        assert np.ptp(z_linear) > 0.1
    # the canonical phase is time-like: the demos' mean relative time at phase z is z
    t_end = np.array([a + b for a, b in DEMO_TIMES])
    np.testing.assert_allclose((tau / t_end[:, None]).mean(axis=0), z, atol=1e-6)
    assert np.all(np.diff(tau, axis=1) >= -1e-12)
    np.testing.assert_allclose(tau[:, 0], 0.0, atol=1e-9)
    np.testing.assert_allclose(tau[:, -1], t_end, atol=1e-9)


def test_aligned_prior_carries_less_timing_variance_than_the_linear_one():
    """Demos that differ only in timing: the aligned ProMP's prior std is far smaller than the linearly
    normalised one's, and its mean stays a trajectory of the demos' shape (from 0 up to 1 and back to 0.4)."""
    demos = [_two_step_demo(a, b) for a, b in DEMO_TIMES]
    plain = fit_task_promp("t", demos, PrompConfig(cov_reg=1e-8))
    aligned = fit_task_promp("t", demos, PrompConfig(cov_reg=1e-8, align_demos=True, align_iterations=2))
    z = np.linspace(0.0, 1.0, 200)
    assert aligned.std(z)[:, 0].mean() < 0.3 * plain.std(z)[:, 0].mean()
    mean = aligned.mean(z)[:, 0]
    assert mean.max() == pytest.approx(1.0, abs=0.03)
    assert mean[0] == pytest.approx(0.0, abs=0.02) and mean[-1] == pytest.approx(0.4, abs=0.02)


def test_no_iterations_or_one_demo_is_the_linear_normalisation():
    demos = [_two_step_demo(a, b) for a, b in DEMO_TIMES[:2]]
    z = np.linspace(0.0, 1.0, 11)
    t_end = np.array([3.0, 3.0])
    np.testing.assert_allclose(aligned_phases(demos, z, iterations=0), t_end[:, None] * z[None, :])
    np.testing.assert_allclose(aligned_phases(demos[:1], z), 3.0 * z[None, :])


def test_alignment_config_is_validated():
    with pytest.raises(ConfigError, match="align_step_s"):
        PrompConfig(align_step_s=0.0)
    with pytest.raises(ConfigError, match="align_iterations"):
        PrompConfig(align_iterations=0)
