"""Clock offset estimation: the four-timestamp math against analytic cases, and the estimator on simulated
exchanges (seeded) of the three benchmark profiles, with drift, outliers, steps and reordering."""

from __future__ import annotations

from typing import Callable

import numpy as np
import pytest
from hypothesis import given, strategies as st

from shared.clock_sync import (
    ClockSample,
    ClockSyncConfig,
    OffsetEstimator,
    offset_and_delay_ns,
    sample_from_timestamps,
)
from shared.errors import ClockError, ConfigError

MS = 1e6
Draw = Callable[[np.random.Generator], float]


def simulate(
    backward: Draw,
    forward: Draw,
    *,
    seed: int,
    duration_s: float = 60.0,
    rate_hz: float = 20.0,
    theta0_ns: float = 3.2e9,
    drift_ppm: float = 50.0,
    step: tuple[float, float] | None = None,
    config: ClockSyncConfig | None = None,
    commands_hz: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, OffsetEstimator]:
    """Exchanges between a robot clock (= true time) and an operator clock theta(t) ahead of it.

    The ping travels robot -> operator (``backward`` delay [ns]), the pong operator -> robot (``forward``).
    With ``commands_hz`` > 0, operator commands (forward delays too) also feed the estimator's one-way path.
    Returns (t_s, error_ns) of the estimate evaluated at each pong's arrival, and the estimator.
    """
    rng = np.random.default_rng(seed)
    est = OffsetEstimator(config)

    def theta(t_ns: float) -> float:
        v = theta0_ns + drift_ppm * 1e-6 * t_ns
        if step is not None and t_ns >= step[0] * 1e9:
            v += step[1] * 1e9
        return v

    ts, errs = [], []
    next_cmd = 0.0
    for k in range(int(duration_s * rate_hz)):
        t1 = k / rate_hz * 1e9
        while commands_hz > 0 and next_cmd <= t1:
            t_arr = next_cmd + forward(rng)
            est.add_forward_one_way(int(t_arr), t_arr - (next_cmd + theta(next_cmd)))
            next_cmd += 1e9 / commands_hz
        t2_true = t1 + backward(rng)
        t3_true = t2_true + 30_000.0  # operator answers in 30 us
        t4 = t3_true + forward(rng)
        s = sample_from_timestamps(
            int(t1), int(t2_true + theta(t2_true)), int(t3_true + theta(t3_true)), int(t4)
        )
        est.add(s)
        if not est.has_estimate():
            continue
        e = est.estimate(int(t4))
        ts.append(t4 * 1e-9)
        errs.append(e.theta_ns - theta(t4))
    return np.array(ts), np.array(errs), est


PAPER = (lambda r: 750 * MS, lambda r: r.normal(750 * MS, 100 * MS))  # backward constant, forward Normal
QUEUEING = (lambda r: 750 * MS + r.exponential(20 * MS), lambda r: 750 * MS + r.exponential(20 * MS))
LOOPBACK = (lambda r: 0.15 * MS + r.exponential(0.05 * MS), lambda r: 0.15 * MS + r.exponential(0.05 * MS))


def converged_after(t: np.ndarray, err_ms: np.ndarray, bound_ms: float) -> float:
    bad = np.flatnonzero(np.abs(err_ms) >= bound_ms)
    return float(t[bad[-1] + 1]) if bad.size else float(t[0])


# ---------------------------------------------------------------------------------------------- math
@given(
    theta=st.integers(-10**12, 10**12),
    b=st.integers(0, 5 * 10**9),
    f=st.integers(0, 5 * 10**9),
    proc=st.integers(0, 10**7),
    t1=st.integers(0, 10**15),
)
def test_four_timestamps_give_theta_plus_half_the_asymmetry(theta: int, b: int, f: int, proc: int, t1: int) -> None:
    t2 = t1 + b + theta
    t3 = t2 + proc
    t4 = t1 + b + proc + f
    offset, rtt = offset_and_delay_ns(t1, t2, t3, t4)
    assert offset == pytest.approx(theta + (b - f) / 2, abs=0.5)
    assert rtt == b + f


