"""Choosing the fixed playout latency L from measured capture-to-arrival delays."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from operator_station.playout_latency import PlayoutLatencyConfig, PlayoutLatencySelector, choose_playout_latency
from shared.errors import ConfigError

MS = 1_000_000


def test_constant_delay_gives_delay_plus_margins_rounded_up():
    """Analytic case: no jitter, so L = d + offset margin + scheduling margin, rounded up to 10 ms."""
    cfg = PlayoutLatencyConfig(offset_sigmas=3.0, scheduling_margin_ns=5 * MS, rounding_ns=10 * MS)
    d = np.full(100, 751 * MS)
    c = choose_playout_latency(d, theta_std_ns=2 * MS, cfg=cfg)
    assert c.deterministic_ns == 751 * MS
    assert c.jitter_margin_ns == 0
    assert c.offset_margin_ns == 6 * MS
    assert c.latency_ns == 770 * MS  # 751 + 6 + 5 = 762 -> 770


@settings(max_examples=200, deadline=None)
@given(
    delays=st.lists(st.integers(min_value=0, max_value=5_000), min_size=2, max_size=300),
    theta_std_ms=st.integers(min_value=0, max_value=50),
    rounding_ms=st.sampled_from([1, 5, 10, 20]),
)
def test_latency_covers_the_quantile_and_is_rounded(delays, theta_std_ms, rounding_ms):
    cfg = PlayoutLatencyConfig(rounding_ns=rounding_ms * MS, max_latency_ns=60_000 * MS)
    d = np.asarray(delays, dtype=np.int64) * MS
    c = choose_playout_latency(d, theta_std_ms * MS, cfg)
    assert c.latency_ns % (rounding_ms * MS) == 0
    assert c.latency_ns >= np.quantile(d, cfg.quantile) + cfg.offset_sigmas * theta_std_ms * MS
    assert c.latency_ns - rounding_ms * MS < (
        c.deterministic_ns + c.jitter_margin_ns + c.offset_margin_ns + c.scheduling_margin_ns
    )


def test_normal_backward_jitter_keeps_late_frames_under_one_percent():
    """The issue's return path, Normal(750 ms, 30 ms): L chosen from 5 s of 30 Hz frames leaves < 1 % of fresh
    frames late (estimated on 200 000 independent draws; the analytic tail at L is far smaller)."""
    rng = np.random.default_rng(12)
    cfg = PlayoutLatencyConfig()
    sel = PlayoutLatencySelector(cfg)
    t_capture = 0
    choice = None
    for k in range(150):
        t_capture = k * 33_333_333
        d = int(rng.normal(750, 30) * MS)
        choice = sel.observe(t_arrival_ns=t_capture + 2_000 * MS + d, t_capture_ns=t_capture, theta_ns=2_000 * MS,
                             theta_std_ns=1 * MS, converged=True) or choice
    assert choice is not None
    fresh = rng.normal(750, 30, size=200_000) * MS
    late_rate = float(np.mean(fresh > choice.latency_ns))
    assert late_rate < 0.01
    assert 800 * MS < choice.latency_ns < 1_000 * MS  # not absurdly large either


def test_not_chosen_before_convergence_and_enough_samples():
    cfg = PlayoutLatencyConfig(min_samples=10, min_duration_ns=300 * MS, warmup_ns=0)
    sel = PlayoutLatencySelector(cfg)
    for k in range(50):  # unconverged frames are not measured
        assert sel.observe(t_arrival_ns=k * 33 * MS + 100 * MS, t_capture_ns=k * 33 * MS, theta_ns=0,
                           theta_std_ns=0, converged=False) is None
    assert sel.n_samples == 0 and sel.choice is None
    made = []
    for k in range(20):
        c = sel.observe(t_arrival_ns=k * 33 * MS + 100 * MS, t_capture_ns=k * 33 * MS, theta_ns=0,
                        theta_std_ns=0, converged=True)
        if c is not None:
            made.append(k)
    assert made == [10]  # 10 samples reached at k = 9 but only 297 ms spanned; 330 ms at k = 10
    assert sel.choice is not None and sel.choice.latency_ns == 110 * MS
    # once chosen, L stays: a much larger delay later does not change it, but recommend() sees it
    for k in range(20, 2000):
        sel.observe(t_arrival_ns=k * 33 * MS + 900 * MS, t_capture_ns=k * 33 * MS, theta_ns=0, theta_std_ns=0,
                    converged=True)
    assert sel.choice.latency_ns == 110 * MS
    rec = sel.recommend()
    assert rec is not None and rec.latency_ns >= 900 * MS


def test_fixed_latency_from_configuration():
    sel = PlayoutLatencySelector(PlayoutLatencyConfig(fixed_latency_ns=800 * MS))
    assert sel.observe(t_arrival_ns=5, t_capture_ns=0, theta_ns=0, theta_std_ns=0, converged=False) is None
    c = sel.observe(t_arrival_ns=5, t_capture_ns=0, theta_ns=0, theta_std_ns=0, converged=True)
    assert c is not None and c.fixed and c.latency_ns == 800 * MS


def test_a_late_first_frame_during_warm_up_does_not_set_the_latency():
    """The first converged frames of a starting camera can be seconds late; they are not measured."""
    cfg = PlayoutLatencyConfig(min_samples=10, min_duration_ns=0, warmup_ns=500 * MS)
    sel = PlayoutLatencySelector(cfg)
    for k in range(40):
        d = 2_500 * MS if k == 0 else 20 * MS
        sel.observe(t_arrival_ns=k * 33 * MS + d, t_capture_ns=k * 33 * MS, theta_ns=0, theta_std_ns=0,
                    converged=True)
    assert sel.choice is not None and sel.choice.latency_ns == 30 * MS  # 20 + 5 -> 30
    assert sel.delays_ns().max() == 20 * MS
    # the same stream without warm-up: the outlier is the maximum and sets L
    sel0 = PlayoutLatencySelector(PlayoutLatencyConfig(min_samples=10, min_duration_ns=0, warmup_ns=0))
    for k in range(40):
        d = 2_500 * MS if k == 0 else 20 * MS
        sel0.observe(t_arrival_ns=k * 33 * MS + d, t_capture_ns=k * 33 * MS, theta_ns=0, theta_std_ns=0,
                     converged=True)
    assert sel0.choice is not None and sel0.choice.latency_ns > 2_500 * MS


@pytest.mark.parametrize(
    "kwargs",
    [{"quantile": 0.0}, {"warmup_ns": -1}, {"quantile": 1.5}, {"jitter_scale": 0.5}, {"rounding_ns": 0}, {"min_samples": 1},
     {"min_latency_ns": 5, "max_latency_ns": 1}, {"fixed_latency_ns": -1}, {"offset_sigmas": float("nan")}],
)
def test_config_rejects_bad_values(kwargs):
    with pytest.raises(ConfigError):
        PlayoutLatencyConfig(**kwargs)
