"""``teleop bench predictor --json PATH``: per-tick cost of the online predictor as the robot station runs it.

Per 100 Hz tick after recognition: add one received sample (one Kalman update per speed of the mixture, eq. 9)
and query the prediction one round trip ahead. Separately: one recognition over all tasks and speeds (eq. 8) on
the received prefix, and the online re-recognition, which also rebuilds the posteriors from the prior.
Both the default per-channel filter and the correlated one are measured. Figures are wall-clock medians and
99th percentiles on whatever machine runs it (shared machines give noisy tails), plus the process CPU time
(``*_cpu_*``, less sensitive to other processes) and the load average at the end; ``machine_floor``: the
machine's floor measured before the timed loops (:mod:`lab.machine_floor`; ``--floor-s``, ``--load N``).
"""

from __future__ import annotations

import os
import argparse
import json
import platform
import time

import numpy as np

from lab.machine_floor import FloorRun, add_floor_arguments, floor_config_from_args, floor_lines
from robot_station.prediction.blas_threads import rerun_single_threaded
from robot_station.prediction.config import OnlineConfig, PrompConfig
from robot_station.prediction.motions import motion_segment
from robot_station.prediction.online import OnlinePredictor
from robot_station.prediction.recognition import recognize
from robot_station.prediction.task_library import TaskLibrary, group_by_task

__all__ = ["bench", "main"]


def _library_and_motions(model: str | None, dataset: str | None, preset: str, seed: int):
    if dataset is not None:
        from shared.dataset import load_dataset

        ds = load_dataset(dataset, with_human=False)
    else:
        from operator_station.humans import generate_dataset

        ds = generate_dataset(preset, seed)
    tests = [motion_segment(t) for t in ds.test]
    lib = TaskLibrary.load(model) if model else TaskLibrary.fit(group_by_task([motion_segment(t) for t in ds.train]), config=PrompConfig())
    return lib, tests


def bench(lib: TaskLibrary, motions, *, lookahead_s: float = 1.5, n_motions: int = 6, with_correlated: bool = True) -> dict:
    """Time the per-tick update+query and the recognition on ``motions`` (Trajectory list)."""
    out: dict = {}
    variants = (("", False), ("correlated_", True)) if with_correlated else (("", False),)
    for label, correlated in variants:
        tick, rec_ms, tick_cpu, rec_cpu, rebuild_ms = [], [], [], [], []

        def timed_recognition(op: OnlinePredictor, t_s: np.ndarray, values: np.ndarray) -> None:
            # eq. 8 alone (what the station pays to recognise), then the online re-recognition that also
            # rebuilds the posteriors of the speed mixture from the prior on every received sample
            c0, t0 = time.process_time(), time.perf_counter()
            recognize(lib.tasks, lib.channel_scale, lib.config, lib.calibration, t_s, values)
            rec_ms.append((time.perf_counter() - t0) * 1e3)
            rec_cpu.append((time.process_time() - c0) * 1e3)
            t0 = time.perf_counter()
            op.recognize()
            rebuild_ms.append((time.perf_counter() - t0) * 1e3)

        for tr in motions[:n_motions]:
            op = OnlinePredictor(lib, OnlineConfig(correlated=correlated), auto_recognize=False)
            op.reset(t_onset_s=0.0)
            n_rec = max(2, int(0.1 * tr.n_samples))
            for i in range(n_rec):
                op.add_sample(float(tr.t_s[i]), tr.values[i])
            timed_recognition(op, tr.t_s[:n_rec], tr.values[:n_rec])
            for i in range(n_rec, tr.n_samples):
                if i % 50 == 0:  # a re-recognition every 0.5 s, timed apart from the ticks
                    timed_recognition(op, tr.t_s[:i], tr.values[:i])
                c0, t0 = time.process_time(), time.perf_counter()
                op.add_sample(float(tr.t_s[i]), tr.values[i])
                op.predict(float(tr.t_s[i]) + lookahead_s)
                tick.append((time.perf_counter() - t0) * 1e3)
                tick_cpu.append((time.process_time() - c0) * 1e3)
        out[f"{label}update_ms_p50"] = float(np.percentile(tick, 50))
        out[f"{label}update_ms_p99"] = float(np.percentile(tick, 99))
        out[f"{label}n_ticks"] = len(tick)
        out[f"{label}update_cpu_ms_mean"] = float(np.mean(tick_cpu))
        if not correlated:
            out["recognize_ms_p50"] = float(np.percentile(rec_ms, 50))
            out["recognize_ms_p99"] = float(np.percentile(rec_ms, 99))
            out["recognize_cpu_ms_p50"] = float(np.percentile(rec_cpu, 50))
            out["rerecognize_and_rebuild_ms_p50"] = float(np.percentile(rebuild_ms, 50))
            out["rerecognize_and_rebuild_ms_p99"] = float(np.percentile(rebuild_ms, 99))
            out["n_recognitions"] = len(rec_ms)
    out["configuration"] = {
        "tasks": len(lib.tasks),
        "channels": lib.n_channels,
        "n_basis": lib.config.n_basis,
        "alpha_grid": [lib.config.n_alpha, lib.config.n_alpha_fine],
        "max_recognition_samples": lib.config.max_recognition_samples,
        "default_filter": "per-channel",
        "speed_mixture": [OnlineConfig().speed_spread, OnlineConfig().n_speeds],
        "lookahead_s": lookahead_s,
    }
    out["machine"] = {
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "load_average_1min": os.getloadavg()[0],
    }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="teleop bench predictor",
        description="Per 100 Hz tick cost of the online ProMP predictor [ms]: update_ms_p50/p99 (add one received "
        "sample + query the prediction 1.5 s ahead, per-channel filter; correlated_* for the full covariance) and "
        "recognize_ms_p50/p99 (one recognition over all tasks and speeds).",
    )
    ap.add_argument("--json", required=True, help="write the figures to this JSON file")
    ap.add_argument("--model", default=None, help="a model from `teleop train` (default: train on the dataset's train split)")
    ap.add_argument("--dataset", default=None, help="dataset directory (default: generate the preset)")
    ap.add_argument("--preset", default="multiple-tasks", help="generated preset when no --dataset (default multiple-tasks)")
    ap.add_argument("--seed", type=int, default=0, help="dataset seed when generating")
    ap.add_argument("--motions", type=int, default=6, help="test motions to run through (default 6)")
    add_floor_arguments(ap)
    args = ap.parse_args(argv)
    floor_cfg = floor_config_from_args(args)  # before the re-run: a bad --floor-s fails at once
    code = rerun_single_threaded("lab.bench_predictor", argv)  # one BLAS thread, as the robot station runs
    if code is not None:
        return code
    lib, motions = _library_and_motions(args.model, args.dataset, args.preset, args.seed)
    with FloorRun(floor_cfg) as floor:
        res = bench(lib, motions, n_motions=args.motions)
    res.update(machine_floor=floor.figures, load_processes=floor_cfg.load_processes)
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, "w", encoding="utf-8") as fh:
        json.dump(res, fh, indent=1)
    print("\n".join(floor_lines(floor.figures)))
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
