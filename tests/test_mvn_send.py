"""``teleop tools mvn-send``: the simulated suit's schedule, and a real sender process feeding a real MVN source."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from lab.mvn_send import datagram_schedule, human_session, load_human_motions
from operator_station.humans import generate_dataset
from operator_station.inputs.mvn import MvnSource
from operator_station.inputs.mvn_datagram import parse_mvn_datagram
from operator_station.inputs.skeleton import human_channels_from_pose
from operator_station.retargeting import HUMAN_CHANNELS, Retargeting
from shared.dataset import save_dataset


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("ds")
    save_dataset(generate_dataset("multiple-tasks", 0, tasks=("BottleTable", "PickBoxLow")), d)
    return d


def test_session_and_schedule(dataset_dir):
    motions = load_human_motions(dataset_dir, split="test", tasks=["PickBoxLow"], limit=2)
    assert len(motions) == 2 and all(m.task == "PickBoxLow" for m in motions)
    t, v = human_session(motions, rest_s=4.0, lead_in_s=1.0, tail_s=2.0)
    n = sum(m.n_samples for m in motions)
    assert v.shape == (n + 100 + 400 + 200, len(HUMAN_CHANNELS)) and t[1] == pytest.approx(0.01)
    np.testing.assert_array_equal(v[100:100 + motions[0].n_samples], motions[0].select(HUMAN_CHANNELS))
    sched = list(datagram_schedule(t, v, rate_hz=60.0))
    assert len(sched) == int(np.floor(t[-1] * 60)) + 1
    times = np.array([s[0] for s in sched])
    np.testing.assert_allclose(np.diff(times), 1 / 60)
    # datagram k carries the newest sample at or before k / 60 s
    k = 150
    i = int(np.floor(k / 60 / 0.01 + 1e-9))
    got = human_channels_from_pose(parse_mvn_datagram(sched[k][1]).pose())
    not_com = [j for j, c in enumerate(HUMAN_CHANNELS) if not c.startswith("com_")]
    np.testing.assert_allclose(got[not_com], v[i, not_com], atol=2e-4)


@pytest.mark.slow
def test_sender_process_drives_a_live_mvn_source(dataset_dir):
    """The CLI in its own process streams to a real UDP source: about 60 datagrams a second, all accepted, and
    the retargeted command equals the dataset's robot-space trajectory at the pose streamed."""
    src = MvnSource(0)
    src.start(0)
    seen = []
    proc = subprocess.Popen([sys.executable, "-m", "lab.cli", "tools", "mvn-send", str(dataset_dir), "--port",
                             str(src.port), "--task", "BottleTable", "--split", "test", "--limit", "1",
                             "--lead-in-s", "0.5", "--tail-s", "0.5"], stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        t_end = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < t_end:
            v = src.sample(0)
            if v is not None:
                seen.append(v)
            time.sleep(0.01)
        out = proc.communicate(timeout=10)[0]
    finally:
        proc.kill()
        src.close()
    assert proc.returncode == 0, out
    n_sent = int(out.strip().split("sent ")[1].split()[0])
    stats = src.stats()
    assert stats["accepted"] == n_sent and not stats["rejected"], stats
    ds_motion = load_human_motions(dataset_dir, split="test", tasks=["BottleTable"], limit=1)[0]
    assert n_sent == pytest.approx((ds_motion.duration_s + 1.0) * 60, abs=3)
    robot = Retargeting().retarget_values(ds_motion.select(HUMAN_CHANNELS))
    seen_a = np.array(seen)
    # every command the station would have sent is (to float32 precision and the recomputed CoM) a dataset pose
    d = np.min(np.abs(seen_a[:, None, 3:] - robot[None, :, 3:]).max(axis=2), axis=1)
    assert np.max(d) < 2e-3, np.max(d)
