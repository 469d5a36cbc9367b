"""The realism figure: each statistic of each dataset group beside the real sets', with its range shaded."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

__all__ = ["plot_realism"]


def plot_realism(report: Mapping[str, Any], out: Path) -> Path:
    """One panel per statistic: a dot per dataset group and per real set, the required range shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from operator_station.realism.statistics import STATISTICS

    groups = list(report["datasets"])
    reals = list(report["real"])
    fig, axes = plt.subplots(3, 4, figsize=(15, 9))
    for ax, s in zip(axes.flat, STATISTICS):
        labels, values, colours, ranges = [], [], [], []
        for g in groups:
            e = report["datasets"][g]["statistics"][s]
            labels.append(g)
            values.append(e["value"])
            colours.append("tab:blue")
            ranges.append(e["range"])
        for r in reals:
            labels.append(f"real: {r}")
            values.append(report["real"][r]["median"].get(s))
            colours.append("tab:orange")
        xs = [i for i, v in enumerate(values) if v is not None]
        ax.scatter(xs, [values[i] for i in xs], c=[colours[i] for i in xs])
        y0, y1 = ax.get_ylim()
        for lo, hi in ranges:  # open ends shaded to the plot's edge
            ax.axhspan(lo if lo is not None else y0, hi if hi is not None else y1, color="tab:green", alpha=0.08)
        ax.set_ylim(y0, y1)
        ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right", fontsize=7)
        ax.set_title(s, fontsize=9)
    for ax in list(axes.flat)[len(STATISTICS):]:
        ax.axis("off")
    fig.suptitle("realism: generated (blue, required range green) beside real human motion (orange)")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
