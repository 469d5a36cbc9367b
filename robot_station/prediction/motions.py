"""Where the prediction experiments get their motions: dataset directories or the operator-motion generator,
each trajectory cut to its motion (onset to end) when the generator recorded the boundaries."""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import numpy as np

from shared.errors import DatasetError
from shared.trajectory import Trajectory

__all__ = ["motion_segment", "find_dataset_dirs", "iter_datasets"]


def motion_segment(tr: Trajectory) -> Trajectory:
    """The part of ``tr`` between ``meta["motion_start_s"]`` and ``meta["motion_end_s"]`` (rest before and after
    removed), with times shifted so the onset is at 0 s; ``tr`` unchanged (times shifted) when the meta has no
    boundaries. The offline experiments know the boundaries; online, the station detects the onset."""
    a = tr.meta.get("motion_start_s")
    b = tr.meta.get("motion_end_s")
    t, v = tr.t_s, tr.values
    if a is not None and b is not None:
        sel = (t >= float(a) - 1e-9) & (t <= float(b) + 1e-9)
        if np.count_nonzero(sel) >= 2:
            t, v = t[sel], v[sel]
    return Trajectory(t - t[0], v, tr.channels, tr.task, tr.name, dict(tr.meta))


def find_dataset_dirs(root: str | Path) -> list[Path]:
    """``root`` itself if it holds a ``manifest.json``, else every directory below it that does (sorted)."""
    root = Path(root)
    if (root / "manifest.json").is_file():
        return [root]
    found = sorted(p.parent for p in root.rglob("manifest.json"))
    if not found:
        raise DatasetError(f"no dataset (manifest.json) in or below {str(root)!r}; create one with `teleop dataset`")
    return found


def iter_datasets(root: str | Path | None, presets: tuple[str, ...], seeds: tuple[int, ...]) -> Iterator[tuple[str, int, object]]:
    """Yield (preset, seed, Dataset): loaded from ``root`` when given, else generated for presets x seeds."""
    if root is not None:
        from shared.dataset import load_dataset

        for d in find_dataset_dirs(root):
            ds = load_dataset(d, with_human=False)
            preset = str(ds.manifest.get("preset", d.name))
            if preset in presets:
                yield preset, int(ds.manifest.get("seed", 0)), ds
        return
    from operator_station.inputs import generate_dataset

    for preset in presets:
        for seed in seeds:
            yield preset, seed, generate_dataset(preset, seed)
