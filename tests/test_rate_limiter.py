"""Velocity / acceleration limiter: limits hold on any input, feasible references pass unchanged."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_station.rate_limiter import RateLimiter, RateLimits, default_rate_limits
from shared.channels import CHANNEL_NAMES, N_CHANNELS

DT = 0.01


def _limits() -> RateLimits:
    return RateLimits(("a", "b"), np.array([1.0, 2.0]), np.array([5.0, 10.0]))


@given(st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=2, max_size=200))
@settings(max_examples=150, deadline=None)
def test_limits_hold_for_any_reference(refs: list[tuple[float, float]]) -> None:
    lim = _limits()
    rl = RateLimiter(lim, DT, hands=())
    out = np.array([rl.step(np.array(r)) for r in refs])
    v = np.diff(out, axis=0) / DT
    assert np.all(np.abs(v) <= lim.v_max + 1e-9)
    a = np.diff(np.vstack([np.zeros((1, 2)), v]), axis=0) / DT
    assert np.all(np.abs(a) <= lim.a_max + 1e-6)


def test_feasible_reference_passes_unchanged() -> None:
    t = np.arange(0, 3, DT)
    tau = np.clip(t / 2.0, 0, 1)
    x = 0.3 * tau**3 * (10 - 15 * tau + 6 * tau**2)  # peak 0.28 m/s, peak accel 0.58 m/s^2
    refs = np.stack([x, 0.5 * x], axis=1)
    rl = RateLimiter(_limits(), DT, hands=())
    out = np.array([rl.step(r) for r in refs])
    np.testing.assert_allclose(out, refs, atol=1e-12)
    assert rl.n_limited == 0


def test_step_is_reached_with_bounded_overshoot_and_hand_speed_reported() -> None:
    lim = default_rate_limits(hand_v_m_s=1.0, hand_a_m_s2=5.0)
    rl = RateLimiter(lim, DT)
    start = np.zeros(N_CHANNELS)
    rl.step(start)
    goal = start.copy()
    i = CHANNEL_NAMES.index("r_hand_x")
    goal[i] = 0.4
    out = np.array([rl.step(goal) for _ in range(200)])
    x = out[:, i]
    assert abs(x[-1] - 0.4) < 1e-9
    assert np.max(x) <= 0.4 + 2e-3
    # analytic bang-bang time for 0.4 m with 5 m/s^2 and 1 m/s cap: accelerate to 0.2 s... about 0.6 s
    t_reach = (np.argmax(np.abs(x - 0.4) < 1e-3) + 1) * DT
    assert 0.55 <= t_reach <= 0.8
    assert 0.99 <= rl.max_hand_speed_m_s <= 1.0 + 1e-9
    assert rl.max_hand_accel_m_s2 <= 5.0 + 1e-6