def test_sign_convention_operator_ahead_is_positive() -> None:
    # operator clock 3.2 s ahead of the robot's, symmetric 10 ms delays
    s = sample_from_timestamps(0, 10 * 10**6 + 3_200_000_000, 10 * 10**6 + 3_200_000_000, 20 * 10**6)
    assert s.offset_ns == pytest.approx(3.2e9)


def test_inconsistent_timestamps_raise() -> None:
    with pytest.raises(ClockError):
        sample_from_timestamps(100, 0, 0, 50)
    with pytest.raises(ClockError, match="negative round trip"):
        sample_from_timestamps(0, 0, 10**9, 100)


def test_mean_delay_asymmetry_is_unobservable() -> None:
    # backward 50 ms, forward 750 ms, no jitter: every two-way estimate is off by (b - f) / 2 = -350 ms
    _, err, _ = simulate(lambda r: 50 * MS, lambda r: 750 * MS, seed=0, duration_s=20.0, drift_ppm=0.0)
    assert err[-1] == pytest.approx(-350 * MS, abs=0.01 * MS)


# ---------------------------------------------------------------------------------------------- profiles
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_paper_profile_targets(seed: int) -> None:
    t, err, est = simulate(*PAPER, seed=seed)
    e = err[t >= 15.0] / MS
    assert abs(e.mean()) < 2.0 * 2  # the bench target is 2 ms; one 60 s run has sd ~1.5 ms of mean error
    assert np.percentile(np.abs(e), 95) < 10.0
    assert converged_after(t, err / MS, 20.0) < 15.0
    assert est.steps_detected == 0


def test_paper_profile_mean_is_unbiased_over_seeds() -> None:
    means = [simulate(*PAPER, seed=s, duration_s=20.0)[1][-100:].mean() / MS for s in range(10, 16)]
    assert abs(np.mean(means)) < 2.0


def test_min_delay_filter_would_be_biased_on_the_paper_profile() -> None:
    """Why the estimator is not a minimum-delay filter (NETWORK.md: about -104 ms on windows of 32)."""
    rng = np.random.default_rng(5)
    b, f = 750 * MS, rng.normal(750 * MS, 100 * MS, (2000, 32))
    err_min_delay = ((b - f) / 2)[np.arange(2000), np.argmin(b + f, axis=1)]
    assert err_min_delay.mean() / MS == pytest.approx(104.0, abs=5.0)  # magnitude as documented
    _, err, _ = simulate(*PAPER, seed=5, duration_s=30.0)
    assert abs(err[-1]) / MS < 10.0


@pytest.mark.parametrize("seed", [0, 1])
def test_queueing_profile_targets(seed: int) -> None:
    t, err, _ = simulate(*QUEUEING, seed=seed)
    e = err[t >= 15.0] / MS
    assert np.percentile(np.abs(e), 95) < 5.0
    assert converged_after(t, err / MS, 10.0) < 15.0


def test_loopback_targets_and_drift_tracked() -> None:
    t, err, est = simulate(*LOOPBACK, seed=0, duration_s=60.0)
    e = err[t >= 15.0] / MS
    assert np.percentile(np.abs(e), 95) < 0.5
    assert converged_after(t, err / MS, 1.0) < 15.0
    assert est.estimate().drift_ppm == pytest.approx(50.0, abs=1.0)


def test_outliers_barely_move_the_estimate() -> None:
    spikes = lambda r: 0.15 * MS + (30 * MS if r.random() < 0.05 else 0.0)  # noqa: E731
    t, err, _ = simulate(spikes, lambda r: 0.15 * MS + r.exponential(0.02 * MS), seed=3, duration_s=30.0)
    # a plain mean would be off by 0.05 * 30 / 2 = 0.75 ms
    assert np.percentile(np.abs(err[t >= 10.0]), 95) / MS < 0.1


