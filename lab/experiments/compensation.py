"""The delay compensation experiment: Table S2, Fig. 6 and Fig. 7 of the paper, fast mode.

Fast mode (one process, no network): for every dataset seed, the operator's test motions from the generator
(:func:`operator_station.humans.presets.generate_dataset`) are played as one continuous session (rest, motion,
rest, ...); a task library is trained on the train split (demos cut with the robot's own onset/end rule); the
:class:`~robot_station.prescient_policy.PrescientPolicy` runs tick by tick at 100 Hz exactly as the station
would, with per-message forward delays drawn from the profile (METHOD.md: tau_f ~ Normal(tau/2, (2/15) tau/2),
tau_b = L = tau/2) and a clock offset theta between the stations. The same session and the same delays are run
twice: compensated (L announced) and uncompensated (the robot executes the newest command). Scores are defined
in :mod:`lab.experiments.scoring`.

Online mode (``--mode online``, :func:`run_online_experiment`): a subset (by default two test motions of every
task) through the real processes (robot station and emulator processes, Zenoh on loopback, the operator station
in this process), scored the same way, compared with the fast mode on the same session: each compensation error
figure within 20 % of the fast mode's. The fast mode replayed on exactly the online run's received commands and
delays (:func:`replay_online_inputs`) tells the delay draws apart from the processes' timing.

Outputs in ``--out DIR``: ``results.json`` (every figure, the targets and whether they are met),
``table_s2.csv``, ``fig6_box_pick.png``, ``fig7_delay_sweep.png`` (fast mode); ``results.json`` with the
agreement check (online mode).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np
from tqdm import tqdm

from lab.experiments.scoring import CHANNEL_GROUPS, GROUP_UNITS, MotionScore, score_motions, summarise
from lab.experiments.session import Session, build_session
from lab.experiments.simulated_link import SimulatedRun, simulate_policy
from robot_station.motion_segmentation import find_motion
from robot_station.policy import DelayedPolicy
from robot_station.prediction.task_library import TaskLibrary, group_by_task
from robot_station.prescient_policy import PrescientPolicy, PrescientPolicyConfig
from shared.delay_profiles import fig7_profile
from shared.errors import ConfigError
from shared.trajectory import Trajectory

if TYPE_CHECKING:
    from lab.experiments.online import OnlineRun

__all__ = [
    "CompensationExperimentConfig",
    "PAPER_FIG7",
    "crop_demo",
    "train_library",
    "run_condition",
    "run_experiment",
    "AGREEMENT_FIGURES",
    "relative_agreement",
    "pick_motions",
    "replay_online_inputs",
    "run_online_experiment",
    "main",
]

BOTTLE_TASKS = ("BottleTable", "BottleBox")

#: the paper's Fig. 7 values as stated in its text (right hand, bottle on table, mean RMS error) [cm]:
#: after the transition < 2 cm at 0.5 s, about 2.5 cm at 1.5 s, about 5 cm at 3 and 4 s; including the
#: transition about 2.5 cm at 1 s and over 10 cm at 3 s; Goals after the transition at 1.5 s: 4 cm.
PAPER_FIG7: dict[str, dict[float, float]] = {
    "after_transition": {0.5: 2.0, 1.5: 2.5, 3.0: 5.0, 4.0: 5.0},
    "including_transition": {1.0: 2.5, 3.0: 10.0},
    "goals_after_transition": {1.5: 4.0},
}

PRESET_IDS = {"multiple-tasks": 0, "obstacles": 1, "goals": 2}


@dataclass(frozen=True)
class CompensationExperimentConfig:
    """What to run.

    Attributes:
        seeds: dataset seeds (each: its own dataset, library and delays).
        table_rtt_s: mean round trip of the main figures and Table S2 [s] (the paper's profile: 1.5).
        sweep_rtts_s: mean round trips of Fig. 7 [s].
        sweep_presets: datasets of Fig. 7b.
        sweep_seeds: seeds of the sweep (default: ``seeds``).
        sweep_tasks: tasks of the sweep's sessions (the paper's Fig. 7 uses reaching the bottle on the table;
            the Obstacles and Goals datasets hold only that task).
        theta_true_s: injected clock offset, operator clock - robot clock [s].
        theta_error_s: error of the robot's theta estimate [s] (the sync error does not see it).
        rest_s: rest between two motions of a session [s].
        max_motions: keep only the first motions of each test split (None: all), for a quick run.
        fig6_task: the task of the Fig. 6 example (its first test motion, seed of ``seeds[0]``).
        policy: the policy's settings (recognition inline: the fast mode is deterministic).
        generator: version of the operator model that generates the datasets (default: the newest).
    """

    seeds: tuple[int, ...] = (0, 1, 2)
    table_rtt_s: float = 1.5
    sweep_rtts_s: tuple[float, ...] = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0)
    sweep_presets: tuple[str, ...] = ("multiple-tasks", "obstacles", "goals")
    sweep_seeds: tuple[int, ...] | None = None
    sweep_tasks: tuple[str, ...] = ("BottleTable",)
    theta_true_s: float = 3.2
    theta_error_s: float = 0.0
    rest_s: float = 4.5
    max_motions: int | None = None
    fig6_task: str = "PickBoxMid"
    policy: PrescientPolicyConfig = field(default_factory=lambda: PrescientPolicyConfig(recognition="inline"))
    generator: str = "2.0.0"

    def __post_init__(self) -> None:
        if not self.seeds:
            raise ConfigError("seeds must not be empty")
        if any(r < 0 for r in self.sweep_rtts_s) or self.table_rtt_s < 0:
            raise ConfigError("round trips must be >= 0 s")
        bad = [p for p in self.sweep_presets if p not in PRESET_IDS]
        if bad:
            raise ConfigError(f"unknown presets {bad}; valid: {', '.join(PRESET_IDS)}")
        if self.rest_s / 2 <= self.policy.segmentation.end_min_duration_s:
            raise ConfigError(
                f"half of rest_s ({self.rest_s!r}; the other half moves between recordings) must exceed the "
                f"end-of-motion rule's end_min_duration_s ({self.policy.segmentation.end_min_duration_s!r}) so "
                "motions are told apart"
            )


def crop_demo(tr: Trajectory, policy: PrescientPolicyConfig) -> Trajectory | None:
    """A training demo cut from where the robot's onset rule puts the motion's start (the same time origin the
    robot finds online on the received stream), time from 0 there, to the recorded end of the motion
    (``meta["motion_end_s"]``; the end rule's when the recording has none). The end only sets the ProMP's
    duration, and the recorded one varies less from demo to demo than a speed threshold on a slow final
    approach. None when no motion is found."""
    found = find_motion(tr.t_s, tr.values, policy.segmentation, tr.channels)
    if found is None:
        return None
    end = float(tr.meta.get("motion_end_s", found[1])) if tr.meta else found[1]
    if end <= found[0] + 0.5:
        end = found[1]
    keep = (tr.t_s >= found[0] - 1e-9) & (tr.t_s <= end + 1e-9)
    if keep.sum() < 10:
        return None
    t = tr.t_s[keep]
    return Trajectory(t - t[0], tr.values[keep], tr.channels, task=tr.task, name=tr.name, meta=tr.meta)


def train_library(train: Sequence[Trajectory], policy: PrescientPolicyConfig) -> TaskLibrary:
    """Fit the task library on the cropped training demos."""
    demos = [d for d in (crop_demo(t, policy) for t in train) if d is not None]
    if not demos:
        raise ConfigError("no training demo contains a motion the onset rule detects")
    return TaskLibrary.fit(group_by_task(demos))


def _rng(seed: int, preset: str, rtt_s: float) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(PRESET_IDS[preset], int(round(rtt_s * 1000)))))


def run_condition(
    library: TaskLibrary,
    session: Session,
    rtt_s: float,
    rng: np.random.Generator,
    cfg: CompensationExperimentConfig,
    *,
    progress: bool = False,
) -> tuple[SimulatedRun, SimulatedRun, np.ndarray, int, dict[str, float]]:
    """The compensated and the uncompensated run of one session at one mean round trip.

    The compensated run steps :class:`~robot_station.prescient_policy.PrescientPolicy` with L announced; the
    uncompensated one :class:`~robot_station.policy.DelayedPolicy`, the robot station's ``--policy delayed``;
    both on the same forward delays.

    Returns:
        (compensated run, uncompensated run, forward delays (n,) [s], L [ns], limiter report of the
        compensated run: max hand speed [m/s] and acceleration [m/s^2]).
    """
    prof = fig7_profile(rtt_s)
    fwd_s = prof.forward.delay.sample_ms(rng, session.t_s.shape[0]) * 1e-3
    latency_ns = int(round(prof.backward.delay.mean_ms * 1e6))
    theta = int(round(cfg.theta_true_s * 1e9))
    theta_est = int(round((cfg.theta_true_s + cfg.theta_error_s) * 1e9))
    comp_policy = PrescientPolicy(library, cfg.policy)
    comp = simulate_policy(
        comp_policy.step, session.t_s, session.values, fwd_s, theta_true_ns=theta, theta_est_ns=theta_est,
        playout_latency_ns=latency_ns, dt_s=cfg.policy.dt_s, progress=progress,
    )
    # the uncompensated run is the robot station's ``--policy delayed`` (what the demo and the online mode run):
    # the newest command by sequence, as it arrives, without the prescient policy's rate limiter
    uncomp = simulate_policy(
        DelayedPolicy().step, session.t_s, session.values, fwd_s, theta_true_ns=theta, theta_est_ns=theta_est,
        playout_latency_ns=None, dt_s=cfg.policy.dt_s, extra_s=comp.t_robot_ns.shape[0] * cfg.policy.dt_s
        - (session.t_s[-1] - session.t_s[0]), progress=progress,
    )
    limits = {
        "max_hand_speed_m_s": comp_policy.limiter.max_hand_speed_m_s,
        "max_hand_accel_m_s2": comp_policy.limiter.max_hand_accel_m_s2,
    }
    return comp, uncomp, fwd_s, latency_ns, limits


def _score_dicts(scores: Sequence[MotionScore]) -> list[dict[str, Any]]:
    return [asdict(s) for s in scores]


def _mean_or_none(xs: Sequence[float | None]) -> float | None:
    a = [x for x in xs if x is not None and np.isfinite(x)]
    return float(np.mean(a)) if a else None


def _table_s2(scores: Sequence[MotionScore]) -> dict[str, dict[str, dict[str, Any]]]:
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for scenario, sel in (("bottle", lambda t: t in BOTTLE_TASKS), ("box", lambda t: t not in BOTTLE_TASKS)):
        ss = [s for s in scores if sel(s.task)]
        out[scenario] = {
            g: {
                "unit": GROUP_UNITS[g],
                "compensated": _mean_or_none([s.comp_incl[g] for s in ss]),
                "compensated_after_transition": _mean_or_none([s.comp_after[g] for s in ss]),
                "uncompensated": _mean_or_none([s.uncomp_incl[g] for s in ss]),
                "n_motions": len(ss),
            }
            for g in CHANNEL_GROUPS
        }
    return out


def _targets(summary: dict[str, Any]) -> dict[str, Any]:
    ce = summary["compensation_error_cm"]
    se = summary["sync_error_cm"]
    ca, ua = ce["compensated"]["after_transition"], ce["uncompensated"]["after_transition"]
    ci = ce["compensated"]["including_transition"]
    sa, sua = se["compensated"]["after_transition"], se["uncompensated"]["after_transition"]

    def ok(cond: bool | None) -> bool:
        return bool(cond) if cond is not None else False

    return {
        "compensation_after_le_1cm": {"value": ca, "target": 1.0, "met": ok(ca is not None and ca <= 1.0)},
        "compensation_after_3x_smaller": {
            "ratio": None if not ca else ua / ca, "target": 3.0, "met": ok(ca is not None and ua is not None and ua >= 3 * ca)
        },
        "compensation_including_le_2_5cm": {"value": ci, "target": 2.5, "met": ok(ci is not None and ci <= 2.5)},
        "sync_after_le_1_5cm": {"value": sa, "target": 1.5, "met": ok(sa is not None and sa <= 1.5)},
        "sync_after_3x_smaller": {
            "ratio": None if not sa else sua / sa, "target": 3.0, "met": ok(sa is not None and sua is not None and sua >= 3 * sa)
        },
    }


def _fig6(path: Path, session: Session, comp: SimulatedRun, uncomp: SimulatedRun, fwd_s: np.ndarray, latency_ns: int,
          task: str) -> dict[str, Any] | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    segs = [s for s in session.segments if s.task == task]
    if not segs:
        return None
    seg = segs[0]
    a, b = seg.t_start_s - 0.5, seg.t_end_s + 1.0
    th = comp.theta_true_ns
    L = latency_ns * 1e-9
    s_exec_c = (comp.t_robot_ns + th - comp.t0_operator_ns) * 1e-9  # operator time at which it was executed
    s_exec_u = (uncomp.t_robot_ns + th - uncomp.t0_operator_ns) * 1e-9
    sel_c = (s_exec_c >= a) & (s_exec_c <= b)
    sel_u = (s_exec_u >= a) & (s_exec_u <= b)
    sel_s = (session.t_s >= a) & (session.t_s <= b)
    ch = session.channels.index("r_hand_z"), session.channels.index("r_hand_x")
    tau_f_mean = float(np.mean(fwd_s[sel_s]))
    fig, ax = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    ax[0].plot(session.t_s[sel_s], fwd_s[sel_s] * 1e3, ".", ms=2, label="forward delay tau_f (per command)")
    ax[0].axhline(L * 1e3, color="C1", label="backward delay tau_b = L")
    ax[0].set_ylabel("delay [ms]")
    ax[0].legend(loc="upper right", fontsize=8)
    for k, (j, name) in enumerate(zip(ch, ("right hand z", "right hand x"))):
        axk = ax[1 + k]
        axk.plot(session.t_s[sel_s], session.values[sel_s, j] * 100, "k", label="non-delayed (operator)")
        axk.plot(s_exec_u[sel_u], uncomp.executed[sel_u, j] * 100, "C3", label="delayed (uncompensated)")
        axk.plot(s_exec_c[sel_c], comp.executed[sel_c, j] * 100, "C0", label="compensated")
        axk.set_ylabel(f"{name} [cm]")
        axk.legend(loc="best", fontsize=8)
    j = ch[0]
    ax[3].plot(session.t_s[sel_s], session.values[sel_s, j] * 100, "k", label="non-delayed")
    ax[3].plot(s_exec_u[sel_u] - tau_f_mean, uncomp.executed[sel_u, j] * 100, "C3", label=f"delayed, shifted by -{tau_f_mean:.2f} s")
    ax[3].plot(s_exec_c[sel_c] + L, comp.executed[sel_c, j] * 100, "C0", label=f"compensated, shifted by +{L:.2f} s")
    ax[3].set_ylabel("right hand z [cm]\n(overlay)")
    ax[3].set_xlabel("operator time in the session [s]")
    ax[3].legend(loc="best", fontsize=8)
    beta = comp.blend_weight[sel_c]
    hit = np.flatnonzero(beta >= 0.95)
    if hit.size:
        for axk in ax[1:]:
            axk.axvline(s_exec_c[sel_c][hit[0]], color="0.6", ls=":", lw=1)
    fig.suptitle(f"{seg.name}: round trip {2 * L:.1f} s (tau_f ~ N({L * 1e3:.0f}, {L * 1e3 * 2 / 15:.0f}) ms, tau_b = {L * 1e3:.0f} ms)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"motion": seg.name, "png": path.name, "mean_tau_f_s": tau_f_mean, "tau_b_s": L}


def _fig7(path: Path, sweep: dict[str, dict[str, Any]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    key = "multiple-tasks/BottleTable"
    if key in sweep:
        r = sorted(sweep[key].items(), key=lambda kv: float(kv[0]))
        x = [float(k) for k, _ in r]
        for label, fld, style in (
            ("compensated, including transition", ("compensated", "including_transition"), "C0-o"),
            ("compensated, after transition", ("compensated", "after_transition"), "C2-o"),
            ("uncompensated", ("uncompensated", "including_transition"), "C3-o"),
        ):
            y = [v["right_hand_cm"][fld[0]][fld[1]] for _, v in r]
            ax[0].plot(x, [np.nan if q is None else q for q in y], style, label=f"ours: {label}")
        px, py = zip(*sorted(PAPER_FIG7["after_transition"].items()))
        ax[0].plot(px, py, "C2s", mfc="none", ms=10, label="paper: after transition (from its text)")
        px, py = zip(*sorted(PAPER_FIG7["including_transition"].items()))
        ax[0].plot(px, py, "C0s", mfc="none", ms=10, label="paper: including transition (from its text)")
        ax[0].set_title("a. right hand, bottle on table (Multiple Tasks)")
    for i, (name, res) in enumerate(sorted(sweep.items())):
        if name.endswith("/BottleTable"):
            continue
        r = sorted(res.items(), key=lambda kv: float(kv[0]))
        x = [float(k) for k, _ in r]
        y = [v["right_hand_cm"]["compensated"]["after_transition"] for _, v in r]
        ax[1].plot(x, [np.nan if q is None else q for q in y], f"C{i}-o", label=f"ours: {name}")
    gx, gy = zip(*PAPER_FIG7["goals_after_transition"].items())
    ax[1].plot(gx, gy, "ks", mfc="none", ms=10, label="paper: Goals (from its text)")
    ax[1].set_title("b. right hand after the transition, all datasets")
    for a in ax:
        a.set_xlabel("mean round trip [s]")
        a.set_ylabel("RMS tracking error [cm]")
        a.grid(alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _right_hand(scores: Sequence[MotionScore]) -> dict[str, Any]:
    s = summarise(scores, "right_hand")
    return {"compensated": s["compensation_error_cm"]["compensated"], "uncompensated": s["compensation_error_cm"]["uncompensated"],
            "n_motions": s["n_motions"], "n_never_reached_transition": s["n_never_reached_transition"]}


def run_experiment(cfg: CompensationExperimentConfig, out_dir: Path, *, sweep: bool = True) -> dict[str, Any]:
    """Run the fast mode and write the outputs (module docstring); returns the results dict."""
    from operator_station.humans.presets import generate_dataset

    out_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    libs: dict[tuple[str, int], tuple[TaskLibrary, list[Trajectory]]] = {}
    sessions: dict[tuple[str, int, tuple[str, ...] | None], Session] = {}

    def setup(preset: str, seed: int, tasks: tuple[str, ...] | None = None) -> tuple[TaskLibrary, Session]:
        if (preset, seed) not in libs:
            ds = generate_dataset(preset, seed, generator=cfg.generator)
            libs[(preset, seed)] = (train_library(ds.train, cfg.policy), list(ds.test))
        lib, test_all = libs[(preset, seed)]
        if (preset, seed, tasks) not in sessions:
            test = [t for t in test_all if tasks is None or t.task in tasks]
            test = test[: cfg.max_motions] if cfg.max_motions else test
            sessions[(preset, seed, tasks)] = build_session(test, rest_s=cfg.rest_s, bridge_s=min(2.0, cfg.rest_s / 2))
        return lib, sessions[(preset, seed, tasks)]

    def write(results: dict[str, Any]) -> None:
        results["wall_time_s"] = time.perf_counter() - t_start
        (out_dir / "results.json").write_text(json.dumps(results, indent=2, default=_json_default) + "\n")

    main_scores: list[MotionScore] = []
    per_seed: dict[str, Any] = {}
    limits: list[dict[str, float]] = []
    fig6: dict[str, Any] | None = None
    runs_at_table: dict[int, list[MotionScore]] = {}
    for seed in tqdm(cfg.seeds, desc=f"seeds at {cfg.table_rtt_s:g} s round trip", unit="seed"):
        lib, session = setup("multiple-tasks", seed)
        comp, uncomp, fwd, lat, lim = run_condition(lib, session, cfg.table_rtt_s, _rng(seed, "multiple-tasks", cfg.table_rtt_s), cfg)
        scores = score_motions(session, comp, uncomp, playout_latency_ns=lat)
        runs_at_table[seed] = scores
        main_scores += scores
        limits.append(lim)
        per_seed[str(seed)] = summarise(scores)
        if fig6 is None:
            fig6 = _fig6(out_dir / "fig6_box_pick.png", session, comp, uncomp, fwd, lat, cfg.fig6_task)
    summary = summarise(main_scores)
    tasks = sorted({s.task for s in main_scores if s.task})
    results: dict[str, Any] = {
        "mode": "fast",
        "round_trip_s": cfg.table_rtt_s,
        "dataset": "multiple-tasks",
        "seeds": list(cfg.seeds),
        "theta_true_s": cfg.theta_true_s,
        "theta_error_s": cfg.theta_error_s,
        "definitions": {
            "compensation_error_cm": "hand references executed at robot time t vs the operator's command at operator "
            "time t + theta_true + L (compensated) or t + theta_true (uncompensated); mean of the two hands' "
            "distances, RMS over a motion, mean over motions",
            "sync_error_cm": "reference executed at t vs the operator's command at the instant the frame of t is shown "
            "(operator time t + theta_est + L), same averaging",
            "after_transition": "from the first tick where the blend weight reaches 0.95 (in operator time, applied "
            "to the uncompensated run of the same motion too) to the motion's end",
        },
        "compensation_error_cm": summary["compensation_error_cm"],
        "sync_error_cm": summary["sync_error_cm"],
        "n_motions": summary["n_motions"],
        "n_never_reached_transition": summary["n_never_reached_transition"],
        "never_reached_transition": summary["never_reached_transition"],
        "fallback_fraction": summary["fallback_fraction"],
        "per_task": {t: summarise([s for s in main_scores if s.task == t]) for t in tasks},
        "per_scenario": {
            "bottle": summarise([s for s in main_scores if s.task in BOTTLE_TASKS]),
            "box": summarise([s for s in main_scores if s.task not in BOTTLE_TASKS]),
        },
        "per_seed": per_seed,
        "max_executed_hand_speed_m_s": max(x["max_hand_speed_m_s"] for x in limits),
        "max_executed_hand_accel_m_s2": max(x["max_hand_accel_m_s2"] for x in limits),
        "hand_limits": {
            "v_max_m_s": float(cfg.policy.limits.v_max[cfg.policy.limits.channels.index("r_hand_x")]),
            "a_max_m_s2": float(cfg.policy.limits.a_max[cfg.policy.limits.channels.index("r_hand_x")]),
        },
        "targets": _targets(summary),
        "table_s2": _table_s2(main_scores),
        "fig6": fig6,
        "motions": _score_dicts(main_scores),
    }
    write(results)
    _write_table_csv(out_dir / "table_s2.csv", results["table_s2"])
    if sweep:
        sweep_res: dict[str, dict[str, Any]] = {}
        seeds = cfg.sweep_seeds if cfg.sweep_seeds is not None else cfg.seeds
        jobs = [(p, s, r) for p in cfg.sweep_presets for s in seeds for r in cfg.sweep_rtts_s]
        acc: dict[tuple[str, float], list[MotionScore]] = {}
        sweep_tasks = tuple(cfg.sweep_tasks) or None
        for preset, seed, rtt in tqdm(jobs, desc="Fig. 7 sweep", unit="run"):
            if preset == "multiple-tasks" and rtt == cfg.table_rtt_s and seed in runs_at_table:
                # the main run already played these motions at this round trip
                scores = [s for s in runs_at_table[seed] if sweep_tasks is None or s.task in sweep_tasks]
            else:
                lib, session = setup(preset, seed, sweep_tasks)
                comp, uncomp, _, lat, _ = run_condition(lib, session, rtt, _rng(seed, preset, rtt), cfg)
                scores = score_motions(session, comp, uncomp, playout_latency_ns=lat)
            acc.setdefault((preset, rtt), []).extend(scores)
            sweep_res = {}
            for (p_, r_), sc in acc.items():
                sweep_res.setdefault(p_, {})[f"{r_:g}"] = {"right_hand_cm": _right_hand(sc), "hands": summarise(sc)}
                if p_ == "multiple-tasks":
                    bt = [x for x in sc if x.task == "BottleTable"]
                    sweep_res.setdefault("multiple-tasks/BottleTable", {})[f"{r_:g}"] = {"right_hand_cm": _right_hand(bt)}
            results["fig7"] = sweep_res
            results["fig7_tasks"] = list(cfg.sweep_tasks)
            results["fig7_seeds"] = list(seeds)
            results["fig7_paper_reference_cm"] = {k: {f"{x:g}": y for x, y in v.items()} for k, v in PAPER_FIG7.items()}
            write(results)
        _fig7(out_dir / "fig7_delay_sweep.png", results.get("fig7", {}))
    write(results)
    return results


#: the figures the agreement check compares: (run, window) of ``compensation_error_cm``
AGREEMENT_FIGURES: tuple[tuple[str, str], ...] = tuple(
    (run, win) for run in ("compensated", "uncompensated") for win in ("including_transition", "after_transition")
)


def relative_agreement(reference: float | None, other: float | None, *, rel: float) -> dict[str, Any]:
    """Whether ``other`` is within ``rel`` (relative, of ``reference``) of ``reference``.

    Args:
        reference: the fast mode's figure [cm] (None: missing).
        other: the online mode's figure [cm] (None: missing).
        rel: tolerance as a fraction of ``reference``, e.g. 0.2 for 20 %.

    Returns:
        ``fast``, ``online``, ``difference`` (online - fast) [cm], ``relative_difference`` (difference / fast),
        ``tolerance`` [cm] and ``agree``; a missing figure never agrees.
    """
    if not rel >= 0:
        raise ConfigError(f"rel={rel!r} must be >= 0 (a fraction, 0.2 for 20 %)")
    if reference is None or other is None or not (np.isfinite(reference) and np.isfinite(other)):
        return {"fast": reference, "online": other, "agree": False}
    diff = other - reference
    tol = rel * abs(reference)
    return {
        "fast": reference, "online": other, "difference": diff,
        "relative_difference": diff / reference if reference else float("inf") if diff else 0.0,
        "tolerance": tol, "agree": bool(abs(diff) <= tol),
    }


def pick_motions(test: Sequence[Trajectory], n: int) -> list[Trajectory]:
    """``n`` test motions taken round-robin over the tasks (in the order the tasks first appear): the first
    motion of every task, then the second of every task, ... so that a few motions cover every task."""
    if n < 1:
        raise ConfigError(f"n={n!r} must be >= 1")
    by_task: dict[str | None, list[Trajectory]] = {}
    for t in test:
        by_task.setdefault(t.task, []).append(t)
    out: list[Trajectory] = []
    k = 0
    while len(out) < n and any(len(v) > k for v in by_task.values()):
        out += [v[k] for v in by_task.values() if len(v) > k][: n - len(out)]
        k += 1
    return out


def replay_online_inputs(
    library: TaskLibrary, online: "OnlineRun", cfg: CompensationExperimentConfig, *, compensated: bool,
    playout_latency_ns: int,
) -> SimulatedRun:
    """The fast mode fed exactly what the robot received in an online run: the same commands (operator stamps,
    values) and the same forward delays (measured: arrival + theta_true - stamp), stepped at 100 Hz in this
    process with the prescient policy (compensated) or the delayed policy. What then still differs from the online
    run is the processes' timing (tick jitter and overruns, the background recognition, the robot's own theta
    estimate), not the delay draws.

    Args:
        library: the task library the online robot used.
        online: the online run (:func:`lab.experiments.online.run_online` with ``record=True``).
        cfg: the experiment's settings (policy, theta error).
        compensated: replay the prescient policy with L announced (else the delayed policy).
        playout_latency_ns: L [ns].
    """
    cmds = online.commands
    if cmds is None or cmds.seq.shape[0] < 2:
        raise ConfigError("the online run has no recording of the received commands (run_online(record=True))")
    th = online.run.theta_true_ns
    t0 = online.run.t0_operator_ns
    t_s = (cmds.t_operator_ns - t0) * 1e-9
    step = PrescientPolicy(library, cfg.policy).step if compensated else DelayedPolicy().step
    span_s = (online.run.t_robot_ns[-1] + th - cmds.t_operator_ns[0]) * 1e-9
    return simulate_policy(
        step, t_s, cmds.values, cmds.forward_delays_s(th), theta_true_ns=th,
        theta_est_ns=th + int(round(cfg.theta_error_s * 1e9)), playout_latency_ns=playout_latency_ns if compensated else None,
        dt_s=cfg.policy.dt_s, t0_operator_ns=t0, extra_s=max(0.5, span_s - (t_s[-1] - t_s[0])),
    )


def _delay_stats(d_s: np.ndarray, t_op_ns: np.ndarray | None = None) -> dict[str, Any]:
    d = np.asarray(d_s, dtype=float) * 1e3
    out: dict[str, Any] = {"n": int(d.size), "mean_ms": float(d.mean()), "std_ms": float(d.std()),
                           "p1_ms": float(np.percentile(d, 1)), "p50_ms": float(np.median(d)), "p99_ms": float(np.percentile(d, 99))}  # fmt: skip
    if t_op_ns is not None and d.size > 1:
        arrival = np.asarray(t_op_ns, dtype=np.int64) + np.round(d * 1e6).astype(np.int64)
        out["adjacent_reordered_fraction"] = float(np.mean(np.diff(arrival) < 0))
    return out


def _per_motion(runs: Mapping[str, Sequence[MotionScore]]) -> list[dict[str, Any]]:
    names = [s.name for s in next(iter(runs.values()))]
    rows = []
    for i, name in enumerate(names):
        row: dict[str, Any] = {"motion": name, "task": next(iter(runs.values()))[i].task}
        for mode, scores in runs.items():
            m = scores[i]
            row[mode] = {
                "compensated_including": m.comp_incl["hands"], "compensated_after": m.comp_after["hands"],
                "uncompensated_including": m.uncomp_incl["hands"], "uncompensated_after": m.uncomp_after["hands"],
                "reached_after": m.reached_after, "t_after_s": m.t_after_s,
                "fallback_fraction": m.fallback_ticks / max(1, m.n_ticks),
            }
        rows.append(row)
    return rows


def _figures(summary: Mapping[str, Any]) -> dict[str, Any]:
    return {k: summary[k] for k in ("compensation_error_cm", "sync_error_cm", "n_motions", "n_never_reached_transition",
                                    "never_reached_transition", "fallback_fraction")}  # fmt: skip


def run_online_experiment(
    cfg: CompensationExperimentConfig, out_dir: Path, *, n_motions: int = 18, seed: int | None = None,
    lead_in_s: float = 10.0, tolerance_rel: float = 0.20, no_delay_run: bool = True,
) -> dict[str, Any]:
    """The online mode and its agreement with the fast mode.

    ``n_motions`` test motions of Multiple Tasks (seed ``seed``, default the first of ``cfg.seeds``), taken
    round-robin over the tasks (:func:`pick_motions`; 18 = two of every task), are played as one session through
    the real processes (:mod:`lab.experiments.online`): compensated (``--policy prescient``) and
    uncompensated (``--policy delayed``), each with its own emulator run of the profile, scored like the fast
    mode. Then, on the same session, library and profile:

    - the **fast mode** (:func:`run_condition`, its own delay draws): the check is that each of the four
      ``compensation_error_cm`` figures (compensated / uncompensated x including / after the transition) of the
      online mode is within ``tolerance_rel`` of the fast mode's (the end-to-end issue: 20 %);
    - the fast mode **replayed on the online inputs** (:func:`replay_online_inputs`: the commands and forward
      delays the online robot actually received): a diagnostic separating the delay draws from the processes'
      timing, reported per figure and per motion.

    The robot is given the session plan (its scene follows the session) and ``results["tasks"]`` holds the task
    success figures (:mod:`lab.experiments.online_tasks`) of the compensated and uncompensated runs and of the
    same motions with no delay: one more online run with the ``none`` profile (``no_delay_run``) and the session
    played straight in this process.

    Writes ``out_dir/results.json`` and returns it.
    """
    from operator_station.humans.presets import generate_dataset
    from lab.experiments.online import run_online

    seed = cfg.seeds[0] if seed is None else seed
    out_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    ds = generate_dataset("multiple-tasks", seed, generator=cfg.generator)
    lib = train_library(ds.train, cfg.policy)
    lib_path = out_dir / "library.npz"
    lib.save(str(lib_path))
    motions = pick_motions(list(ds.test), n_motions)
    session = build_session(motions, rest_s=cfg.rest_s, bridge_s=min(2.0, cfg.rest_s / 2), lead_in_s=lead_in_s)
    profile = fig7_profile(cfg.table_rtt_s)
    latency_ms = profile.backward.delay.mean_ms
    lat_ns = int(round(latency_ms * 1e6))
    from lab.experiments.online import write_session_plan

    plan_path = write_session_plan(session, {m.name: m.meta.get("goal_m") for m in motions}, out_dir / "session_plan.json")
    runs = {}
    for policy, lib_arg, em_seed in tqdm((("prescient", lib_path, seed), ("delayed", None, seed + 1)),
                                         desc="online runs", unit="run"):  # fmt: skip
        runs[policy] = run_online(session, out_dir, policy=policy, library_path=lib_arg, profile=profile.name, seed=em_seed,
                                  theta_true_s=cfg.theta_true_s, playout_latency_ms=latency_ms,
                                  session_plan=plan_path)  # fmt: skip
    if no_delay_run:  # the same motions through the emulator with no delay (--profile none): the tasks' reference
        run_online(session, out_dir / "no_delay", policy="delayed", library_path=None, profile="none", seed=seed + 2,
                   theta_true_s=cfg.theta_true_s, playout_latency_ms=latency_ms, session_plan=plan_path)  # fmt: skip
    comp, uncomp = runs["prescient"], runs["delayed"]
    scores_online = score_motions(session, comp.run, uncomp.run, playout_latency_ns=lat_ns)
    f_comp, f_uncomp, f_fwd, _, _ = run_condition(lib, session, cfg.table_rtt_s, _rng(seed, "multiple-tasks", cfg.table_rtt_s), cfg)
    scores_fast = score_motions(session, f_comp, f_uncomp, playout_latency_ns=lat_ns)
    per_mode: dict[str, Sequence[MotionScore]] = {"online": scores_online, "fast": scores_fast}
    replay_ok = comp.commands is not None and uncomp.commands is not None
    if replay_ok:
        r_comp = replay_online_inputs(lib, comp, cfg, compensated=True, playout_latency_ns=lat_ns)
        r_uncomp = replay_online_inputs(lib, uncomp, cfg, compensated=False, playout_latency_ns=lat_ns)
        per_mode["replay"] = score_motions(session, r_comp, r_uncomp, playout_latency_ns=lat_ns)
    summ = {k: summarise(v) for k, v in per_mode.items()}

    def check(other: str) -> dict[str, Any]:
        return {
            f"{run}_{win}": relative_agreement(summ["fast"]["compensation_error_cm"][run][win],
                                               summ[other]["compensation_error_cm"][run][win], rel=tolerance_rel)  # fmt: skip
            for run, win in AGREEMENT_FIGURES
        }

    agreement = check("online")
    # a motion without a single scored tick in an online run (the robot stopped, or its recording ended early)
    # would silently leave the online figure a mean over fewer motions: such a run does not count as agreeing
    unscored = {mode: [m.name for m in per_mode[mode] if not np.isfinite(m.comp_incl["hands"])
                       or not np.isfinite(m.uncomp_incl["hands"])] for mode in per_mode}  # fmt: skip
    th_ns = comp.run.theta_true_ns
    delays: dict[str, Any] = {"fast_drawn": _delay_stats(f_fwd)}
    for name, r in (("online_compensated", comp), ("online_uncompensated", uncomp)):
        if r.commands is not None:
            delays[name] = _delay_stats(r.commands.forward_delays_s(th_ns), r.commands.t_operator_ns)
    timing_keys = ("ticks", "late_ticks", "late_tick_fraction", "skipped_deadlines", "tick_ms_p50", "tick_ms_p99",
                   "tick_ms_max", "start_lateness_ms_p99")  # fmt: skip
    results = {
        "mode": "online",
        "round_trip_s": cfg.table_rtt_s,
        "profile": profile.name,
        "dataset": "multiple-tasks",
        "seed": seed,
        "motions": [m.name for m in session.segments],
        "session_s": float(session.t_s[-1]),
        "theta_true_s": cfg.theta_true_s,
        "theta_estimated_by_robot_s": None if comp.theta_est_ns is None else comp.theta_est_ns * 1e-9,
        "playout_latency_s": latency_ms * 1e-3,
        "tolerance_rel": tolerance_rel,
        "definitions": {
            "agreement": "each compensation_error_cm figure of the online mode within tolerance_rel of the fast "
            "mode's on the same session (fast mode: its own delay draws, deterministic ticks)",
            "replay": "the fast mode stepped on exactly the commands and forward delays the online robot received "
            "(diagnostic: what remains is the processes' timing)",
        },
        "online": _figures(summ["online"]),
        "fast": _figures(summ["fast"]),
        "replay": _figures(summ["replay"]) if replay_ok else None,
        "agreement": agreement,
        "unscored_motions": unscored,
        "agree": all(a["agree"] for a in agreement.values()) and not unscored["online"] and not unscored["fast"],
        "agreement_replay": check("replay") if replay_ok else None,
        "per_motion": _per_motion(per_mode),
        "forward_delays": delays,
        "robot_timing": {name: {k: r.robot_stats.get(k) for k in timing_keys} for name, r in
                         (("compensated", comp), ("uncompensated", uncomp))},  # fmt: skip
        "ticks_source": {"compensated": comp.ticks_source, "uncompensated": uncomp.ticks_source},
        "telemetry_ticks": {"compensated": comp.n_telemetry, "uncompensated": uncomp.n_telemetry},
        "logs": {**comp.logs, **uncomp.logs},
        "tasks": _online_tasks(plan_path, session, out_dir, no_delay_run),
        "wall_time_s": time.perf_counter() - t_start,
    }
    (out_dir / "results.json").write_text(json.dumps(results, indent=2, default=_json_default) + "\n")
    return results


def _online_tasks(plan_path: Path, session: Session, out_dir: Path, no_delay_run: bool) -> dict[str, Any]:
    from lab.experiments.online_tasks import online_task_section
    from robot_station.session_plan import load_session_plan

    return online_task_section(load_session_plan(plan_path), session,
                               {"compensated": out_dir / "robot_prescient.mcap", "uncompensated": out_dir / "robot_delayed.mcap"},
                               out_dir / "no_delay" / "robot_delayed.mcap" if no_delay_run else None)  # fmt: skip


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _write_table_csv(path: Path, table: dict[str, dict[str, dict[str, Any]]]) -> None:
    lines = ["scenario,reference,unit,compensated,compensated_after_transition,uncompensated,n_motions"]
    fmt = lambda x: "" if x is None else f"{x:.3f}"  # noqa: E731
    for scenario, rows in table.items():
        for g, r in rows.items():
            lines.append(
                f"{scenario},{g},{r['unit']},{fmt(r['compensated'])},{fmt(r['compensated_after_transition'])},"
                f"{fmt(r['uncompensated'])},{r['n_motions']}"
            )
    path.write_text("\n".join(lines) + "\n")


def _parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="teleop experiment compensation",
        description=(
            "Delay compensation experiment (paper Table S2, Fig. 6, Fig. 7). Fast mode: one process, forward delays "
            "drawn per command from Normal(tau/2, (2/15) tau/2) [s], backward delay and playout latency L = tau/2 [s], "
            "policy run tick by tick at 100 Hz. Errors in cm (positions) and degrees (joints)."
        ),
    )
    p.add_argument("--out", required=True, type=Path, help="output directory (results.json, table_s2.csv, PNGs)")
    p.add_argument("--mode", choices=("fast", "online"), default="fast",
                   help="fast: delays simulated in one process; online: robot station and emulator processes over Zenoh "
                   "on loopback with the operator station in this process, for --online-motions motions of the first "
                   "seed, then the fast mode on the same session and a check that each compensation error figure "
                   "(compensated / uncompensated, after / including the transition) agrees within --tolerance; "
                   "exit code 1 if one does not")
    p.add_argument("--online-motions", type=int, default=18,
                   help="test motions played in the online mode, taken round-robin over the tasks (default 18: two of "
                   "every Multiple Tasks task, so that no single motion decides the comparison; about 290 s of "
                   "session per run, two runs, about 13 min in all)")
    p.add_argument("--no-delay-run", action=argparse.BooleanOptionalAction, default=True,
                   help="online mode: also play the motions through the emulator with no delay (profile none), the "
                   "reference of the task success figures (default on; --no-no-delay-run: the in-process playback only)")
    p.add_argument("--tolerance", type=float, default=0.20,
                   help="online mode: agreement tolerance, a fraction of the fast mode's figure (default 0.20 = 20 %%)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="dataset seeds (default: 0 1 2)")
    p.add_argument("--generator", choices=("1.0.0", "2.0.0"), default="2.0.0",
                   help="operator model version of the generated datasets (default 2.0.0; 1.0.0 reproduces earlier figures)")
    p.add_argument("--rtt", type=float, default=1.5, help="mean round trip tau of the main figures and Table S2 [s] (default 1.5)")
    p.add_argument("--sweep-rtts", type=float, nargs="+", default=[0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0],
                   help="mean round trips of Fig. 7 [s]")
    p.add_argument("--sweep-presets", nargs="+", default=["multiple-tasks", "obstacles", "goals"], help="datasets of Fig. 7b")
    p.add_argument("--sweep-seeds", type=int, nargs="+", default=None, help="seeds of the sweep (default: --seeds)")
    p.add_argument("--sweep-tasks", nargs="+", default=["BottleTable"],
                   help="tasks of the sweep's sessions (default BottleTable, as in the paper's Fig. 7)")
    p.add_argument("--no-sweep", action="store_true", help="skip Fig. 7")
    p.add_argument("--theta", type=float, default=3.2, help="injected clock offset, operator clock - robot clock [s]")
    p.add_argument("--theta-error", type=float, default=0.0, help="error of the robot's offset estimate [s]")
    p.add_argument("--rest", type=float, default=4.5, help="rest between two motions of the session [s]")
    p.add_argument("--max-motions", type=int, default=None, help="keep only the first N test motions (quick run)")
    p.add_argument("--blend", default=None, help="blending strategy name (default: the policy's; see robot_station.blending)")
    p.add_argument("--transition", type=float, default=None, help="duration of the blending transition [s]")
    p.add_argument("--recognize-after", type=float, default=None,
                   help="recognise once this much of a motion has been received [s] (default: the predictor's)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """``teleop experiment compensation --out DIR``."""
    a = _parse(argv)
    pol = PrescientPolicyConfig(recognition="inline")
    if a.blend is not None or a.transition is not None:
        blend = pol.blend
        if a.blend is not None:
            blend = replace(blend, strategy=a.blend)
        if a.transition is not None:
            blend = replace(blend, transition_s=a.transition)
        pol = replace(pol, blend=blend)
    if a.recognize_after is not None:
        pol = replace(pol, online=replace(pol.online, recognize_after_s=a.recognize_after))
    cfg = CompensationExperimentConfig(
        seeds=tuple(a.seeds), table_rtt_s=a.rtt, sweep_rtts_s=tuple(a.sweep_rtts), sweep_presets=tuple(a.sweep_presets),
        sweep_seeds=None if a.sweep_seeds is None else tuple(a.sweep_seeds), sweep_tasks=tuple(a.sweep_tasks), theta_true_s=a.theta,
        theta_error_s=a.theta_error, rest_s=a.rest, max_motions=a.max_motions, policy=pol, generator=a.generator,
    )
    if a.mode == "online":
        res = run_online_experiment(cfg, a.out, n_motions=a.online_motions, tolerance_rel=a.tolerance,
                                    no_delay_run=a.no_delay_run)  # fmt: skip
        f = lambda x: "n/a" if x is None else f"{x:.2f}"  # noqa: E731
        print(f"online vs fast mode, {len(res['motions'])} motions, round trip {cfg.table_rtt_s:g} s, tolerance "
              f"{100 * a.tolerance:g} % (compensation error, cm)")
        rep = res.get("agreement_replay") or {}
        for k, v in res["agreement"].items():
            rel = v.get("relative_difference")
            r = rep.get(k, {}).get("online")
            print(f"  {k}: online {f(v['online'])}, fast {f(v['fast'])} ({'n/a' if rel is None else f'{100 * rel:+.0f} %'})"
                  f" -> {'agree' if v['agree'] else 'DISAGREE'}; fast replayed on the online inputs {f(r)}")
        if res["unscored_motions"]["online"]:
            print(f"  NOT a valid comparison: motions without any scored tick online: {res['unscored_motions']['online']}")
        for run in ("no_delay", "no_delay_online", "compensated", "uncompensated"):
            t = (res["tasks"].get(run) or {}).get("summary")
            if t:
                print(f"  task success {run}: {t['task_success']}/{t['n_motions']} (object in place at onset "
                      f"{t['object_in_place_at_onset']}/{t['n_motions']})")  # fmt: skip
        print(f"  results in {a.out / 'results.json'}")
        return 0 if res["agree"] else 1
    res = run_experiment(cfg, a.out, sweep=not a.no_sweep)
    ce, se = res["compensation_error_cm"], res["sync_error_cm"]
    f = lambda x: "n/a" if x is None else f"{x:.2f}"  # noqa: E731
    print(f"round trip {cfg.table_rtt_s:g} s, {res['n_motions']} motions, seeds {list(cfg.seeds)}")
    for name, d in (("compensation_error_cm", ce), ("sync_error_cm", se)):
        print(f"  {name}: compensated incl {f(d['compensated']['including_transition'])} / after "
              f"{f(d['compensated']['after_transition'])}; uncompensated incl {f(d['uncompensated']['including_transition'])}"
              f" / after {f(d['uncompensated']['after_transition'])}")
    for k, v in res["targets"].items():
        print(f"  target {k}: {'met' if v['met'] else 'NOT met'} ({v})")
    print(f"  results in {a.out / 'results.json'}")
    return 0
