"""Dataset format round trip, stats figures against independent computations, the published-layout loader."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from operator_station.dataset_cli import main as dataset_main
from operator_station.dataset_stats import (
    CALIBRATION_BOUNDS,
    dataset_stats,
    delayed_rms_hand_distance,
    peak_hand_speed,
    time_normalise,
)
from operator_station.humans import GENERATOR_VERSION, generate_dataset
from shared.channels import CHANNEL_INDEX, CHANNEL_NAMES
from shared.dataset import (
    ICUB_32_JOINTS,
    NOMINAL_COMMAND,
    Dataset,
    PublishedLayout,
    load_dataset,
    load_published,
    save_dataset,
)
from shared.errors import DatasetError
from shared.trajectory import Trajectory


@pytest.fixture(scope="module")
def goals():
    return generate_dataset("goals", 0)


def test_save_load_round_trip(tmp_path: Path, goals: Dataset):
    save_dataset(goals, tmp_path / "ds")
    back = load_dataset(tmp_path / "ds")
    assert back.tasks == goals.tasks
    assert [t.name for t in back.train] == [t.name for t in goals.train]
    for a, b in zip(goals.train + goals.test, back.train + back.test):
        assert b.channels == CHANNEL_NAMES and b.task == a.task
        np.testing.assert_allclose(b.t_s, a.t_s, atol=1e-9)
        np.testing.assert_allclose(b.values, a.values, rtol=1e-6, atol=1e-7)
        for k in ("split", "seed", "generator_version", "speed_factor", "preset"):
            assert b.meta[k] == pytest.approx(a.meta[k]) if isinstance(a.meta[k], float) else b.meta[k] == a.meta[k]
        np.testing.assert_allclose(back.human[a.name].values, goals.human[a.name].values, rtol=1e-6, atol=1e-7)
    m = json.loads((tmp_path / "ds" / "manifest.json").read_text())
    assert m["format"] == "prescient-dataset" and m["generator_version"] == GENERATOR_VERSION and m["rate_hz"] == 100.0
    assert [c["name"] for c in m["channels"]] == list(CHANNEL_NAMES)
    assert {c["unit"] for c in m["channels"]} == {"m", "rad"}
    header = (tmp_path / "ds" / m["trajectories"][0]["file"]).read_text().splitlines()[0]
    assert header == ",".join(("t_s",) + CHANNEL_NAMES)


def test_malformed_dataset_files_name_the_file_and_line(tmp_path: Path, goals: Dataset):
    save_dataset(goals, tmp_path / "ds")
    f = tmp_path / "ds" / "train" / f"{goals.train[0].name}.csv"
    lines = f.read_text().splitlines()
    lines[5] = lines[5].replace(",", ",abc,", 1)
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError, match=rf"{f.name}: line 6: expected 21"):
        load_dataset(tmp_path / "ds")
    lines[5] = "0.05," + ",".join(["x"] * 20)
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError, match=rf"{f.name}: line 6: 'x' is not a number"):
        load_dataset(tmp_path / "ds")
    (tmp_path / "ds" / "manifest.json").write_text("{not json")
    with pytest.raises(DatasetError, match="manifest.json: line 1"):
        load_dataset(tmp_path / "ds")


def _demo(values: np.ndarray, task: str, name: str) -> Trajectory:
    n = values.shape[0]
    return Trajectory(np.arange(n) * 0.01, values, CHANNEL_NAMES, task=task, name=name,
                      meta={"split": "test", "seed": 0, "generator_version": "x", "speed_factor": 1.0, "preset": "p"})  # fmt: skip


def test_delayed_error_of_a_ramp_is_speed_times_delay():
    """A hand moving at constant speed v: the delayed copy lags by v * delay everywhere after the delay."""
    n, v = 1001, 0.05  # 10 s at 5 cm/s along x, right hand only
    x = np.zeros((n, len(CHANNEL_NAMES)))
    x[:, CHANNEL_INDEX["r_hand_x"]] = v * np.arange(n) * 0.01
    t = _demo(x, "T", "ramp")
    d = v * np.minimum(np.arange(n) * 0.01, 0.75)  # distance of the right hand; the left hand does not move
    expected = np.sqrt(np.mean(d**2) / 2.0)
    assert delayed_rms_hand_distance(t, 0.75) == pytest.approx(expected, rel=1e-6)


def test_spread_ignores_speed_differences_but_sees_shape_differences():
    def demo(speed: float, offset: float, name: str, split: str) -> Trajectory:
        n = int(round(800 / speed))
        z = np.linspace(0.0, 1.0, n)
        v = np.zeros((n, len(CHANNEL_NAMES)))
        v[:, CHANNEL_INDEX["r_hand_x"]] = 0.2 * (10 * z**3 - 15 * z**4 + 6 * z**5)
        v[:, CHANNEL_INDEX["r_hand_z"]] = 0.5 + offset * np.sin(np.pi * z)
        tr = _demo(v, "T", name)
        return Trajectory(tr.t_s, tr.values, tr.channels, task="T", name=name, meta={**tr.meta, "split": split})

    same_shape = Dataset((demo(0.8, 0.0, "a", "train"), demo(1.2, 0.0, "b", "train")), (demo(1.0, 0.0, "c", "test"),), {})
    s = dataset_stats(same_shape)["tasks"]["T"]
    assert s["spread_train_rms_hand_m"]["mean"] < 2e-4
    assert s["test_to_train_mean_rms_hand_m"]["mean"] < 2e-4
    shifted = Dataset((demo(0.8, 0.0, "a", "train"), demo(1.2, 0.0, "b", "train")), (demo(1.0, 0.04, "c", "test"),), {})
    s = dataset_stats(shifted)["tasks"]["T"]
    # independent: RMS of 0.04 sin(pi z) is 0.04 / sqrt(2) for the right hand, pooled with a still left hand
    assert s["test_to_train_mean_rms_hand_m"]["mean"] == pytest.approx(0.04 / np.sqrt(2) / np.sqrt(2), rel=0.02)
    np.testing.assert_allclose(time_normalise(np.arange(5.0)[:, None], 9)[:, 0], np.linspace(0, 4, 9))


def test_peak_speed_of_a_minimum_jerk_reach():
    n = 301
    z = np.linspace(0.0, 1.0, n)
    v = np.zeros((n, len(CHANNEL_NAMES)))
    v[:, CHANNEL_INDEX["l_hand_y"]] = 0.4 * (10 * z**3 - 15 * z**4 + 6 * z**5)  # 0.4 m in 3 s
    assert peak_hand_speed(_demo(v, "T", "mj")) == pytest.approx(1.875 * 0.4 / 3.0, rel=0.02)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_calibration_against_the_paper_holds(seed):
    """The Multiple Tasks test set: delayed error 2-6 cm, distance to the training mean >= 1.5 cm (>= 1 cm over
    the second half), human peak hand speeds 0.3-1.5 m/s."""
    c = dataset_stats(generate_dataset("multiple-tasks", seed))["calibration"]
    lo, hi = CALIBRATION_BOUNDS["delayed_rms_hand_m"]
    assert lo <= c["delayed_rms_hand_m"]["mean"] <= hi
    assert c["test_to_train_mean_rms_hand_m"]["mean"] >= 0.015
    assert c["test_to_train_mean_second_half_rms_hand_m"]["mean"] >= 0.010
    assert c["all_hold"]


def test_cli_generate_stats_plot(tmp_path: Path):
    out = tmp_path / "obst"
    assert dataset_main(["generate", "--preset", "obstacles", "--seed", "1", "--out", str(out), "--quiet"]) == 0
    assert dataset_main(["stats", str(out), "--json", str(tmp_path / "s.json")]) == 0
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["tasks"]["BottleTable"]["n_train"] == 6 and s["tasks"]["BottleTable"]["n_test"] == 9
    assert s["dataset"]["generator_version"] == GENERATOR_VERSION == "2.0.0"
    assert "spread_train_rms_hand_m" in s["tasks"]["BottleTable"]
    assert dataset_main(["plot", str(out), "--out", str(tmp_path / "p.png")]) == 0
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
    assert dataset_main(["stats", str(tmp_path / "missing")]) == 1


def test_cli_generate_selects_the_generator_version(tmp_path: Path):
    from shared.dataset import load_dataset

    old = tmp_path / "goals-v1"
    assert dataset_main(["generate", "--preset", "goals", "--seed", "0", "--out", str(old), "--quiet", "--generator", "1.0.0"]) == 0
    ds = load_dataset(old)
    assert ds.manifest["generator_version"] == "1.0.0"
    assert {t.meta["generator_version"] for t in ds.train + ds.test} == {"1.0.0"}
    assert ds.manifest["speed_range_train"] == [0.75, 1.25]


# ------------------------------------------------------------------------------------------ published layout
def _write(path: Path, rows: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(",".join(f"{x:.6f}" for x in r) for r in rows) + "\n")


def test_published_layout_maps_columns_to_channels(tmp_path: Path):
    root = tmp_path / "datasetMultipleTasks"
    rng = np.random.default_rng(0)
    p = {}
    for task in ("BottleTable", "PickBoxLow"):
        for i in (1, 2, 3, 4):
            rows = rng.normal(0.3, 0.1, (50 + i, 7))
            p[(task, i)] = rows
            _write(root / task / f"p{i}.csv", rows)
    com = rng.normal(0.0, 0.01, (51, 3))
    _write(root / "BottleTable" / "c1.csv", com)
    joints_deg = rng.uniform(-40, 40, (51, 32))
    _write(root / "BottleTable" / "q1.csv", joints_deg)
    ds = load_published(root)
    assert ds.tasks == ("BottleTable", "PickBoxLow")
    assert len(ds.train) == 4 and len(ds.test) == 4  # test_fraction 0.5: ids 3 and 4 of each task
    assert {t.meta["published_id"] for t in ds.test} == {3, 4}
    t1 = next(t for t in ds.train if t.name == "BottleTable_p1")
    src = p[("BottleTable", 1)]
    for j, ch in enumerate(("waist_z", "r_hand_x", "r_hand_y", "r_hand_z", "l_hand_x", "l_hand_y", "l_hand_z")):
        np.testing.assert_allclose(t1.column(ch), src[:, j], atol=1e-6)
    np.testing.assert_allclose(t1.column("com_x"), com[:, 0], atol=1e-6)
    np.testing.assert_allclose(t1.column("com_y"), com[:, 1], atol=1e-6)
    # joints: degrees detected (|q| > 2 pi), columns in the assumed YARP order
    for name in ("torso_pitch", "neck_yaw", "l_elbow", "r_wrist_prosup"):
        np.testing.assert_allclose(t1.column(name), np.deg2rad(joints_deg[:, ICUB_32_JOINTS.index(name)]), atol=1e-6)
    assert set(t1.meta["measured_channels"]) == set(CHANNEL_NAMES)
    np.testing.assert_allclose(t1.t_s, np.arange(51) / 100.0)
    t2 = next(t for t in ds.train if t.name == "BottleTable_p2")  # no c/q files: nominal values
    assert t2.column("com_x")[0] == NOMINAL_COMMAND["com_x"] and t2.column("neck_pitch")[0] == NOMINAL_COMMAND["neck_pitch"]


def test_published_layout_is_configurable(tmp_path: Path):
    task = tmp_path / "BottleBox"
    rows = np.tile(np.array([0.6, 0.1, -0.2, 0.5, 0.1, 0.2, 0.5]), (20, 1))
    _write(task / "p7.csv", rows)
    _write(task / "c7.csv", np.tile([0.01, 0.02], (20, 1)))
    lay = PublishedLayout(com_columns=("com_y", "com_x"), position_signs=(-1.0, -1.0, 1.0), test_fraction=0.0)
    ds = load_published(task, layout=lay)
    t = ds.train[0]
    assert t.task == "BottleBox" and t.column("r_hand_x")[0] == pytest.approx(-0.1)
    assert t.column("r_hand_y")[0] == pytest.approx(0.2) and t.column("com_y")[0] == pytest.approx(-0.01)


def test_published_malformed_files_name_file_and_line(tmp_path: Path):
    root = tmp_path / "datasetMultipleTasks"
    _write(root / "BottleTable" / "p1.csv", np.zeros((10, 7)))
    bad = root / "BottleTable" / "p2.csv"
    bad.write_text("0,0,0,0,0,0,0\n0,0,0,0,0,0\n")
    with pytest.raises(DatasetError, match=r"p2.csv: line 2: expected 7 comma-separated values, found 6"):
        load_published(root)
    bad.write_text("0,0,0,0,0,0,0\n0,0,nan,0,0,0,0\n")
    with pytest.raises(DatasetError, match=r"p2.csv: line 2: NaN"):
        load_published(root)
    bad.unlink()
    _write(root / "BottleTable" / "c1.csv", np.zeros((9, 3)))
    with pytest.raises(DatasetError, match=r"c1.csv: has 9 rows but p1.csv has 10"):
        load_published(root)
    with pytest.raises(DatasetError, match="not a directory"):
        load_published(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="no p\\*.csv"):
        load_published(tmp_path / "empty")
