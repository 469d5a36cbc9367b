"""How much of an operator motion's future its past determines: a lower bound on any predictor's error.

The operator generator (:mod:`operator_station.inputs`) draws everything of one trial from one
``numpy.random.Generator``, in order: the speed factor, the task plan (object scatter, strategy), the start
posture and rest, then phase after phase (duration, hold, posture scatter and lag, hesitation, correction, end
point scatter, curvature, gaze), then the rest at the end and the measurement noise. A test motion observed up
to ``t_cut_s`` reveals at most the draws made before the first phase that has not started by then.

:func:`conditional_replays` regenerates a test motion ``n_replays`` times through the generator's own functions,
unchanged, with a :class:`SplitStream` in place of its Generator: the first ``n_kept`` draws come from the
motion's own seed (so they are those of the motion), every later one from a fresh seeded stream. ``n_kept`` is
the number of draws made before the first phase whose movements can start after the cut (a phase's gaze leads
its start by up to ``gaze_lead_s[1]`` and its posture by about 3 ``posture_lag_sd_s``, so a phase counts as
started when ``t_start - lead <= t_cut``). Every kept phase is kept whole, hesitations and corrections that come
after the cut included: the replays know more than the prefix shows, so the spread is a *lower* bound.

:func:`remainder_spread_cm` is the expected hand RMS error over the remainder ``[t_cut, motion end]`` of the
best predictor in mean square (the conditional mean, estimated by the replays' mean; unbiased with the factor
R / (R - 1)), the same measure as Fig. 4 of the prediction experiment; :func:`horizon_spread_cm` the mean
absolute deviation per hand coordinate of the point ``h`` seconds after the cut around the replays' median
(the best predictor in mean absolute error), the measure of Fig. 5.

With ``noise=False`` the generator runs with its measurement noise, tremor and sway switched off (drawn after
the motion, so the kept draws are the same): the spread of the motion alone, a strict lower bound. With
``noise=True`` the noise after the cut is fresh too (its slow drift is partly revealed by the prefix, so that
figure slightly over-counts the noise).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np

from shared.channels import LEFT_HAND, RIGHT_HAND
from shared.errors import ConfigError
from shared.trajectory import Trajectory

__all__ = [
    "SplitStream",
    "BoundConfig",
    "conditional_replays",
    "remainder_spread_cm",
    "horizon_spread_cm",
    "motion_bound",
    "run_bound",
]

#: the Generator methods the operator generator uses
_METHODS = ("normal", "uniform", "random", "choice", "integers", "standard_normal", "lognormal")


class SplitStream:
    """A Generator stand-in: draws ``0 .. n_kept-1`` from ``kept``, every later one from ``fresh``.

    Call counting is per method call (one call may return an array). ``calls`` is the number of calls so far.
    """

    def __init__(self, kept: np.random.Generator, fresh: np.random.Generator, n_kept: int) -> None:
        self._kept, self._fresh, self.n_kept, self.calls = kept, fresh, int(n_kept), 0

    def __getattr__(self, name: str):
        if name not in _METHODS:
            raise AttributeError(f"SplitStream does not provide {name!r}; supported: {_METHODS}")

        def draw(*args, **kwargs):
            g = self._kept if self.calls < self.n_kept else self._fresh
            self.calls += 1
            return getattr(g, name)(*args, **kwargs)

        return draw


class _MarkedPhases(tuple):
    """The plan's phases; iterating records the stream's call count at the start of each phase (and at the end)."""

    marks: list[int]
    stream: SplitStream

    def __iter__(self):
        for ph in tuple.__iter__(self):
            self.marks.append(self.stream.calls)
            yield ph
        self.marks.append(self.stream.calls)


@dataclass(frozen=True)
class BoundConfig:
    """Attributes:
    n_replays: regenerations per test motion and cut (>= 3).
    fractions: observed fractions of the motion's duration at which the bound is measured (0, 1).
    horizons_s: look-ahead times after the cut for the point measure [s] (Fig. 5's 1 s and 2 s).
    horizon_fraction: the cut at which the point measure is taken (0.5: half the motion).
    noise: keep the generator's measurement noise (fresh after the cut) instead of switching it off.
    seed: entropy of the fresh streams.
    started_margin_s: a phase counts as started (all its draws kept) when it starts before ``t_cut +
        started_margin_s`` [s]. None: the generator's largest lead of a phase's gaze and posture over its
        hands (``gaze_lead_s[1] + 3 posture_lag_sd_s`` = 0.65 s), the strict lower bound; 0: the phases whose
        hands have started, a tighter estimate that ignores what the head and trunk reveal just before.
    """

    n_replays: int = 24
    fractions: tuple[float, ...] = (0.1, 0.25, 0.5)
    horizons_s: tuple[float, ...] = (0.2, 0.5, 1.0, 2.0)
    horizon_fraction: float = 0.5
    noise: bool = False
    seed: int = 12345
    started_margin_s: float | None = None

    def __post_init__(self) -> None:
        if self.started_margin_s is not None and not (0.0 <= self.started_margin_s <= 5.0):
            raise ConfigError(f"BoundConfig.started_margin_s = {self.started_margin_s!r} must be None or in [0, 5] s")
        if self.n_replays < 3:
            raise ConfigError(f"BoundConfig.n_replays = {self.n_replays!r} must be >= 3")
        if not all(0.0 < f < 1.0 for f in self.fractions) or not (0.0 < self.horizon_fraction < 1.0):
            raise ConfigError(f"BoundConfig fractions must lie in (0, 1), got {self.fractions!r}, {self.horizon_fraction!r}")
        if not all(h > 0 for h in self.horizons_s):
            raise ConfigError(f"BoundConfig.horizons_s must be > 0 s, got {self.horizons_s!r}")


def _quiet(cfg):
    """The operator config with the measurement noise, tremor and sway off (all drawn after the motion)."""
    return replace(cfg, tremor_rms_m=0.0, sensor_noise_m=0.0, sensor_drift_m=0.0, joint_noise_rad=0.0, sway_m=0.0)


def _one_trial(preset: str, seed: int, meta: Mapping[str, Any], i_split: int, stream: SplitStream, noise: bool):
    """Regenerate one test motion exactly as :func:`operator_station.inputs.generate_dataset` does, drawing from
    ``stream``; returns (robot-space Trajectory, phase start marks in stream calls)."""
    from operator_station.humans.operator_model import generate_motion
    from operator_station.humans.presets import TABLE_I, _speed, goal_positions
    from operator_station.humans.tasks import MULTIPLE_TASKS, OBSTACLE_STYLES_TEST, TaskOptions, build_task
    from operator_station.retargeting import Retargeting, RetargetingConfig

    cfg = _operator(meta)
    rt = Retargeting(replace(RetargetingConfig(), human=cfg.body))
    _, split_id, task_id, i = (int(x) for x in meta["spawn_key"])
    if split_id != 1:
        raise ConfigError("the predictability bound is measured on test motions (split 'test')")
    task = MULTIPLE_TASKS[task_id]
    lo, hi = cfg.speed_range
    speed = _speed(stream, "test", i_split, lo, hi)  # type: ignore[arg-type]
    if preset == "obstacles":
        opt = TaskOptions(style=list(OBSTACLE_STYLES_TEST)[i % len(OBSTACLE_STYLES_TEST)])
    elif preset == "goals":
        opt = TaskOptions(goal_m=goal_positions(int(seed), *TABLE_I["goals"]["BottleTable"])[1][i], object_scatter_m=0.0)
    else:
        opt = TaskOptions()
    plan = build_task(task, stream, opt)  # type: ignore[arg-type]
    phases = _MarkedPhases(plan.phases)
    phases.marks, phases.stream = [], stream
    h = generate_motion(replace(plan, phases=phases), stream, speed_factor=speed,  # type: ignore[arg-type]
                        config=cfg if noise else _quiet(cfg), retargeting=rt)
    return rt.retarget(h), h.meta, phases.marks


def _operator(meta: Mapping[str, Any]):
    """The operator model of the version that generated the motion (its meta's ``generator_version``)."""
    from operator_station.humans.operator_model import operator_config

    return operator_config(str(meta.get("generator_version", "1.0.0")))


def _seed_stream(preset_id_key: Sequence[int], seed: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(entropy=int(seed), spawn_key=tuple(int(k) for k in preset_id_key)))


def conditional_replays(
    preset: str, seed: int, test_index: int, test_meta: Mapping[str, Any], t_cut_s: float, n_replays: int, *,
    noise: bool = False, fresh_seed: int = 12345, started_margin_s: float | None = None,
) -> tuple[list[Trajectory], int]:
    """Regenerations of one test motion with every draw revealed by ``t_cut_s`` kept and the rest fresh.

    Args:
        preset, seed: the dataset's preset and seed.
        test_index: the motion's index in the test split (the generator's speed rule depends on it).
        test_meta: the motion's dataset meta (``spawn_key``, ``events``).
        t_cut_s: the cut on the generator's timeline (absolute, rest included) [s].
        n_replays: number of regenerations.
        noise: see the module docstring.
        fresh_seed: entropy of the fresh streams (replay r uses spawn key (r,)).
        started_margin_s: see :class:`BoundConfig`.

    Returns:
        (robot-space trajectories on the generator's timeline, number of kept draws).
    """
    cfg = _operator(test_meta)
    lead_s = cfg.gaze_lead_s[1] + 3.0 * cfg.posture_lag_sd_s if started_margin_s is None else float(started_margin_s)
    key = [int(x) for x in test_meta["spawn_key"]]
    probe = SplitStream(_seed_stream(key, seed), np.random.default_rng(0), 1 << 62)
    _, hmeta, marks = _one_trial(preset, seed, test_meta, test_index, probe, noise)
    starts = [float(e["t_start_s"]) for e in hmeta["events"]]
    n_kept = marks[-1]
    for j, t0 in enumerate(starts):
        if t0 - lead_s > t_cut_s:
            n_kept = marks[j]
            break
    out = []
    for r in range(n_replays):
        st = SplitStream(_seed_stream(key, seed), np.random.default_rng(np.random.SeedSequence(fresh_seed, spawn_key=(r,))), n_kept)
        tr, hm, _ = _one_trial(preset, seed, test_meta, test_index, st, noise)
        out.append(Trajectory(tr.t_s, tr.values, tr.channels, task=tr.task, name=tr.name,
                              meta={"motion_start_s": hm["motion_start_s"], "motion_end_s": hm["motion_end_s"]}))
    return out, n_kept


def _common_grid(replays: Sequence[Trajectory], rows: Sequence[int]) -> np.ndarray:
    """(R, n_max, len(rows)): each replay's channels ``rows`` on the common 100 Hz grid, held after its end."""
    n_max = max(tr.n_samples for tr in replays)
    out = np.empty((len(replays), n_max, len(rows)))
    for r, tr in enumerate(replays):
        v = tr.values[:, rows]
        out[r, : tr.n_samples] = v
        out[r, tr.n_samples :] = v[-1]
    return out


def remainder_spread_cm(replays: Sequence[Trajectory], t_cut_s: float) -> float:
    """Expected hand RMS error [cm] over ``(t_cut_s, motion_end_s]`` of each replay around the replays' mean.

    Per replay r and hand: sqrt(mean_t |x_r(t) - xbar(t)|^2 x R / (R - 1)) over its own remainder, then the
    mean over the two hands and the replays (the measure of Fig. 4 for the conditional-mean predictor).
    """
    ch = list(replays[0].channels)
    R = len(replays)
    dt = float(replays[0].t_s[1] - replays[0].t_s[0])
    out = []
    for hand in (LEFT_HAND, RIGHT_HAND):
        x = _common_grid(replays, [ch.index(c) for c in hand])
        d2 = np.sum((x - x.mean(axis=0, keepdims=True)) ** 2, axis=2) * (R / (R - 1))  # (R, n)
        k0 = int(np.floor(t_cut_s / dt + 1e-9)) + 1
        for r, tr in enumerate(replays):
            k1 = int(round(float(tr.meta["motion_end_s"]) / dt)) + 1
            k1 = max(k1, k0 + 1)
            out.append(np.sqrt(np.mean(d2[r, k0:k1])))
    return float(100.0 * np.mean(out))


def horizon_spread_cm(replays: Sequence[Trajectory], t_s: float) -> float:
    """Mean absolute deviation [cm] of the hands' coordinates at ``t_s`` around the replays' median, averaged
    over the 6 coordinates (the Fig. 5 measure for the conditional-median predictor)."""
    ch = list(replays[0].channels)
    x = _common_grid(replays, [ch.index(c) for c in LEFT_HAND + RIGHT_HAND])
    k = min(int(round(t_s / float(replays[0].t_s[1] - replays[0].t_s[0]))), x.shape[1] - 1)
    v = x[:, k, :]
    return float(100.0 * np.mean(np.abs(v - np.median(v, axis=0))))


def motion_bound(preset: str, seed: int, test_index: int, test: Trajectory, cfg: BoundConfig) -> dict[str, Any]:
    """The bound for one dataset test motion ``test`` (robot space, generator timeline, dataset meta).

    Returns:
        {"hand_cm": {fraction: cm}, "horizon_cm": {horizon_s: cm}} with fractions of the motion's duration
        (``motion_end_s - motion_start_s``) as in the prediction experiment.
    """
    a, b = float(test.meta["motion_start_s"]), float(test.meta["motion_end_s"])
    res: dict[str, Any] = {"task": test.task, "hand_cm": {}, "horizon_cm": {}}
    for f in sorted(set(cfg.fractions) | {cfg.horizon_fraction}):
        t_cut = a + f * (b - a)
        reps, _ = conditional_replays(preset, seed, test_index, test.meta, t_cut, cfg.n_replays, noise=cfg.noise,
                                      fresh_seed=cfg.seed, started_margin_s=cfg.started_margin_s)
        if f in cfg.fractions:
            res["hand_cm"][f"{f:g}"] = remainder_spread_cm(reps, t_cut)
        if f == cfg.horizon_fraction:
            res["horizon_cm"] = {f"{h:g}": horizon_spread_cm(reps, t_cut + h) for h in cfg.horizons_s}
    return res


def run_bound(presets: Sequence[str], seeds: Sequence[int], cfg: BoundConfig, *, progress: bool = True,
              generator: str = "2.0.0") -> dict[str, Any]:  # fmt: skip
    """The bound over every test motion of the presets x seeds generated by operator model ``generator``.

    Returns:
        {"config": ..., "hand_rms_cm": {preset: {fraction: {"mean", "median", "min", "max", "n"}}},
        "horizon_cm": {preset: {horizon: {"median", "mean"}}}, "per_motion": {preset: [...]}}.
    """
    from dataclasses import asdict

    from tqdm import tqdm

    from operator_station.humans import generate_dataset

    out: dict[str, Any] = {"config": asdict(cfg), "generator_version": generator, "hand_rms_cm": {}, "horizon_cm": {}, "per_motion": {}}
    for preset in presets:
        rows = []
        for seed in seeds:
            ds = generate_dataset(preset, int(seed), generator=generator)
            for i, tr in enumerate(tqdm(ds.test, desc=f"{preset} seed {seed}: bound", disable=not progress, unit="motion")):
                m = motion_bound(preset, int(seed), i, tr, cfg)
                m["seed"] = int(seed)
                rows.append(m)
        out["per_motion"][preset] = rows
        out["hand_rms_cm"][preset] = {
            f: _stats([m["hand_cm"][f] for m in rows]) for f in rows[0]["hand_cm"]
        }
        out["horizon_cm"][preset] = {h: _stats([m["horizon_cm"][h] for m in rows]) for h in rows[0]["horizon_cm"]}
    return out


def _stats(v: Sequence[float]) -> dict[str, float]:
    a = np.asarray(v, dtype=float)
    return {"mean": float(a.mean()), "median": float(np.median(a)), "min": float(a.min()), "max": float(a.max()), "n": int(a.size)}
