"""Watchdog timing, the category-2 stop ramp and the smooth resume (pure, no robot needed)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_station.watchdog import CommandWatchdog, ResumeBlend, StopRamp, WatchdogConfig, channel_groups
from shared.channels import CHANNEL_INDEX, N_CHANNELS
from shared.errors import ConfigError

MS = 1_000_000


@settings(max_examples=30, deadline=None)
@given(delay_ms=st.floats(0.0, 3000.0), offset_ms=st.floats(-1e6, 1e6), jitter_ms=st.floats(0.0, 100.0),
       seed=st.integers(0, 2**16))  # fmt: skip
def test_a_long_steady_delay_never_trips_the_watchdog(delay_ms, offset_ms, jitter_ms, seed):
    """Constant delay (and clock offset) of any size with jitter below the timeout: never a fault."""
    rng = np.random.default_rng(seed)
    wd = CommandWatchdog(WatchdogConfig(timeout_ms=200.0))
    t_op = 10**12
    arrivals = []
    for k in range(300):
        t = t_op + k * 10 * MS
        arrivals.append((t, int(t + (offset_ms + delay_ms + rng.uniform(0, jitter_ms)) * MS)))
    arrivals.sort(key=lambda a: a[1])
    now_checks = []
    for t, ta in arrivals:
        wd.on_arrival(t, ta)
        now_checks.append(wd.check(ta + 5 * MS))
    assert not any(now_checks) and wd.trips == 0


def test_a_gap_trips_the_watchdog_timeout_after_the_expected_arrival():
    wd = CommandWatchdog(WatchdogConfig(timeout_ms=200.0))
    d = 750 * MS  # constant part of the delay
    for k in range(100):
        wd.on_arrival(k * 10 * MS, k * 10 * MS + d)
    expected = 100 * 10 * MS + d  # the next command (k = 100) is due then
    assert wd.expected_next_arrival_ns() == expected
    assert not wd.check(expected + 199 * MS)
    assert wd.check(expected + 201 * MS)
    assert wd.trips == 1
    assert wd.check(expected + 500 * MS) and wd.trips == 1  # one trip, counted once
    # the stream comes back: the operator kept sampling, so the command arriving now was sampled d ago
    t_back = expected + 600 * MS
    wd.on_arrival(t_back - d, t_back)
    assert not wd.check(t_back + 1 * MS)


def test_no_command_yet_is_not_a_fault():
    wd = CommandWatchdog()
    assert wd.expected_next_arrival_ns() is None and not wd.check(10**15)


def test_config_validation_names_the_field():
    with pytest.raises(ConfigError, match="timeout_ms"):
        WatchdogConfig(timeout_ms=1.0)


@settings(max_examples=40, deadline=None)
@given(v=st.lists(st.floats(-3.0, 3.0), min_size=N_CHANNELS, max_size=N_CHANNELS))
def test_stop_ramp_decelerates_within_bounds_to_a_standstill(v):
    cfg = WatchdogConfig()
    dt = 0.01
    ramp = StopRamp(np.zeros(N_CHANNELS), np.array(v), cfg)
    refs = [ramp.reference.copy()]
    for _ in range(500):
        refs.append(ramp.step(dt))
        if ramp.stopped:
            break
    assert ramp.stopped
    r = np.array(refs)
    vel = np.diff(r, axis=0) / dt  # mean velocity over each tick
    acc = np.diff(vel, axis=0) / dt
    linear = np.array([CHANNEL_INDEX[n] for n in CHANNEL_INDEX if n.startswith(("com", "waist", "l_hand", "r_hand"))])
    for g in channel_groups():
        bound = cfg.max_linear_decel_m_s2 if g[0] in linear else cfg.max_angular_decel_rad_s2
        assert np.all(np.linalg.norm(acc[:, g], axis=1) <= bound * (1 + 1e-6) + 1e-9)
    # after the stop the reference is held exactly
    held = ramp.reference.copy()
    for _ in range(10):
        np.testing.assert_array_equal(ramp.step(dt), held)


def test_stop_distance_matches_constant_deceleration():
    """One channel at v0 with deceleration a travels v0^2 / (2 a) (trapezoidal integration is exact here)."""
    cfg = WatchdogConfig(max_linear_decel_m_s2=2.0)
    v = np.zeros(N_CHANNELS)
    i = CHANNEL_INDEX["waist_z"]
    v[i] = 0.5
    ramp = StopRamp(np.zeros(N_CHANNELS), v, cfg)
    while not ramp.stopped:
        ramp.step(0.01)
    assert ramp.reference[i] == pytest.approx(0.5**2 / (2 * 2.0), rel=1e-9)


def test_resume_blend_is_continuous_and_ends_on_the_live_command():
    held = np.zeros(N_CHANNELS)
    live = np.ones(N_CHANNELS)
    b = ResumeBlend(held, t_start_ns=0, duration_s=0.5)
    np.testing.assert_allclose(b.apply(live, 0), held)
    w = [b.weight(k * 10 * MS) for k in range(60)]
    assert all(x <= y for x, y in zip(w, w[1:])) and w[-1] == 1.0
    assert max(np.diff(w)) < 0.05  # at most 5 % of the gap per 10 ms tick (min-jerk peak slope 1.875 / 50)
    assert b.done(500 * MS) and not b.done(499 * MS)
    np.testing.assert_allclose(b.apply(live, 600 * MS), live)
