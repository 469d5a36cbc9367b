"""The paper's Fig. 4 protocol, reported beside ours by ``teleop experiment prediction``.

Our Fig. 4 (:mod:`lab.experiments.prediction`) is the RMS hand error over the *not yet observed remainder* of a
test motion, the predictor given no duration. The paper's figure is measured differently: on the BottleTable
test trajectories, as "the Euclidean distance between the predicted trajectory and the reference trajectory"
over the *whole* trajectory, and the authors' code normalises the trajectories' lengths (the duration is known).
The two are not the same figure, so this module computes the paper's one on the same motions:

* ``given``: the speed set from the true duration (alpha = D_task / D_true, the time normalisation of the
  authors' code), the task recognised at 10 % (eq. 8);
* ``estimated``: the speed as recognised at 10 % (the duration estimated, as on the robot);

each for the paper's predictor (per-channel eq. 9, single speed) conditioned on the observed fraction ("prior":
no observation, "recognition": 10 %, "1/4", "1/2", "whole"), error = RMS over all samples of the motion of the
Euclidean hand distance, mean of the two hands [cm]. The paper's values: about 0.5 cm after half the motion
(Goals about 1 cm; METHOD.md).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Mapping, Sequence

import numpy as np

from robot_station.prediction.metrics import hand_rms_cm
from robot_station.prediction.predictor import PrompPredictor
from robot_station.prediction.recognition import Recognition
from robot_station.prediction.task_library import TaskLibrary
from shared.trajectory import Trajectory

__all__ = ["PAPER_FIG4_HALF_CM", "PROTOCOL_TASK", "paper_protocol_motion", "summarise_paper_protocol"]

#: the paper's hand error after half the motion, by dataset [cm] (METHOD.md: about 0.5 cm, Goals about 1 cm)
PAPER_FIG4_HALF_CM: dict[str, float] = {"multiple-tasks": 0.5, "goals": 1.0}
#: the task whose test trajectories the paper's figure uses
PROTOCOL_TASK = "BottleTable"
_OBSERVED: dict[str, float] = {"recognition": 0.1, "1/4": 0.25, "1/2": 0.5, "whole": 1.0}
STAGES: tuple[str, ...] = ("prior", *_OBSERVED)


def _n_observed(tr: Trajectory, fraction: float) -> int:
    return max(2, int(np.searchsorted(tr.t_s, fraction * tr.duration_s, side="right")))


def _with_true_duration(lib: TaskLibrary, rec: Recognition, duration_s: float) -> Recognition:
    """``rec`` with the speed that makes its task last ``duration_s`` [s] (the authors' time normalisation)."""
    d_task = lib.task(rec.task).duration_s
    return replace(rec, alpha=d_task / duration_s, duration_s=duration_s)


def paper_protocol_motion(lib: TaskLibrary, tr: Trajectory, rec_10: Recognition) -> dict[str, dict[str, float]]:
    """Whole-trajectory hand error [cm] of one test motion (onset at 0 s) per duration mode and stage.

    Args:
        lib: the task library.
        tr: the test motion (its boundaries known: samples from the onset to the end).
        rec_10: the recognition on its first 10 %.

    Returns:
        ``{"given": {stage: cm}, "estimated": {stage: cm}}``.
    """
    pred = PrompPredictor(lib, speed_spread=0.0, future_sd=0.0)
    out: dict[str, dict[str, float]] = {}
    for mode, rec in (("given", _with_true_duration(lib, rec_10, tr.duration_s)), ("estimated", rec_10)):
        errs: dict[str, float] = {}
        p = pred.predict(tr.t_s[:1], tr.values[:1], tr.t_s, recognition=rec, condition=False, t_onset_s=0.0)
        errs["prior"] = hand_rms_cm(p.mean, tr.values, tr.channels)
        for stage, f in _OBSERVED.items():
            k = _n_observed(tr, f) if f < 1.0 else tr.n_samples
            p = pred.predict(tr.t_s[:k], tr.values[:k], tr.t_s, recognition=rec, t_onset_s=0.0)
            errs[stage] = hand_rms_cm(p.mean, tr.values, tr.channels)
        out[mode] = errs
    return out


def summarise_paper_protocol(per_preset: Mapping[str, Sequence[dict[str, dict[str, float]]]]) -> dict[str, Any]:
    """Mean over motions per preset, mode and stage [cm], with the count and the paper's value beside."""
    res: dict[str, Any] = {"task": PROTOCOL_TASK, "stages": list(STAGES), "paper_half_cm": PAPER_FIG4_HALF_CM,
                           "presets": {}}  # fmt: skip
    for preset, motions in per_preset.items():
        if not motions:
            continue
        res["presets"][preset] = {
            mode: {stage: float(np.mean([m[mode][stage] for m in motions])) for stage in STAGES}
            for mode in ("given", "estimated")
        }
        res["presets"][preset]["n_motions"] = len(motions)
        res["presets"][preset]["paper_half_cm"] = PAPER_FIG4_HALF_CM.get(preset)
    return res


def plot_paper_protocol(path: str, summary: dict[str, Any]) -> None:
    """The paper's-protocol figure: error over the whole trajectory per stage, duration given and estimated, one
    panel per dataset, the paper's value after half the motion drawn beside (needs the ``plot`` extra)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    presets = list(summary["presets"])
    if not presets:
        return
    fig, axes = plt.subplots(1, len(presets), figsize=(4.2 * len(presets), 3.6), squeeze=False)
    x = np.arange(len(STAGES))
    for ax, preset in zip(axes[0], presets):
        s = summary["presets"][preset]
        for mode, style in (("given", "o-"), ("estimated", "s--")):
            ax.plot(x, [s[mode][st] for st in STAGES], style, label=f"duration {mode}")
        if s.get("paper_half_cm") is not None:
            ax.plot([STAGES.index("1/2")], [s["paper_half_cm"]], "r*", ms=12, label="paper (Fig. 4)")
        ax.set_xticks(x, STAGES)
        ax.set_title(f"{preset}: {summary['task']} (n = {s['n_motions']})", fontsize=9)
        ax.set_ylabel("hand RMS over the whole trajectory [cm]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Fig. 4 by the paper's protocol (the paper's predictor; whole trajectory)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
