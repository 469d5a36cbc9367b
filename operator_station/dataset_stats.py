"""Dataset statistics and the calibration figures against the paper.

Definitions (robot space unless "human"):

* **hand distance** between two motions at a sample: the Euclidean distances of the left and of the right hand;
  the **RMS hand distance** of two motions pools both hands: sqrt(mean over samples and the two hands of d^2) [m].
* **time normalisation**: a motion is resampled (linear interpolation on the phase z = t / T in [0, 1]) to the
  mean number of samples of its task's training motions (as the ProMPs do, METHOD.md), so that a difference
  in speed alone does not count.
* **spread** of a split: mean over its motions of the RMS hand distance to the split's task mean (time
  normalised); **test-to-train-mean**: the same with the training mean; **second half**: restricted to z >= 0.5.
* **delayed error**: RMS hand distance between a motion and itself delayed by ``delay_s`` (the delayed motion
  holds the first sample until ``delay_s``): what the robot executes without compensation.
* **peak hand speed** (human space): the largest speed of either hand after a 4th-order 6 Hz zero-lag
  Butterworth low-pass (the usual cut-off for human movement kinematics, Winter 2009 ch. 3) [m/s].
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from scipy.signal import butter, filtfilt

from shared.channels import LEFT_HAND, RIGHT_HAND
from shared.dataset import Dataset
from shared.trajectory import Trajectory

__all__ = [
    "CALIBRATION_BOUNDS",
    "hands",
    "time_normalise",
    "rms_hand_distance",
    "delayed_rms_hand_distance",
    "peak_hand_speed",
    "dataset_stats",
]

#: acceptance bounds of the calibration figures (issue 4) [m] and [m/s]
CALIBRATION_BOUNDS: dict[str, Any] = {
    "delayed_rms_hand_m": (0.02, 0.06),
    "test_to_train_mean_rms_hand_m_min": 0.015,
    "test_to_train_mean_second_half_rms_hand_m_min": 0.010,
    "peak_hand_speed_human_m_s": (0.3, 1.5),
}

BOTTLE_TASKS = ("BottleTable", "BottleBox")


def hands(traj: Trajectory) -> np.ndarray:
    """Left and right hand positions, shape (n, 2, 3) [m]."""
    return np.stack([traj.select(LEFT_HAND), traj.select(RIGHT_HAND)], axis=1)


def time_normalise(x: np.ndarray, n: int) -> np.ndarray:
    """Resample ``x`` (m, ...) to ``n`` samples on a uniform phase grid (linear interpolation); (n, ...)."""
    m = x.shape[0]
    z_src = np.linspace(0.0, 1.0, m)
    z = np.linspace(0.0, 1.0, n)
    flat = x.reshape(m, -1)
    out = np.stack([np.interp(z, z_src, flat[:, j]) for j in range(flat.shape[1])], axis=1)
    return out.reshape((n,) + x.shape[1:])


def rms_hand_distance(a: np.ndarray, b: np.ndarray) -> float:
    """RMS over samples and hands of the Euclidean distance between (n, 2, 3) hand arrays [m]."""
    d2 = np.sum((a - b) ** 2, axis=-1)
    return float(np.sqrt(np.mean(d2)))


def delayed_rms_hand_distance(traj: Trajectory, delay_s: float) -> float:
    """RMS hand distance between ``traj`` and itself delayed by ``delay_s`` [m]."""
    h = hands(traj)
    t = traj.t_s - traj.t_s[0]
    k = np.searchsorted(t, t - delay_s, side="left")
    # exact delay on the 100 Hz grid (interpolate when delay_s is not a multiple of the period)
    flat = h.reshape(h.shape[0], -1)
    tq = np.maximum(t - delay_s, 0.0)
    delayed = np.stack([np.interp(tq, t, flat[:, j]) for j in range(flat.shape[1])], axis=1).reshape(h.shape)
    del k
    return rms_hand_distance(h, delayed)


def peak_hand_speed(traj: Trajectory, cutoff_hz: float = 6.0) -> float:
    """Peak speed of either hand [m/s] after a zero-lag low-pass at ``cutoff_hz``; ``traj`` at a uniform rate."""
    dt = float(np.median(np.diff(traj.t_s)))
    b, a = butter(4, cutoff_hz * 2.0 * dt)
    h = hands(traj)
    v = 0.0
    for s in range(2):
        p = filtfilt(b, a, h[:, s, :], axis=0)
        speed = np.linalg.norm(np.gradient(p, dt, axis=0), axis=1)
        v = max(v, float(np.max(speed)))
    return v


def _summary(x: Sequence[float]) -> dict[str, float]:
    a = np.asarray(x, dtype=np.float64)
    if a.size == 0:
        return {"n": 0}
    return {
        "n": int(a.size),
        "mean": float(np.mean(a)),
        "sd": float(np.std(a, ddof=1)) if a.size > 1 else 0.0,
        "median": float(np.median(a)),
        "min": float(np.min(a)),
        "max": float(np.max(a)),
    }


def _spreads(trajs: Sequence[Trajectory], n: int, mean: np.ndarray) -> tuple[list[float], list[float]]:
    full, second = [], []
    half = n // 2
    for tr in trajs:
        h = time_normalise(hands(tr), n)
        full.append(rms_hand_distance(h, mean))
        second.append(rms_hand_distance(h[half:], mean[half:]))
    return full, second


def dataset_stats(dataset: Dataset, *, delay_s: float = 0.75) -> dict[str, Any]:
    """Per-task statistics and calibration figures of ``dataset`` (see the module docstring).

    Returns:
        A JSON-able dict: ``dataset`` (manifest facts), ``tasks`` (per task), ``calibration`` (test-set figures
        with the bounds and whether each holds).
    """
    per_task: dict[str, Any] = {}
    delayed_all: list[float] = []
    delayed_group: dict[str, list[float]] = {"bottle": [], "box": []}
    t2m_all: list[float] = []
    t2m_half_all: list[float] = []
    speeds_all: list[float] = []
    for task in dataset.tasks:
        tr_train = dataset.of_task(task, "train")
        tr_test = dataset.of_task(task, "test")
        everything = tr_train + tr_test
        n = int(round(np.mean([t.n_samples for t in (tr_train or tr_test)])))
        entry: dict[str, Any] = {
            "n_train": len(tr_train),
            "n_test": len(tr_test),
            "duration_s": _summary([t.duration_s for t in everything]),
            "speed_factor": _summary([float(t.meta["speed_factor"]) for t in everything if t.meta.get("speed_factor") is not None]),
        }
        human = [dataset.human[t.name] for t in everything if t.name in dataset.human]
        if human:
            sp = [peak_hand_speed(h) for h in human]
            speeds_all.extend(sp)
            entry["peak_hand_speed_human_m_s"] = _summary(sp)
        entry["peak_hand_speed_robot_m_s"] = _summary([peak_hand_speed(t) for t in everything])
        for split, trajs in (("train", tr_train), ("test", tr_test)):
            if len(trajs) >= 2:
                mean = np.mean([time_normalise(hands(t), n) for t in trajs], axis=0)
                full, second = _spreads(trajs, n, mean)
                entry[f"spread_{split}_rms_hand_m"] = _summary(full)
                entry[f"spread_{split}_second_half_rms_hand_m"] = _summary(second)
        if tr_train and tr_test:
            mean = np.mean([time_normalise(hands(t), n) for t in tr_train], axis=0)
            full, second = _spreads(tr_test, n, mean)
            entry["test_to_train_mean_rms_hand_m"] = _summary(full)
            entry["test_to_train_mean_second_half_rms_hand_m"] = _summary(second)
            t2m_all.extend(full)
            t2m_half_all.extend(second)
        d = [delayed_rms_hand_distance(t, delay_s) for t in tr_test]
        entry["delayed_rms_hand_m"] = _summary(d)
        delayed_all.extend(d)
        delayed_group["bottle" if task in BOTTLE_TASKS else "box"].extend(d)
        per_task[task] = entry
    b = CALIBRATION_BOUNDS
    delayed = _summary(delayed_all)
    t2m = _summary(t2m_all)
    t2m_half = _summary(t2m_half_all)
    speeds = _summary(speeds_all)
    checks = {
        "delayed_rms_hand_in_bounds": bool(delayed.get("n") and b["delayed_rms_hand_m"][0] <= delayed["mean"] <= b["delayed_rms_hand_m"][1]),
        "test_to_train_mean_at_least": bool(t2m.get("n") and t2m["mean"] >= b["test_to_train_mean_rms_hand_m_min"]),
        "test_to_train_mean_second_half_at_least": bool(
            t2m_half.get("n") and t2m_half["mean"] >= b["test_to_train_mean_second_half_rms_hand_m_min"]
        ),
    }
    if speeds.get("n"):
        lo, hi = b["peak_hand_speed_human_m_s"]
        checks["peak_hand_speed_human_in_range"] = bool(lo <= speeds["min"] and speeds["max"] <= hi)
    calibration = {
        "split": "test",
        "delay_s": delay_s,
        "delayed_rms_hand_m": delayed,
        "delayed_rms_hand_m_by_group": {g: _summary(v) for g, v in delayed_group.items() if v},
        "test_to_train_mean_rms_hand_m": t2m,
        "test_to_train_mean_second_half_rms_hand_m": t2m_half,
        "peak_hand_speed_human_m_s": speeds,
        "bounds": {k: list(v) if isinstance(v, tuple) else v for k, v in b.items()},
        "checks": checks,
        "all_hold": all(checks.values()),
        "paper_at_1_5_s_round_trip": {"delayed_hand_box_m": 0.03, "delayed_hand_bottle_m": 0.04},
    }
    m = dataset.manifest
    return {
        "dataset": {k: m.get(k) for k in ("preset", "seed", "generator_version", "source")},
        "n_train": len(dataset.train),
        "n_test": len(dataset.test),
        "tasks": per_task,
        "calibration": calibration,
    }