def test_uncertainty_is_of_the_right_size() -> None:
    t, err, _ = simulate(*QUEUEING, seed=7, duration_s=60.0)
    est = OffsetEstimator()
    rng = np.random.default_rng(7)
    # re-run to collect the std next to each error
    stds = []
    for k in range(1200):
        t1 = k * 5e7
        b, f = QUEUEING[0](rng), QUEUEING[1](rng)
        est.add(sample_from_timestamps(int(t1), int(t1 + b + 1e9), int(t1 + b + 1e9), int(t1 + b + f)))
        if est.has_estimate():
            stds.append(est.estimate().theta_std_ns)
    s = np.array(stds)
    assert np.all(np.diff(s[100:]) < 0.2 * MS)  # no jumps once settled
    # the error stays within a few reported standard deviations
    assert np.mean(np.abs(err[200:]) < 3 * s[200:]) > 0.9


# ---------------------------------------------------------------------------------------------- steps, order
@pytest.mark.parametrize("delta_s", [0.5, -0.25, 0.1])
def test_a_clock_step_is_detected_and_reconverges(delta_s: float) -> None:
    t, err, est = simulate(*PAPER, seed=11, duration_s=60.0, step=(30.0, delta_s))
    assert est.steps_detected == 1
    after = t >= 30.0
    assert converged_after(t[after], err[after] / MS, 20.0) - 30.0 < 15.0


def test_small_step_on_a_quiet_path_is_detected_quickly() -> None:
    t, err, est = simulate(*LOOPBACK, seed=2, duration_s=40.0, step=(20.0, 0.005))
    assert est.steps_detected == 1
    after = t >= 20.0
    assert converged_after(t[after], err[after] / MS, 1.0) - 20.0 < 3.0


@pytest.mark.parametrize("seed", [20, 21])
def test_no_false_steps(seed: int) -> None:
    _, _, est = simulate(*PAPER, seed=seed, duration_s=60.0)
    assert est.steps_detected == 0
    _, _, est = simulate(*QUEUEING, seed=seed, duration_s=40.0)
    assert est.steps_detected == 0


def test_out_of_order_samples_are_kept_sorted() -> None:
    est = OffsetEstimator()
    rng = np.random.default_rng(0)
    times = rng.permutation(np.arange(100)) * 50_000_000
    for tt in times:
        est.add(ClockSample(int(tt), 1e9 + rng.normal(0, 1e5), 1_000_000))
    assert est.estimate(int(99 * 50_000_000)).theta_ns == pytest.approx(1e9, abs=1e5)


def test_no_estimate_before_min_samples() -> None:
    est = OffsetEstimator(ClockSyncConfig(min_samples=3, converged_min_samples=3))
    assert not est.has_estimate()
    with pytest.raises(ClockError, match="no clock estimate"):
        est.estimate()
    for k in range(3):
        est.add(ClockSample(k * 10**8, 5e6, 10**6))
    assert est.estimate().theta_ns == pytest.approx(5e6)


