"""Operator datasets beside real human motion: the realism statistics of both, the ranges each must meet.

A dataset becomes demos through :func:`dataset_demos`: per trajectory, both hands' x y z (6 coordinates) of the
human-space motion when the dataset has it (``human/``), else of the robot-space commands, with the trajectory's
split and speed factor. Datasets of one preset (several seeds) are pooled: the demos of a task from every seed
form one task group (seeds differ only in their random draws), then the median over tasks is taken. (With the
6 training demos of one seed, the leave-one-out conditioning has 5 demos to learn from and is biased toward 0:
on the same 24 PickBoxMid motions, 0.50 pooled against a median of 0.01 over groups of 6.)
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from operator_station.realism.statistics import STATISTICS, Demo, RealismConfig, demo_set_statistics
from shared.channels import LEFT_HAND, RIGHT_HAND
from shared.dataset import Dataset

__all__ = ["GENERATED_RANGES", "GOALS_SPREAD_MAX", "REAL_RANGES", "REAL_TOLERANCE", "dataset_demos", "realism_report"]

#: what a generated dataset must show (issue 14), per statistic (low, high); None: unbounded on that side
GENERATED_RANGES: Mapping[str, tuple[float | None, float | None]] = {
    "sd_log_duration": (0.08, 0.16),
    "half_duration_corr": (0.2, 0.5),
    "sd_log_second_half_given_first": (0.08, 0.13),
    "hold_cv": (0.12, 0.20),
    "movement_cv": (0.10, 0.20),
    "second_half_explained": (0.2, None),
    "spread_over_path": (0.03, 0.07),
    "sd_peak_count": (0.6, 1.2),
    "rest_over_peak_speed": (None, 0.01),
    "duration_path_corr": (0.3, 0.7),
    "timing_jitter": (0.025, None),
}
#: the Goals preset's goals move between demos: its spread may reach this
GOALS_SPREAD_MAX = 0.15
#: the real-data values the issue's table reports (range over its real sets)
REAL_RANGES: Mapping[str, tuple[float, float]] = {
    "sd_log_duration": (0.09, 0.14),
    "half_duration_corr": (0.2, 0.5),
    "sd_log_second_half_given_first": (0.10, 0.13),
    "hold_cv": (0.15, 0.15),
    "movement_cv": (0.13, 0.20),
    "second_half_explained": (0.12, 0.48),
    "spread_over_path": (0.033, 0.071),
    "sd_peak_count": (1.0, 1.2),
    "rest_over_peak_speed": (0.001, 0.003),
    "duration_path_corr": (0.36, 0.73),
}
#: how far outside the table's real-data range a real set's figure may lie
REAL_TOLERANCE = 0.03


def dataset_demos(ds: Dataset) -> list[Demo]:
    """Both hands (6 coordinates) of every trajectory of ``ds`` as demos (human space when present)."""
    out = []
    for tr in ds.train + ds.test:
        src = ds.human.get(tr.name, tr)
        x = np.concatenate([src.select(LEFT_HAND), src.select(RIGHT_HAND)], axis=1)
        rate = 1.0 / float(np.median(np.diff(src.t_s)))
        sf = tr.meta.get("speed_factor")
        out.append(Demo(str(tr.task), x, rate, split=str(tr.meta.get("split", "train")),
                        speed_factor=float(sf) if sf is not None else None, name=tr.name))  # fmt: skip
    return out


def _inside(v: float | None, lo: float | None, hi: float | None) -> bool:
    return v is not None and (lo is None or v >= lo) and (hi is None or v <= hi)


def _generated_checks(preset: str, median: Mapping[str, float | None]) -> dict[str, bool]:
    checks = {}
    for s, (lo, hi) in GENERATED_RANGES.items():
        if s == "spread_over_path" and preset == "goals":
            lo, hi = None, GOALS_SPREAD_MAX
        checks[s] = _inside(median.get(s), lo, hi)
    return checks


def _real_checks(median: Mapping[str, float | None]) -> dict[str, bool]:
    return {s: _inside(median.get(s), lo - REAL_TOLERANCE, hi + REAL_TOLERANCE)
            for s, (lo, hi) in REAL_RANGES.items() if median.get(s) is not None}  # fmt: skip


def realism_report(datasets: Mapping[str, Sequence[Dataset]], real: Mapping[str, Sequence[Demo]],
                   cfg: RealismConfig = RealismConfig()) -> dict[str, Any]:  # fmt: skip
    """The realism JSON: per dataset group (e.g. a preset over seeds) each statistic beside the real sets'.

    Args:
        datasets: group name (preset) -> its datasets (seeds), pooled.
        real: real set name -> its demos.
        cfg: the estimator's parameters.

    Returns:
        {"method": cfg, "real": {set: {"median", "tasks", "checks", "all_hold"}}, "datasets": {group:
        {"statistics": {stat: {"value", "real": {set: value}, "range"}}, "checks", "all_hold", "seeds",
        "generator_version"}}, "all_hold"}.
    """
    from dataclasses import asdict

    real_out = {}
    for name, demos in real.items():
        st = demo_set_statistics(demos, cfg)
        checks = _real_checks(st["median"])
        real_out[name] = {"median": st["median"], "tasks": st["tasks"], "checks": checks, "all_hold": all(checks.values()),
                          "table_range": {s: list(r) for s, r in REAL_RANGES.items()}, "tolerance": REAL_TOLERANCE}  # fmt: skip
    groups_out = {}
    for group, dss in datasets.items():
        pooled: dict[str, list[Demo]] = {}
        for i, ds in enumerate(dss):
            for d in dataset_demos(ds):
                pooled.setdefault(d.task, []).append(d)
        st = demo_set_statistics([], cfg, groups=pooled)
        preset = str(dss[0].manifest.get("preset", group))
        checks = _generated_checks(preset, st["median"])
        stats = {}
        for s in STATISTICS:
            lo, hi = GENERATED_RANGES[s]
            if s == "spread_over_path" and preset == "goals":
                lo, hi = None, GOALS_SPREAD_MAX
            stats[s] = {"value": st["median"][s], "real": {n: r["median"].get(s) for n, r in real_out.items()},
                        "range": [lo, hi]}  # fmt: skip
        groups_out[group] = {
            "preset": preset,
            "generator_version": sorted({str(d.manifest.get("generator_version")) for d in dss}),
            "seeds": [d.manifest.get("seed") for d in dss],
            "statistics": stats,
            "checks": checks,
            "all_hold": all(checks.values()),
            "tasks": st["tasks"],
        }
    return {
        "method": asdict(cfg),
        "real": real_out,
        "datasets": groups_out,
        "all_hold": all(g["all_hold"] for g in groups_out.values()),
    }
