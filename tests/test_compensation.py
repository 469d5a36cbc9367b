"""Eq. 4 bookkeeping: horizon against hand-made delays; a theta error cancels in what the operator sees."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_station.compensation import compensation_timing, display_time_operator_ns, frame_stamp_operator_ns

MS = 1_000_000


def test_horizon_against_hand_made_delays() -> None:
    # operator clock = robot clock + 3.2 s; a command issued at operator time 10.000 s took 740 ms to arrive
    # and the tick runs 5 ms after its arrival, so its age is 745 ms; L = 750 ms.
    theta = 3_200 * MS
    t_cmd_op = 10_000 * MS
    now_robot = t_cmd_op - theta + 745 * MS
    tim = compensation_timing(now_robot, t_cmd_op, theta_ns=theta, theta_converged=True, playout_latency_ns=750 * MS)
    assert tim.compensated and tim.reason == ""
    assert tim.tau_f_ns == 745 * MS
    assert tim.tau_b_hat_ns == 750 * MS
    assert tim.horizon_ns == 1_495 * MS
    # the target is the operator's present plus L: 10.745 s + 0.750 s on the operator clock
    assert tim.t_target_operator_ns == 11_495 * MS
    assert tim.tau_f_s == pytest.approx(0.745) and tim.horizon_s == pytest.approx(1.495)


@given(
    tau_f_ms=st.integers(0, 5000),
    l_ms=st.integers(0, 5000),
    theta_ms=st.integers(-10**7, 10**7),
    t_cmd_ms=st.integers(0, 10**9),
)
@settings(max_examples=200, deadline=None)
def test_eq4_target_equals_newest_plus_tau_f_plus_tau_b_hat(tau_f_ms: int, l_ms: int, theta_ms: int, t_cmd_ms: int) -> None:
    theta, t_cmd = theta_ms * MS, t_cmd_ms * MS
    now = t_cmd - theta + tau_f_ms * MS
    tim = compensation_timing(now, t_cmd, theta_ns=theta, theta_converged=True, playout_latency_ns=l_ms * MS)
    # eq. 4 counted on the received stream: t_cmd + tau_f + tau_b_hat
    assert tim.t_target_operator_ns == t_cmd + tim.tau_f_ns + tim.tau_b_hat_ns
    assert tim.horizon_ns == (tau_f_ms + l_ms) * MS


@pytest.mark.parametrize(
    "theta, converged, latency, reason",
    [(None, False, 750 * MS, "clock"), (5 * MS, False, 750 * MS, "clock"), (5 * MS, True, None, "latency"),
     (None, False, None, "clock+latency")],
)
def test_uncompensated_until_theta_converged_and_latency_announced(theta, converged, latency, reason) -> None:
    tim = compensation_timing(2_000 * MS, 1_000 * MS, theta_ns=theta, theta_converged=converged, playout_latency_ns=latency)
    assert not tim.compensated and tim.reason == reason
    assert tim.t_target_operator_ns == 1_000 * MS  # the newest command itself: delayed teleoperation
    assert tim.horizon_ns == 0


def _operator_motion(t_op_ns: np.ndarray) -> np.ndarray:
    t = t_op_ns * 1e-9
    return 0.3 * np.sin(0.7 * t) + 0.05 * np.cos(2.3 * t)


@pytest.mark.parametrize("theta_error_ms", [0, 50, -50, 400])
def test_theta_error_cancels_in_what_the_operator_sees(theta_error_ms: int) -> None:
    """Shift theta by e on both sides: the frame shown at operator time T shows the motion of time T, for any e.

    The robot executes (a perfect prediction of) the operator's motion at t + theta' + L; the frame captured at t
    is stamped t + theta' and shown L later on the operator's clock. Displayed-vs-commanded alignment is the
    difference between the display instant and the instant whose command the frame shows.
    """
    theta_true = 3_200 * MS
    theta_est = theta_true + theta_error_ms * MS
    latency = 750 * MS
    ticks = np.arange(0, 5_000, 10) * MS + 1_000_000 * MS  # robot clock
    t_cmd = ticks + theta_true - 745 * MS  # newest command held (true age 745 ms)
    misalign = []
    shown_at_true_robot_time = []
    for t, tc in zip(ticks, t_cmd):
        tim = compensation_timing(int(t), int(tc), theta_ns=theta_est, theta_converged=True, playout_latency_ns=latency)
        executed = _operator_motion(np.array([tim.t_target_operator_ns]))[0]
        t_show_op = display_time_operator_ns(int(t), theta_est, latency)
        # what the operator is commanding when the frame is shown (true operator clock)
        commanded_then = _operator_motion(np.array([t_show_op]))[0]
        misalign.append(executed - commanded_then)
        shown_at_true_robot_time.append(t_show_op - theta_true)
        assert frame_stamp_operator_ns(int(t), theta_est) == t + theta_est
    assert np.max(np.abs(misalign)) == 0.0
    # the theta error only moves *when* frames are shown (by exactly the error), not what they show
    assert np.all(np.array(shown_at_true_robot_time) - ticks == latency + theta_error_ms * MS)
