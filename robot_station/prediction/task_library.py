"""A trained set of task ProMPs over one channel set: what ``teleop train`` writes and the robot station loads."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence, Union

import numpy as np
from tqdm import tqdm

from robot_station.prediction.calibration import Calibration, calibrate
from robot_station.prediction.config import PrompConfig
from robot_station.prediction.promp import TaskPromp, fit_task_promp
from robot_station.prediction.recognition import Recognition, recognize
from robot_station.prediction.validation import check_observations
from shared.errors import PredictionError
from shared.trajectory import Trajectory

__all__ = ["TaskLibrary", "Demo", "group_by_task", "MIN_CHANNEL_SCALE"]

#: one demonstration: a Trajectory, or (t_s (n,), values (n, C)) in the order of the library's channels
Demo = Union[Trajectory, tuple[np.ndarray, np.ndarray]]

#: floor of the per-channel residual divisor of the "scaled" recognition weighting [channel unit]
MIN_CHANNEL_SCALE = 1e-3


def group_by_task(trajectories: Sequence[Trajectory]) -> dict[str, list[Trajectory]]:
    """Trajectories grouped by their ``task`` label (labels must be set), in first-seen order."""
    out: dict[str, list[Trajectory]] = {}
    for tr in trajectories:
        if tr.task is None:
            raise PredictionError(f"trajectory {tr.name!r} has no task label; training needs labelled demos")
        out.setdefault(tr.task, []).append(tr)
    return out


def _as_arrays(demo: Demo, channels: Sequence[str] | None, what: str) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(demo, Trajectory):
        v = demo.values if channels is None or tuple(channels) == demo.channels else demo.select(channels)
        return check_observations(demo.t_s, v, v.shape[1], what=what)
    t, v = demo
    v = np.asarray(v, dtype=np.float64)
    return check_observations(t, v, v.shape[1] if channels is None else len(channels), what=what)


@dataclass(frozen=True)
class TaskLibrary:
    """The ProMPs of every task, the recognition weighting and the calibration.

    Attributes:
        channels: channel names, in the order of every values array the library takes and returns.
        config: the parameters it was trained with.
        tasks: one :class:`TaskPromp` per task.
        channel_scale: per-channel divisor of the recognition residual, shape (C,) [channel units].
        calibration: confidence/novelty calibration, ``None`` when no task had two demos.
        meta: free-form provenance (dataset, seed, training time).
    """

    channels: tuple[str, ...]
    config: PrompConfig
    tasks: tuple[TaskPromp, ...]
    channel_scale: np.ndarray
    calibration: Calibration | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.channel_scale.setflags(write=False)

    @classmethod
    def fit(
        cls,
        demos_by_task: Mapping[str, Sequence[Demo]],
        *,
        channels: Sequence[str] | None = None,
        config: PrompConfig = PrompConfig(),
        with_calibration: bool = True,
        progress: bool = False,
        meta: Mapping[str, Any] | None = None,
    ) -> "TaskLibrary":
        """Train from demonstrations grouped by task.

        Args:
            demos_by_task: task label -> demos, each a whole motion (onset to end): a
                :class:`~shared.trajectory.Trajectory` or ``(t_s (n,), values (n, C))`` with any sampling times.
            channels: names of the C channels to model; default: the first Trajectory's channels (required
                when demos are plain arrays).
            config: basis, ridge, regularisation, speed grid.
            with_calibration: run the leave-one-out calibration of confidence and novelty.
            progress: show progress bars.

        Returns:
            the trained library.
        """
        if not demos_by_task:
            raise PredictionError("no demonstrations given")
        first = next(iter(demos_by_task.values()))[0]
        if channels is None:
            if not isinstance(first, Trajectory):
                raise PredictionError("channels=... is required when demos are given as (t_s, values) arrays")
            channels = first.channels
        channels = tuple(channels)
        arrays = {
            task: [_as_arrays(d, channels, f"demo {i} of task {task!r}") for i, d in enumerate(demos)]
            for task, demos in demos_by_task.items()
        }
        tasks = tuple(
            fit_task_promp(task, arrays[task], config)
            for task in tqdm(arrays, desc="fitting task ProMPs", disable=not progress, unit="task")
        )
        if config.recognition_weighting == "scaled":  # "likelihood" weighs by the prior variance instead
            pooled = np.concatenate([v for demos in arrays.values() for _, v in demos], axis=0)
            scale = np.maximum(pooled.std(axis=0), MIN_CHANNEL_SCALE)
        else:
            scale = np.ones(len(channels))
        cal = calibrate(arrays, tasks, scale, config, progress=progress) if with_calibration else None
        return cls(channels=channels, config=config, tasks=tasks, channel_scale=scale, calibration=cal, meta=dict(meta or {}))

    @property
    def task_names(self) -> tuple[str, ...]:
        return tuple(t.task for t in self.tasks)

    @property
    def n_channels(self) -> int:
        return len(self.channels)

    def task(self, name: str) -> TaskPromp:
        """The ProMP of task ``name``; raises ``KeyError`` listing the known tasks."""
        for t in self.tasks:
            if t.task == name:
                return t
        raise KeyError(f"unknown task {name!r}; the library knows {list(self.task_names)}")

    def recognize(self, t_rel_s: np.ndarray, values: np.ndarray) -> Recognition:
        """Eq. 8 on an observed prefix: t_rel_s (n,) seconds since the motion's onset, values (n, C)."""
        t, v = check_observations(t_rel_s, values, self.n_channels)
        return recognize(self.tasks, self.channel_scale, self.config, self.calibration, t, v, self.channels)

    def save(self, path: str) -> None:
        """Write a versioned ``.npz`` (see :mod:`.serialization`)."""
        from robot_station.prediction.serialization import save_library

        save_library(self, path)

    @classmethod
    def load(cls, path: str) -> "TaskLibrary":
        from robot_station.prediction.serialization import load_library

        return load_library(path)
