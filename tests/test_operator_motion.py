"""The human operator model: reproducibility, human features, Table I sizes, variants."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from operator_station.dataset_stats import peak_hand_speed
from operator_station.humans import GENERATOR_VERSION, GENERATOR_VERSIONS, MULTIPLE_TASKS, OperatorConfig, TABLE_I, build_task, generate_dataset, generate_motion
from shared.min_jerk import Submovement, min_jerk_profile, min_jerk_speed, superpose
from operator_station.humans.presets import GOAL_MIN_SEPARATION_M, SPEED_EXTRAPOLATION
from operator_station.humans.tasks import OBSTACLE_STYLES_TEST, OBSTACLE_STYLES_TRAIN
from operator_station.retargeting import HUMAN_CHANNELS
from shared.channels import CHANNEL_NAMES
from shared.errors import ConfigError

#: an operator without any randomness beyond the plan: straight, smooth, noise-free
QUIET = OperatorConfig(
    duration_sd_log=0.0, hold_sd_log=0.0, overlap_max=0.0, endpoint_sd_m=0.0, curvature_mean=0.0, curvature_sd=0.0,
    hesitation_prob=0.0, correction_prob=0.0, posture_sd_rad=0.0, drop_sd_m=0.0, posture_lag_sd_s=0.0,
    tremor_rms_m=0.0, sensor_noise_m=0.0, sensor_drift_m=0.0, joint_noise_rad=0.0, sway_m=0.0,
    tempo_sd_log=0.0, rate_sd_log=0.0, style_curvature_sd=0.0, style_bias_sd_m=0.0, style_rest_sd_m=0.0,
    overlap_min=0.0,
)  # fmt: skip


@pytest.fixture(scope="module")
def multiple_tasks():
    return generate_dataset("multiple-tasks", 0)


def test_min_jerk_profile_against_its_derivative():
    tau = np.linspace(0.0, 1.0, 2001)
    s = min_jerk_profile(tau)
    assert s[0] == 0.0 and s[-1] == pytest.approx(1.0)
    np.testing.assert_allclose(s + s[::-1], 1.0, atol=1e-12)  # point symmetry about tau = 0.5
    fd = np.gradient(s, tau)
    np.testing.assert_allclose(fd[1:-1], min_jerk_speed(tau)[1:-1], atol=1e-5)
    assert min_jerk_speed(np.array([0.5]))[0] == pytest.approx(1.875)


def test_superposed_submovements_end_at_the_sum_and_bumps_vanish_at_the_ends():
    t = np.linspace(0.0, 3.0, 301)
    moves = [
        Submovement(0.0, 1.0, np.array([0.3, 0.0, 0.0]), bump=np.array([0.0, 0.0, 0.05])),
        Submovement(0.8, 1.2, np.array([0.0, -0.2, 0.1])),
    ]
    x = superpose(t, np.array([1.0, 2.0, 3.0]), moves)
    np.testing.assert_allclose(x[0], [1.0, 2.0, 3.0])
    np.testing.assert_allclose(x[-1], [1.3, 1.8, 3.1], atol=1e-12)
    # at t = 0.5 the first movement is half-way (s = 0.5) and its bump is at its full height
    np.testing.assert_allclose(x[50], [1.15, 2.0, 3.05], atol=1e-12)
    with pytest.raises(ConfigError):
        Submovement(0.0, 0.0, np.zeros(3))


def test_same_seed_same_dataset_other_seed_other_dataset():
    a = generate_dataset("obstacles", 3)
    b = generate_dataset("obstacles", 3)
    c = generate_dataset("obstacles", 4)
    for x, y in zip(a.train + a.test, b.train + b.test):
        assert x.name == y.name
        np.testing.assert_array_equal(x.values, y.values)
        np.testing.assert_array_equal(a.human[x.name].values, b.human[y.name].values)
    assert not np.array_equal(a.train[0].values[:500], c.train[0].values[:500])


def test_a_trajectory_does_not_depend_on_the_others_generated_with_it(multiple_tasks):
    only = generate_dataset("multiple-tasks", 0, tasks=("PlaceBoxSide",))
    full = {t.name: t for t in multiple_tasks.train + multiple_tasks.test}
    for t in only.train + only.test:
        np.testing.assert_array_equal(t.values, full[t.name].values)


def test_table_i_sizes_and_contract_metadata(multiple_tasks):
    for preset, sizes in TABLE_I.items():
        ds = multiple_tasks if preset == "multiple-tasks" else generate_dataset(preset, 1)
        assert ds.tasks == tuple(sizes)
        for task, (n_train, n_test) in sizes.items():
            assert len(ds.of_task(task, "train")) == n_train
            assert len(ds.of_task(task, "test")) == n_test
        for split in ("train", "test"):
            for t in ds.split(split):
                assert t.channels == CHANNEL_NAMES
                assert t.t_s[0] == 0.0
                np.testing.assert_allclose(np.diff(t.t_s), 0.01, atol=1e-12)
                assert 6.0 <= t.duration_s <= 16.0, t.name
                assert t.meta["split"] == split and t.meta["preset"] == preset
                assert t.meta["generator_version"] == GENERATOR_VERSION
                assert isinstance(t.meta["seed"], int) and t.meta["speed_factor"] > 0
                assert ds.human[t.name].channels == HUMAN_CHANNELS
    # the paper's totals: 12 + 42 training and 20 + 21 test motions in Multiple Tasks
    assert (len(multiple_tasks.train), len(multiple_tasks.test)) == (54, 41)


def test_speed_factors_training_range_and_test_extrapolation(multiple_tasks):
    lo, hi = OperatorConfig().speed_range
    train = np.array([t.meta["speed_factor"] for t in multiple_tasks.train])
    test = np.array([t.meta["speed_factor"] for t in multiple_tasks.test])
    assert np.all((train >= lo) & (train <= hi))
    assert np.all((test >= lo * (1 - SPEED_EXTRAPOLATION)) & (test <= hi * (1 + SPEED_EXTRAPOLATION)))
    assert np.sum(test < lo) >= 3 and np.sum(test > hi) >= 3
    # training speeds cover most of the range (2.0.0: about +-15 %)
    assert train.min() < lo + 0.2 * (hi - lo) and train.max() > hi - 0.2 * (hi - lo)
    assert 0.12 <= hi - 1.0 <= 0.15 and 0.12 <= 1.0 - lo <= 0.15


def test_duration_scales_inversely_with_speed():
    durations = {}
    for speed in (0.8, 1.0, 1.25):
        rng = np.random.default_rng(7)
        h = generate_motion(build_task("BottleTable", rng), rng, speed_factor=speed, config=QUIET)
        durations[speed] = h.meta["motion_end_s"] - h.meta["motion_start_s"]
    assert durations[0.8] == pytest.approx(durations[1.0] / 0.8, rel=1e-9)
    assert durations[1.25] == pytest.approx(durations[1.0] / 1.25, rel=1e-9)


def test_quiet_reach_has_the_minimum_jerk_bell_shaped_speed():
    """With every variability off, the first reach of the right hand is one minimum-jerk movement: its speed
    profile equals |delta| / D * 30 tau^2 (1 - tau)^2 (Flash & Hogan)."""
    rng = np.random.default_rng(1)
    h = generate_motion(build_task("BottleTable", rng), rng, speed_factor=1.0, config=QUIET)
    reach = h.meta["events"][0]
    assert reach["phase"] == "reach"
    t0, t1 = reach["t_start_s"], reach["t_end_s"]
    sel = (h.t_s >= t0) & (h.t_s <= t1)
    p = h.select(("r_hand_x", "r_hand_y", "r_hand_z"))
    speed = np.linalg.norm(np.gradient(p, h.t_s, axis=0), axis=1)[sel]
    amplitude = float(np.linalg.norm(p[sel][-1] - p[sel][0]))
    tau = (h.t_s[sel] - t0) / (t1 - t0)
    expected = amplitude / (t1 - t0) * min_jerk_speed(tau)
    assert float(np.max(np.abs(speed - expected))) < 0.02 * float(np.max(expected))
    assert abs(float(tau[np.argmax(speed)]) - 0.5) < 0.03


def test_variability_features_each_change_the_motion():
    """Each human feature, switched on alone over the quiet operator, changes the motion of the same trial."""
    base_rng = np.random.default_rng(5)
    ref = generate_motion(build_task("PickBoxMid", base_rng), base_rng, speed_factor=1.0, config=QUIET).values
    for field_name, value in (
        ("curvature_mean", 0.1),
        ("endpoint_sd_m", 0.01),
        ("correction_prob", 1.0),
        ("hesitation_prob", 1.0),
        ("tremor_rms_m", 0.0005),
        ("sensor_noise_m", 0.001),
        ("duration_sd_log", 0.1),
    ):
        rng = np.random.default_rng(5)
        v = generate_motion(build_task("PickBoxMid", rng), rng, speed_factor=1.0, config=replace(QUIET, **{field_name: value})).values
        n = min(len(v), len(ref))
        assert len(v) != len(ref) or not np.allclose(v[:n], ref[:n]), field_name


def test_tremor_is_physiological_8_to_12_hz():
    """The quiet motion with tremor minus the same motion without it is narrow-band noise at the set frequency."""
    motions = []
    for rms in (0.0, 0.0005):
        rng = np.random.default_rng(0)
        cfg = replace(QUIET, tremor_rms_m=rms, tremor_hz=(10.0, 10.0))
        motions.append(generate_motion(build_task("BottleTable", rng), rng, speed_factor=1.0, config=cfg))
    x = motions[1].column("l_hand_x") - motions[0].column("l_hand_x")
    spec = np.abs(np.fft.rfft(x * np.hanning(x.size)))
    f = np.fft.rfftfreq(x.size, 0.01)
    assert 9.0 <= f[np.argmax(spec)] <= 11.0
    band = (f >= 8.0) & (f <= 12.0)
    assert np.sum(spec[band] ** 2) > 0.8 * np.sum(spec**2)
    # the tremor is scaled to its RMS over the three axes together (each axis alone scatters around it)
    xyz = motions[1].select(("l_hand_x", "l_hand_y", "l_hand_z")) - motions[0].select(("l_hand_x", "l_hand_y", "l_hand_z"))
    assert float(np.std(xyz)) == pytest.approx(0.0005, rel=0.01)


def test_low_box_strategies_back_or_legs():
    seen = {}
    for i in range(30):
        rng = np.random.default_rng(i)
        plan = build_task("PickBoxLow", rng)
        seen.setdefault(plan.strategy, []).append(plan)
    assert set(seen) == {"back", "legs", "mixed"}
    back = max(p.phases[0].posture.torso_pitch for p in seen["back"])
    legs = max(p.phases[0].posture.torso_pitch for p in seen["legs"])
    assert back > legs
    assert min(p.phases[0].posture.drop_m for p in seen["legs"]) > max(p.phases[0].posture.drop_m for p in seen["back"])


def test_obstacles_test_detours_were_never_seen_in_training():
    ds = generate_dataset("obstacles", 0)
    train = {t.meta["strategy"] for t in ds.train}
    test = {t.meta["strategy"] for t in ds.test}
    assert train == set(OBSTACLE_STYLES_TRAIN)
    assert test <= set(OBSTACLE_STYLES_TEST) and not (test & train)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_goals_test_positions_far_from_every_training_position(seed):
    ds = generate_dataset("goals", seed)
    train = np.array([t.meta["goal_m"] for t in ds.train])
    test = np.array([t.meta["goal_m"] for t in ds.test])
    d = np.linalg.norm(test[:, None, :] - train[None, :, :], axis=-1)
    assert d.min() >= GOAL_MIN_SEPARATION_M
    assert len({tuple(p) for p in train}) == 7


def test_peak_hand_speeds_in_human_range(multiple_tasks):
    speeds = [peak_hand_speed(multiple_tasks.human[t.name]) for t in multiple_tasks.train + multiple_tasks.test]
    assert 0.3 <= min(speeds) and max(speeds) <= 1.5


def test_unknown_names_are_refused_with_the_valid_ones():
    with pytest.raises(ConfigError, match="multiple-tasks"):
        generate_dataset("multi", 0)
    with pytest.raises(ConfigError, match="BottleTable"):
        build_task("Bottle", np.random.default_rng(0))
    with pytest.raises(ConfigError):
        OperatorConfig(hesitation_prob=1.5)
    assert set(MULTIPLE_TASKS) == set(TABLE_I["multiple-tasks"])


#: fingerprints of two Goals trajectories of seed 0 (length; mean waist_z, l_hand_z, r_hand_z, torso_pitch) and
#: the sha256 of every value (rounded to 1e-9) of the whole Goals dataset of seed 0, recorded with each version
FROZEN = {
    "1.0.0": (
        [[912.0, 0.604007797, 0.539432307, 0.599288185, 0.218202614],
         [1106.0, 0.603511, 0.558997105, 0.604845863, 0.192355956]],
        "9ff21b392b42320278651a3d844715f9b398007cfd9a8513bb18a016c91d8bdc",
    ),
    "2.0.0": (
        [[928.0, 0.604734033, 0.559802092, 0.610932033, 0.142392331],
         [955.0, 0.605589057, 0.524240263, 0.58215747, 0.128934593]],
        "5dd41f185279cb0089d919b7d712083a4ca29b60d9e592a991389246e9161749",
    ),
}  # fmt: skip


def _values_sha256(ds) -> str:
    import hashlib

    h = hashlib.sha256()
    for t in ds.train + ds.test:
        h.update(t.name.encode())
        # rounded to 1e-9 (nm, nrad): the checksum does not hang on the last bit of a BLAS build
        h.update(np.round(t.values, 9).tobytes())
        h.update(np.round(ds.human[t.name].values, 9).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("version", GENERATOR_VERSIONS)
def test_generator_output_is_frozen_at_its_version(version):
    """Any change of the generated values must come with a new GENERATOR_VERSION, and every older version
    stays selectable bit for bit (earlier figures are reproduced with ``generator="1.0.0"``). If this fails
    after an intended change, bump the version and record the new fingerprint and checksum."""
    ds = generate_dataset("goals", 0, generator=version)
    assert ds.manifest["generator_version"] == version
    assert {t.meta["generator_version"] for t in ds.train + ds.test} == {version}
    cols = [CHANNEL_NAMES.index(c) for c in ("waist_z", "l_hand_z", "r_hand_z", "torso_pitch")]
    got = [[t.n_samples, *t.values.mean(axis=0)[cols]] for t in (ds.train[0], ds.test[-1])]
    assert version in FROZEN, "record the fingerprint of the new generator version here"
    np.testing.assert_allclose(got, FROZEN[version][0], rtol=0, atol=2e-9)
    assert _values_sha256(ds) == FROZEN[version][1]


def test_default_generator_is_the_newest():
    assert GENERATOR_VERSION == GENERATOR_VERSIONS[-1] == "2.0.0"
    with pytest.raises(ConfigError, match="1.0.0"):
        generate_dataset("goals", 0, generator="3.0.0")
