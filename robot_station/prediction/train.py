"""``teleop train DATASET --out MODEL``: fit and calibrate a task ProMP library from a dataset's training split."""

from __future__ import annotations

import argparse
import json
import time

from robot_station.prediction.config import PrompConfig
from robot_station.prediction.motions import motion_segment
from robot_station.prediction.task_library import TaskLibrary, group_by_task

__all__ = ["train", "main"]


def train(dataset_dir: str, out_path: str, config: PrompConfig = PrompConfig(), *, progress: bool = True) -> TaskLibrary:
    """Fit a library on the ``train`` split of the dataset at ``dataset_dir`` and save it to ``out_path``.

    Each trajectory is cut to its recorded motion (onset to end), which is what the robot station hands the
    predictor between a detected onset and the motion's end.
    """
    from shared.dataset import load_dataset

    ds = load_dataset(dataset_dir, with_human=False)
    demos = group_by_task([motion_segment(t) for t in ds.train])
    t0 = time.perf_counter()
    lib = TaskLibrary.fit(
        demos,
        config=config,
        progress=progress,
        meta={
            "dataset_preset": ds.manifest.get("preset"),
            "dataset_seed": ds.manifest.get("seed"),
            "generator_version": ds.manifest.get("generator_version"),
            "n_train": len(ds.train),
            "trained_with": "motion segments (onset to end)",
        },
    )
    lib.save(out_path)
    if progress:
        print(f"trained {len(lib.tasks)} tasks x {lib.n_channels} channels x {config.n_basis} basis functions in {time.perf_counter() - t0:.1f} s")
        for tp in lib.tasks:
            print(f"  {tp.task:<14} {tp.n_demos} demos, mean duration {tp.duration_s:.2f} s")
        if lib.calibration is not None:
            print("  leave-one-out recognition accuracy per observed fraction:", json.dumps(dict(zip(map(str, lib.calibration.phases), lib.calibration.loo_accuracy))))
        print(f"saved {out_path}")
    return lib


def main(argv: list[str] | None = None) -> int:
    d = PrompConfig()
    ap = argparse.ArgumentParser(
        prog="teleop train",
        description="Train task ProMPs (one weight distribution per task over all command channels) from a dataset's "
        "training split, calibrate the recognition confidence and the novelty threshold (leave-one-out), and save a "
        "versioned .npz model. Channels keep their SI units (m, rad).",
    )
    ap.add_argument("dataset", help="dataset directory (with manifest.json)")
    ap.add_argument("--out", required=True, help="model file to write (.npz)")
    ap.add_argument("--n-basis", type=int, default=d.n_basis, help=f"RBFs per channel (default {d.n_basis})")
    ap.add_argument("--cov-reg", type=float, default=d.cov_reg, help=f"weight covariance diagonal regularisation [unit^2] (default {d.cov_reg:g})")
    ap.add_argument("--obs-var", type=float, default=d.obs_var, help=f"observation variance of eq. 9 [m^2 or rad^2] (default {d.obs_var:g})")
    ap.add_argument("--alpha-range", default=f"{d.alpha_min},{d.alpha_max}", help="searched speed range alpha_min,alpha_max [-] (1 = mean demo speed)")
    ap.add_argument("--weighting", choices=("plain", "scaled", "likelihood"), default=d.recognition_weighting, help="recognition residual (eq. 8)")
    args = ap.parse_args(argv)
    lo, hi = (float(x) for x in args.alpha_range.split(","))
    cfg = PrompConfig(n_basis=args.n_basis, cov_reg=args.cov_reg, obs_var=args.obs_var, alpha_min=lo, alpha_max=hi, recognition_weighting=args.weighting)
    train(args.dataset, args.out, cfg)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
