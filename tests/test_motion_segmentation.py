"""Onset / end rule on the received stream: analytic minimum-jerk reaches with rest around them."""

from __future__ import annotations

import numpy as np
import pytest

from robot_station.motion_segmentation import MotionSegmenter, SegmentationConfig
from shared.channels import CHANNEL_INDEX, N_CHANNELS
from shared.errors import ConfigError

MS = 1_000_000


def _stream(t_s: np.ndarray, moves: list[tuple[float, float, float]], rng: np.random.Generator | None = None) -> np.ndarray:
    """Right hand x: sum of minimum-jerk reaches (t0, duration, distance); optional 0.3 mm noise."""
    x = np.full_like(t_s, 0.2)
    for t0, d, dist in moves:
        tau = np.clip((t_s - t0) / d, 0, 1)
        x += dist * tau**3 * (10 - 15 * tau + 6 * tau**2)
    v = np.zeros((t_s.shape[0], N_CHANNELS))
    v[:, CHANNEL_INDEX["r_hand_x"]] = x
    v[:, CHANNEL_INDEX["l_hand_x"]] = 0.2
    if rng is not None:
        v[:, CHANNEL_INDEX["r_hand_x"]] += rng.normal(0, 3e-4, t_s.shape)
    return v


def _run(seg: MotionSegmenter, t_s: np.ndarray, v: np.ndarray, order: np.ndarray | None = None):
    events = []
    idx = np.arange(t_s.shape[0]) if order is None else order
    for i in idx:
        events += seg.update(int(round(t_s[i] * 1e9)), v[i])
    return events


def test_two_motions_with_rest_give_two_onsets_and_two_ends() -> None:
    t = np.arange(0, 12, 0.01)
    moves = [(1.0, 1.5, 0.3), (6.0, 2.0, -0.25)]
    v = _stream(t, moves, np.random.default_rng(0))
    events = _run(MotionSegmenter(), t, v)
    kinds = [e.kind for e in events]
    assert kinds == ["onset", "end", "onset", "end"]
    onsets = [e.t_event_ns * 1e-9 for e in events if e.kind == "onset"]
    ends = [e.t_event_ns * 1e-9 for e in events if e.kind == "end"]
    # back-dated: within 0.25 s of where the reach really starts, where the hand has moved less than 3 mm,
    # although detected later
    for (t0, d, dist), on, ev in zip(moves, onsets, [e for e in events if e.kind == "onset"]):
        assert t0 - 0.02 <= on <= t0 + 0.25
        tau = (on - t0) / d
        assert abs(dist) * max(tau, 0) ** 3 * 10 < 3e-3
        assert ev.t_detected_ns * 1e-9 > on
    # the end is dated near the reach's end (speed below 2 cm/s in the last ~10 % of a min-jerk reach)
    for (t0, d, _), en in zip(moves, ends):
        assert t0 + 0.75 * d <= en <= t0 + d + 0.1


def test_brief_pause_does_not_split_a_motion_and_a_spike_does_not_start_one() -> None:
    t = np.arange(0, 8, 0.01)
    # reach, 0.3 s pause, second reach: one motion
    v = _stream(t, [(1.0, 1.0, 0.2), (2.3, 1.0, 0.15)])
    # a one-sample 1 cm glitch at 6 s
    v[600, CHANNEL_INDEX["r_hand_x"]] += 0.01
    events = _run(MotionSegmenter(), t, v)
    assert [e.kind for e in events] == ["onset", "end"]


def test_late_samples_are_skipped_without_effect() -> None:
    t = np.arange(0, 6, 0.01)
    v = _stream(t, [(1.0, 1.5, 0.3)])
    rng = np.random.default_rng(1)
    arrival = t + rng.normal(0.75, 0.1, t.shape)  # the paper's profile reorders about half of the samples
    order = np.argsort(arrival)
    events = _run(MotionSegmenter(), t, v, order)
    assert [e.kind for e in events] == ["onset", "end"]
    assert 0.98 <= events[0].t_event_ns * 1e-9 <= 1.12


def test_config_is_validated() -> None:
    with pytest.raises(ConfigError, match="hysteresis"):
        SegmentationConfig(onset_speed_m_s=0.02, end_speed_m_s=0.05)
    with pytest.raises(ConfigError, match="valid channels"):
        SegmentationConfig(hands=(("r_hand_x", "r_hand_y", "nope"),))


def test_find_motion_on_a_recording_that_stops_before_the_end_is_confirmed() -> None:
    from robot_station.motion_segmentation import find_motion

    t = np.arange(0, 4.0, 0.01)
    v = _stream(t, [(1.0, 1.5, 0.3)])
    onset, end = find_motion(t, v)
    assert 0.98 <= onset <= 1.25
    assert 2.1 <= end <= 2.7  # the min-jerk reach ends at 2.5 s; the recording 1.5 s later
    assert find_motion(t, np.tile(v[0], (t.shape[0], 1))) is None
