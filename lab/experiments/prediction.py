"""``teleop experiment prediction``: the paper's prediction experiments (Fig. 4 and Fig. 5) on our datasets.

Fig. 4 — for every test motion (boundaries known, onset at 0 s), recognition on the first 10 % of its duration,
then the RMS hand error (cm) and posture error (deg) over the not-yet-observed remainder after conditioning on
the observed fraction f: "prior" (the recognised task's mean at the recognised speed, over the whole motion),
"recognition" (f = 0.1), f = 0.25, f = 0.5, "whole" (f = 1, error over the whole motion). Variants:
``paper`` (recognise once at 10 %, per-channel conditioning), ``rerecognize`` (task and speed re-estimated on the
whole observed prefix), ``correlated`` (re-recognition + full covariance across channels), ``speed_mixture``
(re-recognition + the prediction averaged over speeds alpha x exp(u), u in [-0.1, 0.1], and over the future
rates of :mod:`.future_timing`: the robot station's configuration).

Fig. 5 — along every test motion, every 0.1 s from the recognition point to the end minus the horizon, the point
predicted 1 s and 2 s ahead from the samples received so far, per coordinate of each hand: ProMP (the online
predictor as the robot station runs it), the paper's LSTM, constant velocity, and "delayed" (the newest sample:
what the robot does without prediction); also the ProMP without re-recognition and speed mixture
(``promp_paper``) and without the speed mixture (``promp_single_speed``). Per test motion, the mean absolute error per coordinate [cm];
Mann-Whitney U tests over (motion, coordinate) samples, the LSTM averaged over its seeds per motion, and the
paper's way (seeds as separate samples).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Sequence

import numpy as np
from tqdm import tqdm

from robot_station.prediction.baselines.constant_velocity import ConstantVelocity
from robot_station.prediction.baselines.hold_last import HoldLast
from robot_station.prediction.blas_threads import rerun_single_threaded
from robot_station.prediction.config import OnlineConfig, PrompConfig
from robot_station.prediction.metrics import hand_rms_cm, posture_rms_deg
from lab.experiments.datasets import iter_datasets
from lab.experiments.paper_fig4 import PROTOCOL_TASK, paper_protocol_motion, plot_paper_protocol, summarise_paper_protocol
from robot_station.prediction.motions import motion_segment
from robot_station.prediction.online import OnlinePredictor
from robot_station.prediction.predictor import PrompPredictor
from robot_station.prediction.recognition import Recognition
from robot_station.prediction.task_library import TaskLibrary, group_by_task
from shared.channels import HAND_CHANNELS
from shared.errors import ConfigError
from shared.trajectory import Trajectory

__all__ = ["ExperimentConfig", "run", "main", "recognition_confusion", "FRACTIONS", "VARIANTS"]

FRACTIONS: tuple[str, ...] = ("prior", "recognition", "1/4", "1/2", "whole")
_FRACTION_VALUE = {"recognition": 0.1, "1/4": 0.25, "1/2": 0.5, "whole": 1.0}
VARIANTS: tuple[str, ...] = ("paper", "rerecognize", "correlated", "speed_mixture")


@dataclass(frozen=True)
class ExperimentConfig:
    """Attributes:
    out_dir: where results.json and the PNG figures go.
    dataset_dir: dataset directory (or a directory of datasets); None generates presets x seeds.
    presets, seeds: which datasets.
    generator: operator model version of generated datasets (default: the newest).
    recognition_fraction: fraction of each test motion's duration observed before recognition (0.1).
    horizons_s: Fig. 5 horizons [s].
    eval_rate_hz: rate of the Fig. 5 evaluation points [Hz].
    lstm_seeds, lstm_epochs: LSTM replicates and training passes.
    with_lstm: train and evaluate the LSTM (needs torch).
    promp: library parameters; online: the robot station's per-tick configuration (Fig. 5).
    main_variant: the Fig. 4 variant reported as ``hand_rms_cm``.
    novelty_check: leave-one-task-out test of the novelty signal (datasets with at least 3 tasks).
    """

    out_dir: str
    dataset_dir: str | None = None
    presets: tuple[str, ...] = ("multiple-tasks", "obstacles", "goals")
    seeds: tuple[int, ...] = (0, 1, 2)
    generator: str = "2.0.0"
    recognition_fraction: float = 0.1
    horizons_s: tuple[float, ...] = (1.0, 2.0)
    eval_rate_hz: float = 10.0
    lstm_seeds: tuple[int, ...] = tuple(range(10))
    lstm_epochs: int = 20
    with_lstm: bool = True
    promp: PrompConfig = field(default_factory=PrompConfig)
    online: OnlineConfig = field(default_factory=OnlineConfig)
    main_variant: str = "speed_mixture"
    novelty_check: bool = True

    def __post_init__(self) -> None:
        if not 0 < self.recognition_fraction < 1:
            raise ConfigError(f"recognition_fraction must be in (0, 1), got {self.recognition_fraction!r}")
        if self.main_variant not in VARIANTS:
            raise ConfigError(f"main_variant must be one of {VARIANTS}, got {self.main_variant!r}")


def _prefix(tr: Trajectory, frac: float) -> int:
    """Number of samples with t <= frac x duration (at least 2)."""
    return max(2, int(np.searchsorted(tr.t_s, frac * tr.duration_s, side="right")))


# ------------------------------------------------------------------------------------------------ Fig. 4
def recognize_early(lib: TaskLibrary, tr: Trajectory, cfg: ExperimentConfig) -> Recognition:
    """The recognition on the first ``cfg.recognition_fraction`` of a test motion (eq. 8)."""
    n_rec = _prefix(tr, cfg.recognition_fraction)
    return lib.recognize(tr.t_s[:n_rec], tr.values[:n_rec])


def fig4_motion(lib: TaskLibrary, tr: Trajectory, cfg: ExperimentConfig, rec: Recognition | None = None) -> dict[str, Any]:
    """Errors of one test motion for every variant and fraction, plus the recognition at 10 % (``rec``, made here
    when not given)."""
    rec = rec if rec is not None else recognize_early(lib, tr, cfg)
    out: dict[str, Any] = {
        "task": tr.task,
        "recognised": rec.task,
        "correct": rec.task == tr.task,
        "confidence": rec.confidence,
        "novelty": rec.novelty,
        "is_novel": rec.is_novel,
        "alpha": rec.alpha,
        "duration_s": tr.duration_s,
        "duration_estimated_s": rec.duration_s,
        "hand_cm": {},
        "posture_deg": {},
        "rerecognised_correct": {},
    }
    preds = {
        "paper": PrompPredictor(lib, speed_spread=0.0, future_sd=0.0),
        "rerecognize": PrompPredictor(lib, speed_spread=0.0, future_sd=0.0),
        "correlated": PrompPredictor(lib, correlated=True, speed_spread=0.0, future_sd=0.0),
        "speed_mixture": PrompPredictor(lib, speed_spread=cfg.online.speed_spread, n_speeds=cfg.online.n_speeds,
                                        future_sd=cfg.online.future_sd, n_future=cfg.online.n_future),
    }
    for variant, pred in preds.items():
        hand, post = {}, {}
        for f in FRACTIONS:
            if f == "prior":
                rem = slice(0, tr.n_samples)
                p = pred.predict(tr.t_s[:1], tr.values[:1], tr.t_s, recognition=rec, condition=False, t_onset_s=0.0)
            else:
                k = _prefix(tr, _FRACTION_VALUE[f]) if f != "whole" else tr.n_samples
                rem = slice(0, tr.n_samples) if f == "whole" else slice(k, tr.n_samples)
                r = rec if variant == "paper" or f == "recognition" else None
                p = pred.predict(tr.t_s[:k], tr.values[:k], tr.t_s[rem], recognition=r, t_onset_s=0.0)
                if variant == "rerecognize":
                    out["rerecognised_correct"][f] = p.recognition.task == tr.task
            hand[f] = hand_rms_cm(p.mean, tr.values[rem], tr.channels)
            post[f] = posture_rms_deg(p.mean, tr.values[rem], tr.channels)
        out["hand_cm"][variant] = hand
        out["posture_deg"][variant] = post
    return out


# ------------------------------------------------------------------------------------------------ Fig. 5
def _eval_times(tr: Trajectory, cfg: ExperimentConfig, horizon_s: float) -> np.ndarray:
    t0 = cfg.recognition_fraction * tr.duration_s
    return np.arange(np.ceil(t0 * cfg.eval_rate_hz) / cfg.eval_rate_hz, tr.duration_s - horizon_s + 1e-9, 1.0 / cfg.eval_rate_hz)


def fig5_promp(lib: TaskLibrary, tr: Trajectory, cfg: ExperimentConfig, online: OnlineConfig) -> dict[float, np.ndarray]:
    """Mean absolute error per hand coordinate (6,) [cm] of the online predictor, per horizon."""
    hand = [tr.channels.index(c) for c in HAND_CHANNELS]
    op = OnlinePredictor(lib, online, auto_recognize=False)
    op.reset(t_onset_s=0.0)
    t_rec = cfg.recognition_fraction * tr.duration_s
    evals = {h: _eval_times(tr, cfg, h) for h in cfg.horizons_s}
    errs: dict[float, list[np.ndarray]] = {h: [] for h in cfg.horizons_s}
    next_eval = {h: 0 for h in cfg.horizons_s}
    last_rec = -np.inf
    for i in range(tr.n_samples):
        t = float(tr.t_s[i])
        op.add_sample(t, tr.values[i])
        if t + 1e-9 >= t_rec:
            if op.recognition is None or (online.rerecognize_every_s > 0 and t - last_rec >= online.rerecognize_every_s):
                op.recognize()
                last_rec = t
        t_next = float(tr.t_s[i + 1]) if i + 1 < tr.n_samples else np.inf
        for h in cfg.horizons_s:
            ev = evals[h]
            while next_eval[h] < ev.shape[0] and ev[next_eval[h]] < t_next - 1e-9:
                te = float(ev[next_eval[h]])
                if op.recognition is not None:
                    p = op.predict(te + h)
                    errs[h].append(np.abs(p.values[hand] - tr.at(te + h)[hand]))
                next_eval[h] += 1
    return {h: 100.0 * np.mean(e, axis=0) if e else np.full(6, np.nan) for h, e in errs.items()}


def fig5_baseline(tr: Trajectory, cfg: ExperimentConfig, horizon_s: float, method: str) -> np.ndarray:
    """Mean absolute error per hand coordinate (6,) [cm] of "delayed" or "constant_velocity"."""
    hand = [tr.channels.index(c) for c in HAND_CHANNELS]
    model = HoldLast() if method == "delayed" else ConstantVelocity()
    errs = []
    for te in _eval_times(tr, cfg, horizon_s):
        k = int(np.searchsorted(tr.t_s, te + 1e-9, side="right"))
        y = model.predict(tr.t_s[:k], tr.values[:k, hand], np.array([te + horizon_s]))[0]
        errs.append(np.abs(y - tr.at(te + horizon_s)[hand]))
    return 100.0 * np.mean(errs, axis=0)


def fig5_lstm(model, tests: Sequence[Trajectory], cfg: ExperimentConfig, horizon_s: float) -> np.ndarray:
    """Per seed and test motion, mean absolute error per hand coordinate [cm], shape (S, n_test, 6)."""
    from robot_station.prediction.baselines.lstm import context_windows

    hand = [tests[0].channels.index(c) for c in HAND_CHANNELS]
    out = []
    for tr in tests:
        te = _eval_times(tr, cfg, horizon_s)
        win = context_windows(tr.t_s, tr.values[:, hand], te, model.config.window, model.config.rate_hz)
        pred = model.forecast_windows(win)[:, :, -1, :]  # (S, n_eval, 6): the point horizon_s ahead
        truth = tr.at(te + horizon_s)[:, hand]
        out.append(100.0 * np.abs(pred - truth[None]).mean(axis=1))
    return np.stack(out, axis=1)


# ------------------------------------------------------------------------------------------------ novelty
def novelty_check(train: Sequence[Trajectory], tests: Sequence[Trajectory], cfg: ExperimentConfig) -> dict[str, dict[str, list[bool]]]:
    """Leave-one-task-out: for each task, a library trained without it; its test motions should be flagged
    novel (detections), the other tasks' test motions not (false alarms). At 10 % and 50 % of each motion."""
    by_task = group_by_task(train)
    out: dict[str, dict[str, list[bool]]] = {f"{f:g}": {"detected": [], "false_alarm": []} for f in (cfg.recognition_fraction, 0.5)}
    if len(by_task) < 3:
        return out
    for held in by_task:
        lib = TaskLibrary.fit({k: v for k, v in by_task.items() if k != held}, config=cfg.promp)
        for tr in tests:
            for f in (cfg.recognition_fraction, 0.5):
                n = _prefix(tr, f)
                rec = lib.recognize(tr.t_s[:n], tr.values[:n])
                out[f"{f:g}"]["detected" if tr.task == held else "false_alarm"].append(rec.is_novel)
    return out


