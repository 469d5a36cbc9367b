"""Dataset presets like the paper's Table I: Multiple Tasks, Obstacles, Goals.

:func:`generate_dataset` is pure: every trajectory has its own ``numpy.random.Generator`` built from
``SeedSequence(seed, spawn_key=(preset, split, task, index))``, so a trajectory does not change when others are
added, and the same seed gives the same dataset bit for bit.

Speeds: training motions draw the overall speed factor in the operator's range (``OperatorConfig.speed_range``,
[0.85, 1.15] for generator 2.0.0, [0.75, 1.25] for 1.0.0); in every test set, one motion in five is up to 10 % slower than the slowest training speed and
one in five up to 10 % faster than the fastest, so that a predictor must extrapolate in speed.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable, Mapping, Sequence

import numpy as np

from operator_station.humans.operator_model import MODELS, OperatorConfig, generate_motion, operator_config
from operator_station.humans.tasks import (
    BOTTLE_TABLE_M,
    MULTIPLE_TASKS,
    OBSTACLE_STYLES_TEST,
    OBSTACLE_STYLES_TRAIN,
    TaskOptions,
    build_task,
)
from operator_station.retargeting import Retargeting, RetargetingConfig
from shared.dataset import RATE_HZ, Dataset
from shared.errors import ConfigError
from shared.task_objects import bottle_xy_from_grasp
from shared.trajectory import Trajectory

__all__ = [
    "GENERATOR_VERSION",
    "GENERATOR_VERSIONS",
    "PRESETS",
    "TABLE_I",
    "SPEED_EXTRAPOLATION",
    "GOAL_MIN_SEPARATION_M",
    "generate_dataset",
    "goal_positions",
]

#: the default version of the operator model + presets; goes into every manifest. Bump on any change of the
#: output (and keep the older versions selectable, ``generate_dataset(..., generator="1.0.0")``).
GENERATOR_VERSION = "2.0.0"
#: every version that can still be generated, oldest first
GENERATOR_VERSIONS: tuple[str, ...] = MODELS

#: test speeds may lie this far outside the training range, relatively [-]
SPEED_EXTRAPOLATION = 0.10

#: every Goals test bottle position is at least this far from every training position (robot frame) [m]
GOAL_MIN_SEPARATION_M = 0.08

#: (train, test) counts per task, paper Table I (the box tasks split evenly over their locations)
TABLE_I: Mapping[str, Mapping[str, tuple[int, int]]] = {
    "multiple-tasks": {
        "BottleTable": (6, 10),
        "BottleBox": (6, 10),
        "PickBoxLow": (6, 3),
        "PickBoxMid": (6, 3),
        "PickBoxTable": (6, 3),
        "PlaceBoxDown": (6, 3),
        "PlaceBoxTable": (6, 3),
        "PlaceBoxSide": (6, 3),
        "PlaceBoxHigh": (6, 3),
    },
    "obstacles": {"BottleTable": (6, 9)},
    "goals": {"BottleTable": (7, 10)},
}
PRESETS: tuple[str, ...] = tuple(TABLE_I)
_PRESET_ID = {p: i for i, p in enumerate(PRESETS)}

#: region of training bottle positions (Goals): a small cluster around the usual place [m]
_GOAL_TRAIN_CENTRE_M = (0.27, -0.11)
_GOAL_TRAIN_RADIUS_M = 0.03
#: region of test bottle positions (Goals), robot frame x and y ranges [m]
_GOAL_TEST_X_M = (0.22, 0.31)
_GOAL_TEST_Y_M = (-0.30, 0.04)


def _rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=tuple(key)))


def goal_positions(seed: int, n_train: int, n_test: int) -> tuple[list[tuple[float, float, float]], list[tuple[float, float, float]]]:
    """Bottle grasp points of the Goals dataset (robot frame) [m].

    Training positions lie within ``_GOAL_TRAIN_RADIUS_M`` of the usual place (at least 1.5 cm apart); test
    positions are drawn in the table's reachable area and kept only if at least
    :data:`GOAL_MIN_SEPARATION_M` from every training position.
    """
    rng = _rng(seed, _PRESET_ID["goals"], 99)
    z = BOTTLE_TABLE_M[2]
    train: list[np.ndarray] = []
    while len(train) < n_train:
        r = _GOAL_TRAIN_RADIUS_M * np.sqrt(rng.uniform())
        a = rng.uniform(0, 2 * np.pi)
        p = np.array([_GOAL_TRAIN_CENTRE_M[0] + r * np.cos(a), _GOAL_TRAIN_CENTRE_M[1] + r * np.sin(a), z])
        if all(np.linalg.norm(p - q) >= 0.015 for q in train):
            train.append(p)
    test: list[np.ndarray] = []
    for _ in range(100000):
        if len(test) == n_test:
            break
        p = np.array([rng.uniform(*_GOAL_TEST_X_M), rng.uniform(*_GOAL_TEST_Y_M), z])
        if min(np.linalg.norm(p - q) for q in train) >= GOAL_MIN_SEPARATION_M:
            test.append(p)
    else:  # pragma: no cover - the region is large enough
        raise ConfigError("could not place the Goals test positions; enlarge the test region")
    def as_t(ps: Sequence[np.ndarray]) -> list[tuple[float, float, float]]:
        return [(float(p[0]), float(p[1]), float(p[2])) for p in ps]

    return as_t(train), as_t(test)


def _speed(rng: np.random.Generator, split: str, i_test: int, lo: float, hi: float) -> float:
    if split == "test" and i_test % 5 == 0:
        return float(rng.uniform(lo * (1 - SPEED_EXTRAPOLATION), lo))
    if split == "test" and i_test % 5 == 2:
        return float(rng.uniform(hi, hi * (1 + SPEED_EXTRAPOLATION)))
    return float(rng.uniform(lo, hi))


def generate_dataset(
    preset: str,
    seed: int,
    *,
    generator: str = GENERATOR_VERSION,
    config: OperatorConfig | None = None,
    retargeting: RetargetingConfig | None = None,
    tasks: tuple[str, ...] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Dataset:
    """Generate the train and test splits of ``preset`` with the paper's Table I sizes.

    Args:
        preset: ``"multiple-tasks"``, ``"obstacles"`` or ``"goals"``.
        seed: dataset seed (>= 0).
        generator: version of the operator model (:data:`GENERATOR_VERSIONS`), used when ``config`` is None.
        config: operator variability (default: the one of ``generator``); its ``model`` is the version written.
        retargeting: retargeting parameters (default :class:`RetargetingConfig`; its ``human`` is replaced by
            ``config.body``).
        tasks: optional subset of the preset's tasks (e.g. for a quick demo).
        progress: called as ``progress(done, total)`` after each trajectory.

    Returns:
        A :class:`shared.dataset.Dataset` in robot space, with the human-space motions in ``human``.
    """
    if preset not in TABLE_I:
        raise ConfigError(f"unknown preset {preset!r}; valid presets: {', '.join(PRESETS)}")
    if not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise ConfigError(f"seed = {seed!r} must be an integer >= 0")
    cfg = config or operator_config(generator)
    version = cfg.model
    rt = Retargeting(replace(retargeting or RetargetingConfig(), human=cfg.body))
    sizes = TABLE_I[preset]
    if tasks is not None:
        bad = [t for t in tasks if t not in sizes]
        if bad:
            raise ConfigError(f"tasks {bad} are not in preset {preset!r}; valid: {list(sizes)}")
        sizes = {t: sizes[t] for t in tasks}
    goals_train, goals_test = goal_positions(int(seed), *TABLE_I["goals"]["BottleTable"]) if preset == "goals" else ([], [])
    train_styles = list(OBSTACLE_STYLES_TRAIN)
    test_styles = list(OBSTACLE_STYLES_TEST)
    total = sum(a + b for a, b in sizes.values())
    done = 0
    out: dict[str, list[Trajectory]] = {"train": [], "test": []}
    human: dict[str, Trajectory] = {}
    lo, hi = cfg.speed_range
    for split_id, split in enumerate(("train", "test")):
        i_split = 0
        for task in sizes:
            task_id = MULTIPLE_TASKS.index(task)
            n = sizes[task][split_id]
            for i in range(n):
                rng = _rng(int(seed), _PRESET_ID[preset], split_id, task_id, i)
                speed = _speed(rng, split, i_split, lo, hi)
                i_split += 1
                if preset == "obstacles":
                    style = train_styles[i % len(train_styles)] if split == "train" else test_styles[i % len(test_styles)]
                    opt = TaskOptions(style=style)
                elif preset == "goals":
                    g = goals_train[i] if split == "train" else goals_test[i]
                    opt = TaskOptions(goal_m=g, object_scatter_m=0.0)
                else:
                    opt = TaskOptions()
                name = f"{task}_{split}_{i:03d}"
                plan = build_task(task, rng, opt)
                h = generate_motion(plan, rng, speed_factor=speed, config=cfg, retargeting=rt, name=name)
                r = rt.retarget(h)
                meta = {
                    "split": split,
                    "seed": int(seed),
                    "generator_version": version,
                    "speed_factor": speed,
                    "preset": preset,
                    "strategy": plan.strategy,
                    "goal_m": list(plan.goal_m),
                    "spawn_key": [_PRESET_ID[preset], split_id, task_id, i],
                    "events": h.meta["events"],
                    "motion_start_s": h.meta["motion_start_s"],
                    "motion_end_s": h.meta["motion_end_s"],
                }
                out[split].append(Trajectory(r.t_s, r.values, r.channels, task=task, name=name, meta=meta))
                hmeta = dict(h.meta)
                hmeta.update({"split": split, "seed": int(seed), "generator_version": version, "preset": preset})
                human[name] = Trajectory(h.t_s, h.values, h.channels, task=task, name=name, meta=hmeta)
                done += 1
                if progress is not None:
                    progress(done, total)
    manifest = {
        "generator": "operator_station.inputs",
        "generator_version": version,
        "preset": preset,
        "seed": int(seed),
        "rate_hz": RATE_HZ,
        "table_i": {t: {"train": a, "test": b} for t, (a, b) in sizes.items()},
        "operator_height_m": cfg.body.height_m,
        "speed_range_train": [lo, hi],
        "speed_extrapolation": SPEED_EXTRAPOLATION,
    }
    if preset == "goals":
        manifest["goal_positions_m"] = {"train": goals_train, "test": goals_test}
        # where to stand the bottle in the robot's scene so that these grasp points are on it
        manifest["bottle_xy_m"] = {
            k: [list(bottle_xy_from_grasp(g)) for g in v]
            for k, v in (("train", goals_train), ("test", goals_test))
        }
        manifest["goal_min_separation_m"] = GOAL_MIN_SEPARATION_M
    return Dataset(tuple(out["train"]), tuple(out["test"]), manifest, human)
