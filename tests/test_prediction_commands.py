"""`teleop train`, `teleop experiment prediction` and `teleop bench predictor` on a small dataset written to disk."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robot_station.prediction import TaskLibrary
from robot_station.prediction.synthetic import SyntheticTasks
from shared.channels import CHANNEL_NAMES
from shared.trajectory import Trajectory


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory):
    from shared.dataset import Dataset, save_dataset

    st = SyntheticTasks(n_tasks=2, n_channels=len(CHANNEL_NAMES), duration_s=4.0, goal_spread=0.2, seed=3)
    rng = np.random.default_rng(0)
    splits = {"train": [], "test": []}
    for split, n in (("train", 4), ("test", 2)):
        for k in range(2):
            for i in range(n):
                d = st.demo(k, rng, speed=float(rng.uniform(0.85, 1.15)))
                meta = {"split": split, "seed": 0, "speed_factor": d.meta["speed_factor"]}
                splits[split].append(Trajectory(d.t_s, d.values, CHANNEL_NAMES, d.task, f"{split}_{k}_{i}", meta))
    root = tmp_path_factory.mktemp("ds")
    save_dataset(Dataset(tuple(splits["train"]), tuple(splits["test"]), {"preset": "synthetic", "seed": 0}), root)
    return root


def test_train_writes_a_loadable_model(dataset_dir, tmp_path, capsys):
    from robot_station.prediction.train import main

    out = tmp_path / "model.npz"
    assert main([str(dataset_dir), "--out", str(out)]) == 0
    lib = TaskLibrary.load(str(out))
    assert lib.task_names == ("task0", "task1") and lib.channels == CHANNEL_NAMES
    assert lib.calibration is not None and lib.calibration.n_heldout == 8
    assert "saved" in capsys.readouterr().out


def test_experiment_writes_results_and_figures(dataset_dir, tmp_path):
    from robot_station.prediction.config import OnlineConfig
    from lab.experiments.prediction import ExperimentConfig, run

    # analytic motions have no timing scatter: the single-speed prediction is the right one here
    cfg = ExperimentConfig(
        out_dir=str(tmp_path), dataset_dir=str(dataset_dir), presets=("synthetic",), with_lstm=False, horizons_s=(1.0,),
        online=OnlineConfig(speed_spread=0.0), main_variant="rerecognize",
    )
    res = run(cfg, progress=False)
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["recognition_accuracy"]["synthetic"] == res["recognition_accuracy"]["synthetic"] == 1.0
    conf = on_disk["recognition_confusion"]["synthetic"]
    n_total = sum(sum(row.values()) for row in conf.values())
    n_right = sum(row.get(task, 0) for task, row in conf.items())
    assert n_total == res["hand_rms_cm"]["synthetic"]["1/2"]["n"]  # every test motion once
    assert n_right / n_total == res["recognition_accuracy"]["synthetic"]
    hand = res["hand_rms_cm"]["synthetic"]
    assert hand["1/2"]["mean"] < hand["prior"]["mean"]
    assert res["horizon_error_cm"]["synthetic"]["1s"]["promp"]["median"] < res["horizon_error_cm"]["synthetic"]["1s"]["delayed"]["median"]
    assert (tmp_path / "fig4_prediction_error.png").stat().st_size > 1000
    assert (tmp_path / "fig5_horizon_error_synthetic.png").stat().st_size > 1000


def test_bench_reports_the_tick_and_recognition_costs(dataset_dir):
    from lab.bench_predictor import bench
    from robot_station.prediction.motions import motion_segment
    from shared.dataset import load_dataset

    ds = load_dataset(dataset_dir, with_human=False)
    lib = TaskLibrary.fit({"task0": [t for t in ds.train if t.task == "task0"], "task1": [t for t in ds.train if t.task == "task1"]})
    res = bench(lib, [motion_segment(t) for t in ds.test], n_motions=1, with_correlated=False)
    for key in ("update_ms_p50", "update_ms_p99", "recognize_ms_p50"):
        assert res[key] > 0
    assert res["update_ms_p50"] <= res["update_ms_p99"]
