"""Analytic demo motions for tests and benchmarks: minimum-jerk reaches with a task-specific via bump.

Channel c of task k: y_c(tau) = start_c + (goal_kc + dg_c) s(tau) + bump_kc sin(pi tau)^2, tau = t / duration in
[0, 1], s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (minimum jerk). ``dg`` and the duration vary per demo (seeded).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.min_jerk import min_jerk_profile
from shared.trajectory import Trajectory

__all__ = ["SyntheticTasks", "minimum_jerk"]


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on tau in [0, 1] (clipped), shape of ``tau``
    (:func:`shared.min_jerk.min_jerk_profile`)."""
    return min_jerk_profile(tau)


@dataclass(frozen=True)
class SyntheticTasks:
    """K analytic tasks over C channels.

    Attributes:
        n_tasks, n_channels: K and C.
        duration_s: nominal duration of every task [s] (speed 1).
        goal_spread: magnitude of the task goals [channel units].
        demo_goal_std: per-demo goal variation [channel units].
        rate_hz: sampling rate.
        seed: seed of the task definitions.
    """

    n_tasks: int = 3
    n_channels: int = 4
    duration_s: float = 3.0
    goal_spread: float = 0.3
    demo_goal_std: float = 0.01
    rate_hz: float = 100.0
    seed: int = 0

    def _params(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rng = np.random.default_rng(self.seed)
        start = rng.uniform(-0.1, 0.1, self.n_channels)
        goals = rng.uniform(-self.goal_spread, self.goal_spread, (self.n_tasks, self.n_channels))
        bumps = rng.uniform(-self.goal_spread / 2, self.goal_spread / 2, (self.n_tasks, self.n_channels))
        return start, goals, bumps

    @property
    def task_names(self) -> tuple[str, ...]:
        return tuple(f"task{k}" for k in range(self.n_tasks))

    @property
    def channels(self) -> tuple[str, ...]:
        return tuple(f"ch{c}" for c in range(self.n_channels))

    def demo(self, task: int, rng: np.random.Generator, *, speed: float = 1.0, goal_offset: np.ndarray | None = None) -> Trajectory:
        """One demo of ``task`` at ``speed`` (2 = twice as fast), goals perturbed by ``rng`` (or ``goal_offset``)."""
        start, goals, bumps = self._params()
        dur = self.duration_s / speed
        t = np.arange(0.0, dur + 0.5 / self.rate_hz, 1.0 / self.rate_hz)
        tau = t / dur
        dg = rng.normal(0.0, self.demo_goal_std, self.n_channels) if goal_offset is None else goal_offset
        y = start + np.outer(minimum_jerk(tau), goals[task] + dg) + np.outer(np.sin(np.pi * tau) ** 2, bumps[task])
        return Trajectory(t, y, self.channels, task=self.task_names[task], meta={"speed_factor": speed})

    def demos(self, n_per_task: int, rng: np.random.Generator, *, speed_range: tuple[float, float] = (0.8, 1.25)) -> dict[str, list[Trajectory]]:
        """``n_per_task`` demos of every task at speeds drawn log-uniformly in ``speed_range``."""
        out: dict[str, list[Trajectory]] = {}
        for k, name in enumerate(self.task_names):
            out[name] = [
                self.demo(k, rng, speed=float(np.exp(rng.uniform(*np.log(speed_range))))) for _ in range(n_per_task)
            ]
        return out
