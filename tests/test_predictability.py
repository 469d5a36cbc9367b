"""The predictability bound: replays through the generator's own functions, and the spread measures."""

from __future__ import annotations

import numpy as np
import pytest

from operator_station.humans import generate_dataset
from lab.experiments.predictability import (
    BoundConfig,
    SplitStream,
    conditional_replays,
    horizon_spread_cm,
    motion_bound,
    remainder_spread_cm,
)
from shared.channels import COMMAND_CHANNELS
from shared.errors import ConfigError
from shared.trajectory import Trajectory


@pytest.fixture(scope="module")
def goals():
    return generate_dataset("goals", 0)


def test_split_stream_switches_after_n_kept():
    a, b = np.random.default_rng(1), np.random.default_rng(2)
    s = SplitStream(np.random.default_rng(1), np.random.default_rng(2), 2)
    got = [s.normal(), s.uniform(), s.normal(), s.random()]
    assert got == [a.normal(), a.uniform(), b.normal(), b.random()]
    with pytest.raises(AttributeError):
        s.bit_generator  # noqa: B018


@pytest.mark.parametrize("preset,version", [("goals", "2.0.0"), ("obstacles", "2.0.0"), ("goals", "1.0.0")])
def test_own_stream_reproduces_the_dataset_motion(preset, version):
    """Driven by the motion's own seed stream alone, the regeneration is the dataset's test motion bit for bit
    (the generator's output, computed independently by generate_dataset), with the version its meta names."""
    from lab.experiments.predictability import _one_trial

    ds = generate_dataset(preset, 1, generator=version)
    for i in (0, 2):
        tr = ds.test[i]
        s = SplitStream(np.random.default_rng(np.random.SeedSequence(1, spawn_key=tuple(tr.meta["spawn_key"]))),
                        np.random.default_rng(0), 1 << 62)
        r, _, _ = _one_trial(preset, 1, tr.meta, i, s, True)
        assert np.array_equal(r.values, tr.values) and np.array_equal(r.t_s, tr.t_s)


def test_keeping_every_draw_reproduces_the_dataset_motion(goals):
    """With the cut after the motion's end every draw of the motion is kept; with the noise kept too, the
    replay is the dataset's own test motion bit for bit (the generator's output, computed independently)."""
    i = 3
    tr = goals.test[i]
    reps, n_kept = conditional_replays("goals", 0, i, tr.meta, tr.meta["motion_end_s"] + 10.0, 2, noise=True)
    # the noise is drawn after the motion, so it is fresh: the motion is kept, the noise differs
    assert n_kept > 10
    assert not np.array_equal(reps[0].values, tr.values)
    reps_q, _ = conditional_replays("goals", 0, i, tr.meta, tr.meta["motion_end_s"] + 10.0, 3, noise=False)
    # only the rest after the motion (drawn after it) changes the length
    n = min(r.n_samples for r in reps_q)
    assert n > 100
    assert all(np.array_equal(r.values[:n], reps_q[0].values[:n]) for r in reps_q)
    assert remainder_spread_cm(reps_q, tr.meta["motion_start_s"]) == pytest.approx(0.0, abs=1e-12)
    # and with the noisy replay's noise draws taken from the motion's own stream, it is the dataset motion
    s = SplitStream(np.random.default_rng(np.random.SeedSequence(0, spawn_key=tuple(tr.meta["spawn_key"]))),
                    np.random.default_rng(0), 1 << 62)
    from lab.experiments.predictability import _one_trial

    r, _, marks = _one_trial("goals", 0, tr.meta, i, s, True)
    assert np.array_equal(r.values, tr.values) and np.array_equal(r.t_s, tr.t_s)
    assert marks == sorted(marks) and marks[-1] == n_kept


def test_prefix_is_kept_and_future_scatters(goals):
    """Before the cut the replays coincide with each other (same motion drawn, noise off); after it they
    scatter, and an early cut leaves more of the future open than a late one."""
    i = 0
    tr = goals.test[i]
    a, b = tr.meta["motion_start_s"], tr.meta["motion_end_s"]
    t_cut = a + 0.5 * (b - a)
    reps, _ = conditional_replays("goals", 0, i, tr.meta, t_cut, 6, started_margin_s=0.0)
    k = int(t_cut * 100)
    ch = [tr.channels.index(c) for c in ("r_hand_x", "r_hand_y", "r_hand_z")]
    first = reps[0].values[:k, ch]
    assert all(np.allclose(r.values[:k, ch], first, atol=1e-12) for r in reps)
    late = remainder_spread_cm(reps, t_cut)
    assert late > 0.0
    reps_early, _ = conditional_replays("goals", 0, i, tr.meta, a + 0.05 * (b - a), 6, started_margin_s=0.0)
    assert remainder_spread_cm(reps_early, a + 0.05 * (b - a)) > late


def _const(offset_m: np.ndarray, n: int = 50) -> Trajectory:
    names = [c.name for c in COMMAND_CHANNELS]
    v = np.zeros((n, len(names)))
    for j, c in enumerate(("l_hand_x", "l_hand_y", "l_hand_z", "r_hand_x", "r_hand_y", "r_hand_z")):
        v[:, names.index(c)] = offset_m[j % 3]
    return Trajectory(np.arange(n) / 100.0, v, names, task="t", name="c", meta={"motion_end_s": (n - 1) / 100.0})


def test_spread_measures_against_an_analytic_case():
    """R replays at +-s along x (half each): mean 0, every deviation s; the unbiased RMS is s sqrt(R/(R-1));
    the median sits between the two clusters' middle values, so the mean absolute deviation per coordinate is
    s/3 (only x deviates, by s, around a median of 0)."""
    s, R = 0.02, 8
    reps = [_const(np.array([s if r % 2 else -s, 0.0, 0.0])) for r in range(R)]
    assert remainder_spread_cm(reps, 0.1) == pytest.approx(100 * s * np.sqrt(R / (R - 1)), rel=1e-12)
    assert horizon_spread_cm(reps, 0.2) == pytest.approx(100 * s / 3, rel=1e-12)


def test_motion_bound_reports_every_fraction_and_horizon(goals):
    cfg = BoundConfig(n_replays=4, fractions=(0.5,), horizons_s=(1.0,))
    m = motion_bound("goals", 0, 1, goals.test[1], cfg)
    assert set(m["hand_cm"]) == {"0.5"} and set(m["horizon_cm"]) == {"1"}
    assert 0.0 < m["hand_cm"]["0.5"] < 20.0


def test_config_is_validated():
    with pytest.raises(ConfigError):
        BoundConfig(n_replays=2)
    with pytest.raises(ConfigError):
        BoundConfig(fractions=(1.0,))
    with pytest.raises(ConfigError):
        BoundConfig(started_margin_s=-1.0)