@pytest.mark.parametrize(
    "kwargs",
    [{"window_s": 0}, {"max_samples": 2}, {"min_samples": 0}, {"huber_k": -1}, {"drift_prior_ppm": 0},
     {"step_same_sign_fraction": 0.4}, {"step_window": 1}],
)
def test_config_is_validated(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        ClockSyncConfig(**kwargs)


def _stalling(base: Draw, seed: int) -> Draw:
    """``base`` plus scheduling stalls of a loaded machine: now and then, for a few consecutive exchanges, one
    side is held up by 20 to 300 ms (asymmetric, in bursts: what fooled a plain step detector)."""
    state = {"left": 0, "extra": 0.0}
    rng = np.random.default_rng(seed)

    def draw(r: np.random.Generator) -> float:
        if state["left"] == 0 and rng.random() < 0.01:
            state["left"], state["extra"] = int(rng.integers(3, 15)), float(rng.uniform(20, 300)) * MS
        if state["left"] > 0:
            state["left"] -= 1
            return base(r) + state["extra"] * rng.uniform(0.5, 1.0)
        return base(r)

    return draw


@pytest.mark.parametrize("profile, p95_ms", [(LOOPBACK, 0.5), (QUEUEING, 5.0), (PAPER, 10.0)])
def test_scheduling_stalls_are_neither_steps_nor_errors(profile: tuple[Draw, Draw], p95_ms: float) -> None:
    backward, forward = profile
    t, err, est = simulate(_stalling(backward, 1), forward, seed=4, duration_s=60.0)
    assert est.steps_detected == 0
    assert np.percentile(np.abs(err[t >= 15.0]), 95) / MS < p95_ms


def test_drift_comes_from_the_quiet_direction() -> None:
    """On the paper's profile the backward direction is constant: its one-way series gives the drift almost
    exactly (a fit of the offset samples alone would carry the forward jitter's 50 ms noise)."""
    _, _, est = simulate(*PAPER, seed=0, duration_s=60.0)
    assert est.estimate().drift_ppm == pytest.approx(50.0, abs=0.5)
    _, _, est = simulate(*PAPER, seed=0, duration_s=60.0, drift_ppm=-30.0)
    assert est.estimate().drift_ppm == pytest.approx(-30.0, abs=0.5)


def test_samples_without_one_way_times_still_fit_drift() -> None:
    est = OffsetEstimator()
    rng = np.random.default_rng(1)
    for k in range(1200):  # 60 s at 20 Hz, 50 ppm, 0.1 ms noise, no one-way information
        t = k * 50_000_000
        est.add(ClockSample(t, 1e9 + 50e-6 * t + rng.normal(0, 1e5), 1_000_000))
    assert est.estimate().drift_ppm == pytest.approx(50.0, abs=2.0)


@pytest.mark.parametrize("seed", [0, 1, 3])
def test_commands_as_forward_samples_tighten_the_paper_profile(seed: int) -> None:
    """100 Hz commands carry the forward jitter too: averaging it over them instead of the 20 Hz pongs
    leaves the paper profile's offset error well inside the 2 ms target."""
    t, err, est = simulate(*PAPER, seed=seed, duration_s=60.0, commands_hz=100.0)
    e = err[t >= 15.0] / MS
    assert abs(e.mean()) < 1.5 and np.percentile(np.abs(e), 95) < 4.0
    assert est.steps_detected == 0


def test_step_with_commands_in_flight_reconverges() -> None:
    t, err, est = simulate(*PAPER, seed=11, duration_s=60.0, step=(30.0, 0.5), commands_hz=100.0)
    assert est.steps_detected == 1
    after = t >= 30.0
    assert converged_after(t[after], err[after] / MS, 20.0) - 30.0 < 10.0
    assert np.all(np.abs(err[-100:]) / MS < 10.0)  # commands sent before the step do not linger


def _queue_building(base: Draw, start: int, n: int, peak_ms: float) -> Draw:
    """``base`` plus a queue that builds on one side for ``n`` exchanges from exchange ``start`` (a starved
    station answering later and later, up to ``peak_ms``), then drains at once: what a loaded operator host did
    to the robot's pongs for two seconds in the attack campaign."""
    state = {"k": 0}

    def draw(r: np.random.Generator) -> float:
        k = state["k"]
        state["k"] += 1
        extra = peak_ms * (k - start + 1) / n if start <= k < start + n else 0.0
        return base(r) + extra * MS

    return draw


@pytest.mark.parametrize("profile, n, peak_ms", [(LOOPBACK, 40, 400.0), (LOOPBACK, 80, 100.0), (PAPER, 40, 400.0)])
def test_a_queue_building_on_one_side_is_no_clock_step(profile: tuple[Draw, Draw], n: int, peak_ms: float) -> None:
    backward, forward = profile
    t, err, est = simulate(_queue_building(backward, 600, n, peak_ms), forward, seed=5, duration_s=60.0)
    assert est.steps_detected == 0
    assert np.percentile(np.abs(err[t >= 15.0]), 95) / MS < 10.0
