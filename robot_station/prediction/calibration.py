"""Calibration of the recognition confidence and of the novelty threshold on held-out training demos.

Leave-one-out: each training demo of a task with at least two demos is held out in turn, its task's ProMP is
refitted without it, and its prefixes covering the fractions ``phases`` of the motion are scored against every
task (eq. 8). From these held-out scores, per observed fraction:

- temperature T: the value that minimises the negative log-likelihood of the true labels under
  p(k) = softmax(-s_k / T) (temperature scaling), so the confidence is a calibrated probability;
- novelty threshold: the ``quantile`` of the held-out demos' novelty statistic (the prefix's mean negative
  log-likelihood under its recognised task, :func:`.recognition.novelty_nll`) plus ``margin`` nats. A new motion
  above it fits its best task worse than (nearly) every held-out demo fitted its own.

Both are interpolated in the observed phase at run time (the prefix's fraction under the recognised speed).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from tqdm import tqdm

from robot_station.prediction.config import PrompConfig
from robot_station.prediction.promp import TaskPromp, fit_task_promp
from robot_station.prediction.recognition import novelty_nll, score_tasks

__all__ = ["Calibration", "calibrate"]


@dataclass(frozen=True)
class Calibration:
    """Calibrated recognition parameters, per observed phase.

    Attributes:
        phases: observed fractions of the motion the calibration was made at, increasing, in (0, 1].
        temperatures: softmax temperature per phase [score units].
        thresholds: novelty threshold per phase [nats per sample and channel].
        loo_accuracy: leave-one-out recognition accuracy per phase (for the record).
        n_heldout: number of held-out demos.
        quantile, margin: how the thresholds were set.
    """

    phases: tuple[float, ...]
    temperatures: tuple[float, ...]
    thresholds: tuple[float, ...]
    loo_accuracy: tuple[float, ...]
    n_heldout: int
    quantile: float
    margin: float

    def temperature_at(self, observed_phase: float) -> float:
        return float(np.interp(observed_phase, self.phases, self.temperatures))

    def threshold_at(self, observed_phase: float) -> float:
        return float(np.interp(observed_phase, self.phases, self.thresholds))

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}

    @classmethod
    def from_dict(cls, d: Mapping) -> "Calibration":
        return cls(
            phases=tuple(d["phases"]),
            temperatures=tuple(d["temperatures"]),
            thresholds=tuple(d["thresholds"]),
            loo_accuracy=tuple(d["loo_accuracy"]),
            n_heldout=int(d["n_heldout"]),
            quantile=float(d["quantile"]),
            margin=float(d["margin"]),
        )


def _fit_temperature(scores: np.ndarray, labels: np.ndarray) -> float:
    """argmin_T of the mean NLL of the true labels under softmax(-s / T), on a log grid."""
    ref = float(np.median(np.abs(scores))) or 1.0
    grid = ref * np.geomspace(1e-3, 1e2, 161)
    best_t, best_nll = grid[-1], np.inf
    for temp in grid:
        logits = -scores / temp
        logits -= logits.max(axis=1, keepdims=True)
        lse = np.log(np.exp(logits).sum(axis=1))
        nll = float(np.mean(lse - logits[np.arange(len(labels)), labels]))
        if nll < best_nll - 1e-12:
            best_t, best_nll = float(temp), nll
    return best_t


def calibrate(
    demos_by_task: Mapping[str, Sequence[tuple[np.ndarray, np.ndarray]]],
    tasks: Sequence[TaskPromp],
    channel_scale: np.ndarray,
    config: PrompConfig,
    *,
    phases: Sequence[float] = (0.1, 0.25, 0.5, 0.75, 1.0),
    quantile: float = 0.95,
    margin: float = 0.25,
    progress: bool = False,
) -> Calibration | None:
    """Leave-one-out calibration (see the module docstring); ``None`` if no task has two demos.

    Args:
        demos_by_task: task -> demos (t_s (n,), values (n, C)), the same the library was fitted on.
        tasks: the fitted task ProMPs, in library order.
        channel_scale: the library's per-channel residual divisor (C,).
        config: the library's configuration.
        phases: observed fractions to calibrate at.
        quantile, margin: novelty threshold = quantile of the held-out novelty statistic + margin [nats].
    """
    names = [t.task for t in tasks]
    jobs = [(k, i) for k, name in enumerate(names) for i in range(len(demos_by_task[name])) if len(demos_by_task[name]) >= 2]
    if not jobs:
        return None
    scores: dict[float, list[np.ndarray]] = {f: [] for f in phases}
    nlls: dict[float, list[float]] = {f: [] for f in phases}
    labels: list[int] = []
    for k, i in tqdm(jobs, desc="calibrating (leave-one-out)", disable=not progress, unit="demo"):
        demos = list(demos_by_task[names[k]])
        t, v = demos.pop(i)
        loo = list(tasks)
        loo[k] = fit_task_promp(names[k], demos, config)
        t_rel = t - t[0]
        for f in phases:
            n = max(2, int(np.searchsorted(t_rel, f * t_rel[-1], side="right")))
            s, a = score_tasks(loo, channel_scale, config, t_rel[:n], v[:n])
            scores[f].append(s)
            kb = int(np.argmin(s))
            nlls[f].append(novelty_nll(loo[kb], float(a[kb]), t_rel[:n], v[:n], config))
        labels.append(k)
    lab = np.array(labels)
    temps, thresholds, accs = [], [], []
    for f in phases:
        s = np.array(scores[f])  # (n_heldout, K)
        temps.append(_fit_temperature(s, lab))
        thresholds.append(float(np.quantile(nlls[f], quantile) + margin))
        accs.append(float(np.mean(np.argmin(s, axis=1) == lab)))
    return Calibration(
        phases=tuple(float(f) for f in phases),
        temperatures=tuple(temps),
        thresholds=tuple(thresholds),
        loo_accuracy=tuple(accs),
        n_heldout=len(lab),
        quantile=quantile,
        margin=margin,
    )