# ------------------------------------------------------------------------------------------------ driver
def _summary(values: Sequence[float]) -> dict[str, float]:
    v = np.asarray(values, dtype=float)
    return {"mean": float(np.mean(v)), "min": float(np.min(v)), "max": float(np.max(v)), "median": float(np.median(v)), "n": int(v.size)}


def run(cfg: ExperimentConfig, *, progress: bool = True) -> dict[str, Any]:
    """Run both experiments; write ``results.json`` and the figures into ``cfg.out_dir``; return the results."""
    from scipy.stats import mannwhitneyu

    os.makedirs(cfg.out_dir, exist_ok=True)
    t_start = time.perf_counter()
    per_motion: dict[str, list[dict]] = {p: [] for p in cfg.presets}
    f5: dict[str, dict[str, dict[str, list]]] = {
        p: {str(h): {"promp": [], "promp_paper": [], "promp_single_speed": [], "delayed": [], "constant_velocity": [], "lstm": []} for h in cfg.horizons_s}
        for p in cfg.presets
    }
    seeds_seen: dict[str, list[int]] = {p: [] for p in cfg.presets}
    paper_protocol: dict[str, list[dict[str, dict[str, float]]]] = {p: [] for p in cfg.presets}
    novelty: dict[str, dict[str, dict[str, list[bool]]]] = {}
    timing: dict[str, float] = {"fit_s": 0.0, "fig4_s": 0.0, "fig5_promp_s": 0.0, "lstm_train_s": 0.0}
    paper_online = OnlineConfig(correlated=False, rerecognize_every_s=0.0, speed_spread=0.0, future_sd=0.0)
    single_online = replace(cfg.online, speed_spread=0.0)
    for preset, seed, ds in iter_datasets(cfg.dataset_dir, cfg.presets, cfg.seeds, cfg.generator):
        seeds_seen[preset].append(seed)
        train = [motion_segment(t) for t in ds.train]
        tests = [motion_segment(t) for t in ds.test]
        t0 = time.perf_counter()
        lib = TaskLibrary.fit(group_by_task(train), config=cfg.promp, meta={"preset": preset, "seed": seed})
        timing["fit_s"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        for tr in tqdm(tests, desc=f"{preset} seed {seed}: Fig. 4", disable=not progress, unit="motion"):
            rec = recognize_early(lib, tr, cfg)
            m = fig4_motion(lib, tr, cfg, rec)
            m["seed"] = seed
            per_motion[preset].append(m)
            if tr.task == PROTOCOL_TASK:  # the paper's Fig. 4 protocol on the same motions and recognition
                paper_protocol[preset].append(paper_protocol_motion(lib, tr, rec))
        timing["fig4_s"] += time.perf_counter() - t0
        if cfg.novelty_check:
            nc = novelty_check(train, tests, cfg)
            acc = novelty.setdefault(preset, {f: {"detected": [], "false_alarm": []} for f in nc})
            for f, d in nc.items():
                for k2, v in d.items():
                    acc[f][k2].extend(v)
        t0 = time.perf_counter()
        for tr in tqdm(tests, desc=f"{preset} seed {seed}: Fig. 5 ProMP", disable=not progress, unit="motion"):
            e = fig5_promp(lib, tr, cfg, cfg.online)
            ep = fig5_promp(lib, tr, cfg, paper_online)
            es = fig5_promp(lib, tr, cfg, single_online)
            for h in cfg.horizons_s:
                f5[preset][str(h)]["promp"].append(e[h].tolist())
                f5[preset][str(h)]["promp_paper"].append(ep[h].tolist())
                f5[preset][str(h)]["promp_single_speed"].append(es[h].tolist())
                f5[preset][str(h)]["delayed"].append(fig5_baseline(tr, cfg, h, "delayed").tolist())
                f5[preset][str(h)]["constant_velocity"].append(fig5_baseline(tr, cfg, h, "constant_velocity").tolist())
        timing["fig5_promp_s"] += time.perf_counter() - t0
        if cfg.with_lstm:
            from robot_station.prediction.baselines.lstm import LstmConfig, LstmForecaster

            hand_train = {
                task: [Trajectory(t.t_s, t.select(HAND_CHANNELS), HAND_CHANNELS, t.task, t.name) for t in trs]
                for task, trs in group_by_task(train).items()
            }
            for h in cfg.horizons_s:
                t0 = time.perf_counter()
                model = LstmForecaster(LstmConfig(horizon_s=h, epochs=cfg.lstm_epochs, seeds=cfg.lstm_seeds), progress=progress)
                model.fit(hand_train)
                timing["lstm_train_s"] += time.perf_counter() - t0
                f5[preset][str(h)]["lstm"].append(fig5_lstm(model, tests, cfg, h).tolist())  # (S, n_test, 6)
    results = _assemble(cfg, per_motion, f5, seeds_seen, mannwhitneyu)
    results["novelty_unseen_task"] = {
        p: {
            f: {
                "detection_rate": float(np.mean(d["detected"])) if d["detected"] else None,
                "false_alarm_rate": float(np.mean(d["false_alarm"])) if d["false_alarm"] else None,
                "n_unseen": len(d["detected"]),
                "n_known": len(d["false_alarm"]),
            }
            for f, d in nd.items()
        }
        for p, nd in novelty.items()
    }
    results["fig4_paper_protocol"] = summarise_paper_protocol(paper_protocol)
    timing["total_s"] = time.perf_counter() - t_start
    results["timing_s"] = timing
    with open(os.path.join(cfg.out_dir, "results.json"), "w", encoding="utf-8") as fh:
        json.dump(results, fh, indent=1)
    _plots(cfg, per_motion, f5, results)
    plot_paper_protocol(os.path.join(cfg.out_dir, "fig4_paper_protocol.png"), results["fig4_paper_protocol"])
    return results


def recognition_confusion(motions: Sequence[dict[str, Any]]) -> dict[str, dict[str, int]]:
    """Confusion counts of the recognition at the recognition point: true task -> recognised task -> number of
    test motions (every true task listed, its correct count included)."""
    out: dict[str, dict[str, int]] = {}
    for m in motions:
        row = out.setdefault(m["task"], {})
        row[m["recognised"]] = row.get(m["recognised"], 0) + 1
    return {t: dict(sorted(r.items(), key=lambda kv: -kv[1])) for t, r in out.items()}


def _assemble(cfg, per_motion, f5, seeds_seen, mannwhitneyu) -> dict[str, Any]:
    res: dict[str, Any] = {
        # directories by their last component only: results files travel between machines
        "config": {
            k: (asdict(v) if hasattr(v, "__dataclass_fields__") else (os.path.basename(os.path.normpath(v)) if k.endswith("_dir") and v else v))
            for k, v in cfg.__dict__.items()
        },
        "main_variant": cfg.main_variant,
        "seeds": seeds_seen,
        "hand_rms_cm": {},
        "hand_rms_cm_per_task": {},
        "hand_rms_cm_by_variant": {},
        "posture_rms_deg": {},
        "posture_rms_deg_by_variant": {},
        "recognition_accuracy": {},
        "recognition_accuracy_per_seed": {},
        "recognition_confusion": {},
        "recognition_confidence": {},
        "novelty_rate": {},
        "duration_error_rel": {},
        "horizon_error_cm": {},
        "u_tests": {},
    }
    for preset, motions in per_motion.items():
        if not motions:
            continue
        res["recognition_accuracy"][preset] = float(np.mean([m["correct"] for m in motions]))
        res["recognition_accuracy_per_seed"][preset] = {
            str(s): float(np.mean([m["correct"] for m in motions if m["seed"] == s])) for s in seeds_seen[preset]
        }
        res["recognition_confusion"][preset] = recognition_confusion(motions)
        conf_ok = [m["confidence"] for m in motions if m["correct"]]
        conf_bad = [m["confidence"] for m in motions if not m["correct"]]
        res["recognition_confidence"][preset] = {
            "mean_when_correct": float(np.mean(conf_ok)) if conf_ok else None,
            "mean_when_wrong": float(np.mean(conf_bad)) if conf_bad else None,
            "accuracy_when_confident": float(np.mean([m["correct"] for m in motions if m["confidence"] >= cfg.online.min_confidence]))
            if any(m["confidence"] >= cfg.online.min_confidence for m in motions) else None,
            "fraction_confident": float(np.mean([m["confidence"] >= cfg.online.min_confidence for m in motions])),
            "brier": float(np.mean([(m["confidence"] - float(m["correct"])) ** 2 for m in motions])),
        }
        res["novelty_rate"][preset] = float(np.mean([m["is_novel"] for m in motions]))
        res.setdefault("recognition_accuracy_rerecognised", {})[preset] = {
            f: float(np.mean([m["rerecognised_correct"][f] for m in motions])) for f in FRACTIONS if f not in ("prior",)
        }
        res["duration_error_rel"][preset] = float(np.median([abs(m["duration_estimated_s"] / m["duration_s"] - 1) for m in motions]))
        for key, src in (("hand_rms_cm", "hand_cm"), ("posture_rms_deg", "posture_deg")):
            by_var = {v: {f: _summary([m[src][v][f] for m in motions]) for f in FRACTIONS} for v in VARIANTS}
            res[key + "_by_variant"][preset] = by_var
            res[key][preset] = by_var[cfg.main_variant]
        tasks = sorted({m["task"] for m in motions})
        res["hand_rms_cm_per_task"][preset] = {
            t: {f: float(np.mean([m["hand_cm"][cfg.main_variant][f] for m in motions if m["task"] == t])) for f in FRACTIONS} for t in tasks
        }
        res["horizon_error_cm"][preset] = {}
        res["u_tests"][preset] = {}
        for h, d in f5[preset].items():
            key = f"{float(h):g}s"
            samples = {k: np.asarray(v, dtype=float).reshape(-1, 6) for k, v in d.items() if k != "lstm" and v}
            lstm_seeds = None
            if d["lstm"]:
                lstm = np.concatenate([np.asarray(x) for x in d["lstm"]], axis=1)  # (S, n_test_total, 6)
                samples["lstm"] = lstm.mean(axis=0)
                lstm_seeds = lstm.reshape(-1, 6)
            res["horizon_error_cm"][preset][key] = {
                k: {"median": float(np.nanmedian(v)), "mean": float(np.nanmean(v)), "per_coordinate_mean": np.nanmean(v, axis=0).tolist()}
                for k, v in samples.items()
            }
            tests = {}
            pr = samples["promp"].reshape(-1)
            pr = pr[np.isfinite(pr)]
            for other in ("lstm", "delayed", "constant_velocity", "promp_paper", "promp_single_speed"):
                if other in samples:
                    o = samples[other].reshape(-1)
                    tests[f"promp_vs_{other}"] = {
                        "p_two_sided": float(mannwhitneyu(pr, o[np.isfinite(o)], alternative="two-sided").pvalue),
                        "p_promp_less": float(mannwhitneyu(pr, o[np.isfinite(o)], alternative="less").pvalue),
                    }
            if lstm_seeds is not None:
                tests["promp_vs_lstm_seeds_separate"] = {
                    "p_two_sided": float(mannwhitneyu(pr, lstm_seeds.reshape(-1), alternative="two-sided").pvalue),
                    "p_promp_less": float(mannwhitneyu(pr, lstm_seeds.reshape(-1), alternative="less").pvalue),
                }
            res["u_tests"][preset][key] = tests
    return res


def _plots(cfg: ExperimentConfig, per_motion, f5, results) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    presets = [p for p in cfg.presets if per_motion[p]]
    fig, axes = plt.subplots(2, len(presets), figsize=(4.2 * len(presets), 6.5), squeeze=False)
    x = np.arange(len(FRACTIONS))
    for j, preset in enumerate(presets):
        for i, (key, unit) in enumerate((("hand_rms_cm_by_variant", "hand RMS error [cm]"), ("posture_rms_deg_by_variant", "posture RMS error [deg]"))):
            ax = axes[i, j]
            for v in VARIANTS:
                s = results[key][preset][v]
                mean = [s[f]["mean"] for f in FRACTIONS]
                (line,) = ax.plot(x, mean, marker="o", lw=2 if v == cfg.main_variant else 1, label=v)
                if v == cfg.main_variant:
                    lo, hi = [s[f]["min"] for f in FRACTIONS], [s[f]["max"] for f in FRACTIONS]
                    ax.fill_between(x, lo, hi, alpha=0.2, color=line.get_color())
            ax.set_xticks(x, FRACTIONS, fontsize=8)
            ax.set_ylabel(unit)
            ax.set_title(preset if i == 0 else "")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Fig. 4: RMS error over the unobserved remainder\n(mean over test motions; band: min-max, main variant)", fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(cfg.out_dir, "fig4_prediction_error.png"), dpi=110)
    plt.close(fig)
    coords = [c.replace("_hand_", " ") for c in HAND_CHANNELS]
    for preset in presets:
        hs = list(f5[preset])
        fig, axes = plt.subplots(1, len(hs), figsize=(7 * len(hs), 4.2), squeeze=False)
        methods = [m for m in ("promp", "lstm", "constant_velocity", "delayed") if f5[preset][hs[0]][m]]
        for j, h in enumerate(hs):
            ax = axes[0, j]
            data, pos = [], []
            for ci in range(6):
                for mi, m in enumerate(methods):
                    v = f5[preset][h][m]
                    arr = np.concatenate([np.asarray(a) for a in v], axis=1).mean(axis=0) if m == "lstm" else np.asarray(v)
                    data.append(arr[:, ci][np.isfinite(arr[:, ci])])
                    pos.append(ci * (len(methods) + 1) + mi)
            bp = ax.boxplot(data, positions=pos, widths=0.8, patch_artist=True, showfliers=False)
            colours = ["tab:blue", "tab:orange", "tab:green", "tab:grey"]
            for k, patch in enumerate(bp["boxes"]):
                patch.set_facecolor(colours[k % len(methods)])
            ax.set_xticks([ci * (len(methods) + 1) + (len(methods) - 1) / 2 for ci in range(6)], coords)
            ax.set_ylabel(f"mean |error| of the point {float(h):g} s ahead [cm]")
            ax.set_title(f"{preset}: {float(h):g} s ahead")
            ax.legend([bp["boxes"][k] for k in range(len(methods))], methods, fontsize=8)
            ax.grid(alpha=0.3, axis="y")
        fig.tight_layout()
        fig.savefig(os.path.join(cfg.out_dir, f"fig5_horizon_error_{preset}.png"), dpi=110)
        plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="teleop experiment prediction",
        description="Fig. 4 (RMS hand error [cm] and posture error [deg] over the unobserved remainder vs. the observed "
        "fraction) and Fig. 5 (mean absolute error [cm] of the point 1 s and 2 s ahead per hand coordinate: ProMP, "
        "LSTM, constant velocity, delayed; Mann-Whitney U tests). Writes results.json and PNG figures.",
    )
    ap.add_argument("--dataset", default=None, help="dataset directory, or a directory holding several; default: generate the presets x seeds")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--presets", default="multiple-tasks,obstacles,goals", help="comma-separated presets")
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated dataset seeds (when generating)")
    ap.add_argument("--generator", choices=("1.0.0", "2.0.0"), default="2.0.0",
                    help="operator model version when generating (default 2.0.0; 1.0.0 reproduces earlier figures)")
    ap.add_argument("--fast", action="store_true", help="3 LSTM seeds and 10 epochs instead of 10 seeds and 20 epochs")
    ap.add_argument("--no-lstm", action="store_true", help="skip the LSTM baseline")
    ap.add_argument("--cov-reg", type=float, default=PrompConfig().cov_reg, help="weight covariance regularisation [unit^2]")
    ap.add_argument("--n-basis", type=int, default=PrompConfig().n_basis, help="RBFs per channel")
    ap.add_argument("--rerecognize-every-s", type=float, default=OnlineConfig().rerecognize_every_s, help="online re-recognition period [s] (0: paper's single recognition)")
    ap.add_argument("--bound", action="store_true", help="instead of the experiments, measure the predictability bound of "
                    "the generator (lab.experiments.predictability): each test motion regenerated with the draws its "
                    "observed part reveals kept and the rest fresh; hand RMS spread [cm] of the remainder and of the point "
                    "h s after the half; writes bound.json")
    ap.add_argument("--replays", type=int, default=24, help="--bound: regenerations per motion and cut")
    ap.add_argument("--bound-noise", action="store_true", help="--bound: keep the measurement noise (fresh after the cut)")
    ap.add_argument("--started-margin-s", type=float, default=None, help="--bound: a phase starting before cut + this [s] "
                    "is kept whole (default: its largest gaze/posture lead, 0.65 s, the strict bound; 0: hands started)")
    ap.add_argument("--future-sd", type=float, default=OnlineConfig().future_sd, help="log-sd of the future rate after the newest sample [-] (0: plain phase)")
    ap.add_argument("--align-demos", action="store_true", help="warp the training demos onto their task's mean by dynamic "
                    "time warping before the ProMP fit (robot_station.prediction.alignment) instead of the linear length normalisation")
    ap.add_argument("--speed-spread", type=float, default=OnlineConfig().speed_spread, help="half-width of the speed mixture in log-speed [-] (0: single speed)")
    args = ap.parse_args(argv)
    code = rerun_single_threaded("lab.experiments.prediction", argv)  # one BLAS thread, as the robot station runs
    if code is not None:
        return code
    if args.bound:
        from lab.experiments.predictability import BoundConfig, run_bound

        bcfg = BoundConfig(n_replays=args.replays, noise=args.bound_noise, started_margin_s=args.started_margin_s)
        res_b = run_bound([p for p in args.presets.split(",") if p], [int(s) for s in args.seeds.split(",") if s], bcfg,
                          generator=args.generator)
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "bound.json"), "w", encoding="utf-8") as fh:
            json.dump(res_b, fh, indent=1)
        for preset, d in res_b["hand_rms_cm"].items():
            print(preset, "bound, hand RMS over the remainder [cm] mean:", {f: round(v["mean"], 2) for f, v in d.items()},
                  "| point after the half, median [cm]:", {h: round(v["median"], 2) for h, v in res_b["horizon_cm"][preset].items()})
        print(f"results in {os.path.join(args.out, 'bound.json')}")
        return 0
    cfg = ExperimentConfig(
        out_dir=args.out,
        dataset_dir=args.dataset,
        presets=tuple(p for p in args.presets.split(",") if p),
        seeds=tuple(int(s) for s in args.seeds.split(",") if s),
        generator=args.generator,
        lstm_seeds=(0, 1, 2) if args.fast else tuple(range(10)),
        lstm_epochs=10 if args.fast else 20,
        with_lstm=not args.no_lstm,
        online=OnlineConfig(rerecognize_every_s=args.rerecognize_every_s, speed_spread=args.speed_spread, future_sd=args.future_sd),
        promp=PrompConfig(cov_reg=args.cov_reg, n_basis=args.n_basis, align_demos=args.align_demos),
    )
    res = run(cfg)
    print(json.dumps({k: res[k] for k in ("recognition_accuracy", "horizon_error_cm")}, indent=1))
    for preset, d in res["hand_rms_cm"].items():
        print(preset, "hand RMS [cm] mean:", {f: round(v["mean"], 2) for f, v in d.items()})
    print(f"results in {os.path.join(cfg.out_dir, 'results.json')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
