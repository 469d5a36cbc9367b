"""Demonstrations cut from the command stream by the onset rule, and appended to a dataset that loads back."""

from __future__ import annotations

import numpy as np
import pytest

from lab.mvn_send import human_session
from operator_station.demonstrations import CutterConfig, DemonstrationCutter, resample_hold
from operator_station.humans import generate_dataset
from operator_station.record import RecordConfig, RecordingSource
from operator_station.retargeting import Retargeting
from operator_station.inputs import ReplaySource
from shared.channels import CHANNEL_NAMES
from shared.dataset import append_trajectories, load_dataset
from shared.errors import ConfigError, DatasetError
from shared.motion_segmentation import find_motion
from shared.trajectory import Trajectory


@pytest.fixture(scope="module")
def dataset():
    # generator 1.0.0: in a 2.0.0 session one BottleTable motion holds still for over 2 s, and the onset/end rule
    # (2 s below 0.03 m/s ends a motion) cuts it in two (7.7 s + 1.3 s): a finding for the predictor's issue
    return generate_dataset("multiple-tasks", 0, tasks=("BottleTable", "PickBoxLow"), generator="1.0.0")


@pytest.fixture(scope="module")
def motions(dataset):
    return list(dataset.test[:2]) + list(dataset.test[-2:])


def test_resample_hold_takes_the_newest_sample_at_or_before():
    t = np.array([0, 7, 15, 31], dtype=np.int64) * 1_000_000
    v = np.arange(4.0)[:, None]
    ts, vs = resample_hold(t, v, 0, 30_000_000, rate_hz=100.0)
    np.testing.assert_allclose(ts, [0.0, 0.01, 0.02, 0.03])
    np.testing.assert_array_equal(vs[:, 0], [0, 1, 2, 2])


def test_cutter_finds_each_motion_of_a_session(dataset, motions):
    """A person performing four motions with 5 s rests (back to rest, then waiting), as the simulated suit
    streams them: four demonstrations whose boundaries agree with the offline rule run on each motion alone;
    the returns to rest after the box is lifted are not demonstrations."""
    t_s, human = human_session([dataset.human[m.name] for m in motions], rest_s=5.0, lead_in_s=2.0, tail_s=3.0)
    values = Retargeting().retarget_values(human)
    cutter = DemonstrationCutter()
    t0 = 10**12
    demos = []
    for t, v in zip(t_s, values):
        demos += cutter.update(t0 + int(round(t * 1e9)), v)
    assert len(demos) == len(motions)
    assert cutter.dropped_away_from_rest == 1  # the return after the first PickBoxLow (it ends holding the box)
    starts = np.cumsum([2.0] + [m.duration_s + 0.01 + 5.0 for m in motions[:-1]])
    for d, m, start in zip(demos, motions, starts):
        assert d.values.shape == (len(d.t_s), len(CHANNEL_NAMES)) and np.allclose(np.diff(d.t_s), 0.01)
        on, end = find_motion(m.t_s, m.values)
        assert (d.t_onset_operator_ns - t0) * 1e-9 == pytest.approx(start + on, abs=0.05)
        assert d.motion_end_s - d.motion_start_s == pytest.approx(end - on, abs=0.05)
        assert d.motion_start_s == pytest.approx(1.0, abs=0.011)  # 1 s of rest kept before the onset
        np.testing.assert_allclose(d.values[100], m.values[int(round(on * 100))], atol=1e-9)


def test_recording_source_passes_commands_through(motions):
    got = []
    src = RecordingSource(ReplaySource(motions[0]), DemonstrationCutter(), got.append)
    src.start(0)
    np.testing.assert_array_equal(src.sample(50_000_000), motions[0].values[5])
    assert not src.finished


def test_append_trajectories_creates_and_extends_a_dataset(tmp_path, motions):
    d = tmp_path / "demos"
    a = Trajectory(motions[0].t_s, motions[0].values, CHANNEL_NAMES, task="A", name="A_rec0000",
                   meta={"motion_start_s": 1.0, "motion_end_s": 2.0})  # fmt: skip
    b = Trajectory(motions[2].t_s, motions[2].values, CHANNEL_NAMES, task="B", name="B_rec0000", meta={})
    append_trajectories(d, [a], manifest_defaults={"preset": "recorded"})
    append_trajectories(d, [b])
    ds = load_dataset(d)
    assert [t.name for t in ds.train] == ["A_rec0000", "B_rec0000"] and ds.tasks == ("A", "B")
    assert ds.manifest["preset"] == "recorded" and ds.train[0].meta["motion_end_s"] == 2.0
    np.testing.assert_allclose(ds.train[1].values, b.values, rtol=1e-6, atol=1e-7)
    with pytest.raises(DatasetError, match="already in"):
        append_trajectories(d, [b])


def test_record_config_is_checked(tmp_path):
    with pytest.raises(ConfigError, match="task name"):
        RecordConfig(tmp_path, "bad task!")
    with pytest.raises(ConfigError, match="post_s"):
        CutterConfig(post_s=3.0)
