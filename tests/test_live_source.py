"""The live-source base: newest sample held (not interpolated), stale input gives None, bad input counted."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from operator_station.humans import generate_dataset
from operator_station.inputs.live import LiveInputConfig, LiveSource
from operator_station.retargeting import HUMAN_CHANNELS, Retargeting
from shared.errors import ConfigError


class _Clock:
    def __init__(self) -> None:
        self.t = 1_000_000_000

    def __call__(self) -> int:
        return self.t


@pytest.fixture(scope="module")
def human_rows():
    ds = generate_dataset("multiple-tasks", 0, tasks=("BottleTable",))
    h = next(iter(ds.human.values()))
    return h.select(HUMAN_CHANNELS)


def test_newest_sample_is_held_and_retargeted(human_rows):
    clock = _Clock()
    src = LiveSource(LiveInputConfig(stale_after_s=0.1), now_ns=clock)
    assert src.sample(0) is None  # nothing yet
    src.offer(human_rows[10])
    src.offer(human_rows[20])
    expected = Retargeting().retarget_values(human_rows[20][None, :])[0]
    for dt in (0, 30_000_000, 70_000_000):  # held, unchanged, until stale
        clock.t += dt
        out = src.sample(12345)
        np.testing.assert_array_equal(out, expected)
        assert not out.flags.writeable
    use = src.last_use()
    assert use.seq == 1 and not use.first_use
    clock.t += 1
    assert src.sample(0) is None  # older than 0.1 s: no command
    src.offer(human_rows[30])
    assert src.sample(0) is not None and src.last_use().first_use and src.last_use().seq == 2
    assert src.stats()["stale_polls"] == 2


def test_bad_samples_are_counted_and_never_used(human_rows):
    clock = _Clock()
    src = LiveSource(now_ns=clock, name="test")
    bad = human_rows[5].copy()
    bad[3] = np.nan
    assert not src.offer(bad)
    assert not src.offer(human_rows[5][:7])
    src.reject("truncated", "datagram of 12 bytes")
    assert src.sample(0) is None
    assert src.stats()["rejected"] == {"nan": 1, "shape": 1, "truncated": 1}
    assert src.stats()["accepted"] == 0


def test_receiver_failure_does_not_raise_and_finishes():
    class Broken(LiveSource):
        def _receive(self, stop: threading.Event) -> None:
            raise RuntimeError("device unplugged")

    src = Broken(name="broken")
    src.start(0)
    src._thread.join(2.0)
    assert src.finished and src.sample(0) is None
    src.close()


def test_config_is_checked():
    with pytest.raises(ConfigError, match="stale_after_s"):
        LiveInputConfig(stale_after_s=0.0)
