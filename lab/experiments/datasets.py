"""Where the prediction experiments get their motions: dataset directories or the operator-motion generator."""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

from shared.dataset import Dataset
from shared.errors import DatasetError

__all__ = ["find_dataset_dirs", "iter_datasets"]


def find_dataset_dirs(root: str | Path) -> list[Path]:
    """``root`` itself if it holds a ``manifest.json``, else every directory below it that does (sorted)."""
    root = Path(root)
    if (root / "manifest.json").is_file():
        return [root]
    found = sorted(p.parent for p in root.rglob("manifest.json"))
    if not found:
        raise DatasetError(f"no dataset (manifest.json) in or below {str(root)!r}; create one with `teleop dataset`")
    return found


def iter_datasets(root: str | Path | None, presets: tuple[str, ...], seeds: tuple[int, ...],
                  generator: str | None = None) -> Iterator[tuple[str, int, Dataset]]:  # fmt: skip
    """Yield (preset, seed, Dataset): loaded from ``root`` when given, else generated for presets x seeds by the
    operator model version ``generator`` (default: the newest)."""
    if root is not None:
        from shared.dataset import load_dataset

        for d in find_dataset_dirs(root):
            ds = load_dataset(d, with_human=False)
            preset = str(ds.manifest.get("preset", d.name))
            if preset in presets:
                yield preset, int(ds.manifest.get("seed", 0)), ds
        return
    from operator_station.humans import GENERATOR_VERSION, generate_dataset

    for preset in presets:
        for seed in seeds:
            yield preset, seed, generate_dataset(preset, seed, generator=generator or GENERATOR_VERSION)
