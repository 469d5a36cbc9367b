"""Sync error at display events, against hand-computed distances."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from operator_station.sync_error import CommandHistory, SyncErrorTracker, sync_error
from shared.channels import CHANNEL_INDEX, LEFT_HAND, N_CHANNELS, RIGHT_HAND
from shared.errors import ValidationError
from shared.messages import RobotState


def _cmd(left, right) -> np.ndarray:
    v = np.zeros(N_CHANNELS)
    for names, p in ((LEFT_HAND, left), (RIGHT_HAND, right)):
        for n, x in zip(names, p):
            v[CHANNEL_INDEX[n]] = x
    return v


def test_distances_of_a_3_4_5_case():
    state = RobotState(l_hand=np.array([0.3, 0.2, 0.8]), r_hand=np.array([0.3, -0.2, 0.8]),
                       l_hand_ref=np.array([0.3, 0.2, 0.8]), r_hand_ref=np.array([0.3, -0.2, 0.81]))
    cmd = _cmd([0.33, 0.24, 0.8], [0.3, -0.2, 0.8])  # left off by (3, 4, 0) cm, right exact
    e = sync_error(state, cmd, t_display_ns=7, camera="head", kind="freeze")
    assert e.left_cm == pytest.approx(5.0) and e.right_cm == pytest.approx(0.0)
    assert e.sync_error_cm == pytest.approx(2.5)
    assert e.tracking_cm == pytest.approx(0.5)  # right hand 1 cm off its reference, mean of two hands
    assert e.kind == "freeze" and e.t_display_ns == 7


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=12, max_size=12))
def test_sync_error_is_the_mean_euclidean_distance(xs):
    a = np.asarray(xs)
    state = RobotState(l_hand=a[0:3], r_hand=a[3:6])
    e = sync_error(state, _cmd(a[6:9], a[9:12]), t_display_ns=0)
    expected = 50.0 * (np.linalg.norm(a[0:3] - a[6:9]) + np.linalg.norm(a[3:6] - a[9:12]))
    assert e.sync_error_cm == pytest.approx(expected, abs=1e-9)


def test_command_history_returns_the_command_in_force():
    h = CommandHistory(maxlen=3)
    assert h.at(10) is None
    for t in (10, 20, 30, 40):
        h.push(t, np.full(N_CHANNELS, float(t)))
    assert len(h) == 3  # bounded: the command at t=10 is gone
    assert h.at(15) is None
    assert h.at(20)[0] == 20.0 and h.at(29)[0] == 20.0 and h.at(30)[0] == 30.0 and h.at(10**9)[0] == 40.0
    assert not h.at(40).flags.writeable
    with pytest.raises(ValidationError):
        h.push(35, np.zeros(N_CHANNELS))


def test_tracker_keeps_latest_per_camera_and_rejects_bad_commands():
    t = SyncErrorTracker()
    s = RobotState()
    t.add(sync_error(s, _cmd([0.1, 0, 0], [0, 0, 0]), t_display_ns=1, camera="head"))
    t.add(sync_error(s, _cmd([0.2, 0, 0], [0, 0, 0]), t_display_ns=2, camera="external"))
    assert t.latest_for("head").left_cm == pytest.approx(10.0)
    assert t.latest.camera == "external"
    np.testing.assert_allclose(t.values_cm("head", "left_cm"), [10.0])
    np.testing.assert_allclose(t.arrays("external")["scheduled"], [1.0])
    assert t.arrays("nobody")["sync_error_cm"].shape == (0,)
    with pytest.raises(ValidationError):
        t.values_cm("head", "speed")
    with pytest.raises(ValidationError):
        sync_error(s, np.array([np.nan] * N_CHANNELS), t_display_ns=0)
