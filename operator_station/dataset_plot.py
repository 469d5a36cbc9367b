"""A figure per dataset a person can look at: hand paths of every demonstration and speed profiles.

One row per task: the right-hand path seen from above (x forward, y left) and from the side (x, z), train in
blue and test in orange (robot space), and the right-hand speed over normalised time (human space when the
dataset stores it, robot space otherwise). The left hand is drawn thinner for two-handed tasks.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from operator_station.dataset_stats import hands
from shared.dataset import Dataset
from shared.trajectory import Trajectory

__all__ = ["plot_dataset"]

_COLOURS = {"train": "tab:blue", "test": "tab:orange"}


def _speed(tr: Trajectory, side: int) -> np.ndarray:
    h = hands(tr)[:, side, :]
    dt = float(np.median(np.diff(tr.t_s)))
    k = max(1, int(round(0.05 / dt)))  # 50 ms moving average against sensor noise
    kernel = np.ones(2 * k + 1) / (2 * k + 1)
    p = np.stack([np.convolve(np.pad(h[:, j], k, mode="edge"), kernel, mode="valid") for j in range(3)], axis=1)
    return np.linalg.norm(np.gradient(p, dt, axis=0), axis=1)


def plot_dataset(dataset: Dataset, out_path: str | Path, *, title: str | None = None) -> Path:
    """Draw ``dataset`` into ``out_path`` (PNG or PDF, by extension) and return the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = dataset.tasks
    fig, axes = plt.subplots(len(tasks), 3, figsize=(13, 2.9 * len(tasks)), squeeze=False)
    for row, task in enumerate(tasks):
        ax_top, ax_side, ax_speed = axes[row]
        two_handed = not task.startswith("Bottle")
        for split in ("train", "test"):
            for tr in dataset.of_task(task, split):
                h = hands(tr)
                c = _COLOURS[split]
                ax_top.plot(h[:, 1, 1], h[:, 1, 0], color=c, lw=0.9, alpha=0.8)
                ax_side.plot(h[:, 1, 0], h[:, 1, 2], color=c, lw=0.9, alpha=0.8)
                if two_handed:
                    ax_top.plot(h[:, 0, 1], h[:, 0, 0], color=c, lw=0.5, alpha=0.5)
                    ax_side.plot(h[:, 0, 0], h[:, 0, 2], color=c, lw=0.5, alpha=0.5, ls="--")
                src = dataset.human.get(tr.name, tr)
                v = _speed(src, 1)
                ax_speed.plot(np.linspace(0, 1, v.size), v, color=c, lw=0.8, alpha=0.8)
        ax_top.set_title(f"{task}: hands from above (robot)", fontsize=9)
        ax_top.set_xlabel("y left [m]")
        ax_top.set_ylabel("x forward [m]")
        ax_top.invert_xaxis()
        ax_top.set_aspect("equal", adjustable="datalim")
        ax_side.set_title("hands from the side (robot)", fontsize=9)
        ax_side.set_xlabel("x forward [m]")
        ax_side.set_ylabel("z up [m]")
        ax_side.set_aspect("equal", adjustable="datalim")
        space = "human" if dataset.human else "robot"
        ax_speed.set_title(f"right-hand speed ({space} space)", fontsize=9)
        ax_speed.set_xlabel("normalised time [-]")
        ax_speed.set_ylabel("speed [m/s]")
        for ax in (ax_top, ax_side, ax_speed):
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=8)
    handles = [plt.Line2D([], [], color=c, label=s) for s, c in _COLOURS.items()]
    fig.legend(handles=handles, loc="upper right")
    m = dataset.manifest
    fig.suptitle(title or f"{m.get('preset')} (seed {m.get('seed')}, generator {m.get('generator_version')})")
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
