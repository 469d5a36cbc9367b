"""Watchdog timing, the category-2 stop ramp and the smooth resume (pure, no robot needed)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_station.watchdog import CommandWatchdog, ResumeBlend, StopRamp, WatchdogConfig, channel_groups
from shared.channels import CHANNEL_INDEX, N_CHANNELS
from shared.delay_profiles import load_profile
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


def _paper_stream(seed: int, duration_s: float, *, offset_ms: float = 0.0, outage: tuple[float, float] | None = None):
    """(t_operator_ns, t_arrival_ns) of 100 Hz commands through the paper profile's forward delays (seeded),
    sorted by arrival; commands sent during ``outage`` = (start_s, end_s) are lost."""
    prof = load_profile("paper")
    rng = np.random.default_rng(seed)
    n = int(duration_s * 100)
    t_op = 10**12 + np.arange(n, dtype=np.int64) * 10 * MS
    d_ms = prof.forward.delay.sample_ms(rng, n)
    t_arr = t_op + ((d_ms + offset_ms) * MS).astype(np.int64)
    keep = np.ones(n, bool)
    if outage is not None:
        s = (t_op - t_op[0]) * 1e-9
        keep = ~((s >= outage[0]) & (s < outage[1]))
    order = np.argsort(t_arr[keep], kind="stable")
    return t_op[keep][order], t_arr[keep][order]


def _run(wd: CommandWatchdog, t_op, t_arr, t_end_ns: int, tick_ns: int = 10 * MS) -> list[int]:
    """Feed arrivals into the watchdog as a 100 Hz loop would (all arrivals up to each tick, then check);
    returns the tick times at which it fired."""
    fired, i = [], 0
    for now in range(int(t_arr[0]), t_end_ns, tick_ns):
        while i < len(t_arr) and t_arr[i] <= now:
            wd.on_arrival(int(t_op[i]), int(t_arr[i]))
            i += 1
        if wd.check(now):
            fired.append(now)
    return fired


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_paper_profile_jitter_never_trips_the_default_timeout(seed):
    """Ten minutes of the paper's Normal(750, 100) ms forward delays (reordering, any clock offset): no trip with
    the default 200 ms timeout (the earlier minimum-delay rule tripped ~100 times a minute here)."""
    t_op, t_arr = _paper_stream(seed, 600.0, offset_ms=-3.7e6)
    wd = CommandWatchdog(WatchdogConfig())
    assert _run(wd, t_op, t_arr, int(t_arr[-1])) == [] and wd.trips == 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_an_outage_trips_within_timeout_plus_period_of_the_last_arrival(seed):
    """Commands sent between 20 s and 22 s are lost: the watchdog fires between ``period + timeout`` and
    ``period + timeout + one tick`` after the last arrival before the gap, exactly once, and clears with the
    first new arrival."""
    t_op, t_arr = _paper_stream(seed, 30.0, outage=(20.0, 22.0))
    cfg = WatchdogConfig(timeout_ms=200.0)
    wd = CommandWatchdog(cfg)
    fired = _run(wd, t_op, t_arr, int(t_arr[-1]))
    assert wd.trips == 1 and fired
    gaps = np.diff(t_arr)
    k = int(np.argmax(gaps))  # the outage's gap: the last arrival before it is t_arr[k]
    assert gaps[k] > 1.5e9
    delay = fired[0] - t_arr[k]
    assert 210 * MS < delay <= 220 * MS, delay / MS
    assert fired[-1] < t_arr[k + 1]  # clears at the first arrival after the gap


def test_the_rule_is_last_new_arrival_plus_period_plus_timeout():
    """Analytic case: constant delay, then silence; out-of-order and repeated arrivals."""
    wd = CommandWatchdog(WatchdogConfig(timeout_ms=200.0))
    d = 750 * MS  # constant part of the delay: irrelevant to the rule
    for k in range(100):
        wd.on_arrival(k * 10 * MS, k * 10 * MS + d)
    last = 99 * 10 * MS + d
    assert wd.last_arrival_ns == last and wd.period_ns() == 10 * MS
    assert wd.expected_next_arrival_ns() == last + 10 * MS
    assert not wd.check(last + 209 * MS)
    assert wd.check(last + 211 * MS)
    assert wd.trips == 1
    assert wd.check(last + 500 * MS) and wd.trips == 1  # one trip, counted once
    # a repeat of a command already seen (a duplicate or a replay) is not a sign of life
    wd.on_arrival(50 * 10 * MS, last + 600 * MS)
    assert wd.check(last + 601 * MS)
    # an old but new-to-us command is: the link is alive (whatever its delay)
    wd.on_arrival(-5 * 10 * MS, last + 700 * MS)
    assert not wd.check(last + 701 * MS)


def test_a_step_in_the_operator_clock_is_not_a_fault():
    """The operator's clock jumps ~3 s back: timestamps now precede those already held, arrivals go on (the step
    is not a whole number of periods, as on a real host, so no new stamp equals an old one)."""
    wd = CommandWatchdog(WatchdogConfig(timeout_ms=200.0))
    for k in range(400):
        t_op = k * 10 * MS - (3000 * MS + 123_457 if k >= 200 else 0)
        t_arr = k * 10 * MS + 750 * MS
        wd.on_arrival(t_op, t_arr)
        assert not wd.check(t_arr + 5 * MS)
    assert wd.trips == 0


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
