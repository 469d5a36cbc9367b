"""Versioned save and load of a :class:`TaskLibrary` as one ``.npz`` file (no pickle).

Layout: ``header`` holds UTF-8 JSON {format, version, channels, config, tasks (label, duration_s, n_samples,
n_demos), calibration, meta}; ``channel_scale`` and per task i ``mu_w_i``, ``sigma_w_i`` hold the arrays.
Loading checks the format name and version and rebuilds the mean tables from the weights.
"""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np

from robot_station.prediction.calibration import Calibration
from robot_station.prediction.config import PrompConfig
from robot_station.prediction.promp import TaskPromp, prior_tables
from robot_station.prediction.task_library import TaskLibrary
from shared.errors import ModelError

__all__ = ["FORMAT", "VERSION", "save_library", "load_library"]

FORMAT = "prescient-promp-library"
VERSION = 1


def save_library(lib: TaskLibrary, path: str) -> None:
    """Write ``lib`` to ``path`` (a ``.npz``; the suffix is added by numpy if missing)."""
    header = {
        "format": FORMAT,
        "version": VERSION,
        "channels": list(lib.channels),
        "config": dataclasses.asdict(lib.config),
        "tasks": [
            {"task": t.task, "duration_s": t.duration_s, "n_samples": t.n_samples, "n_demos": t.n_demos} for t in lib.tasks
        ],
        "calibration": None if lib.calibration is None else lib.calibration.to_dict(),
        "meta": dict(lib.meta),
    }
    arrays = {"header": np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8), "channel_scale": lib.channel_scale}
    for i, t in enumerate(lib.tasks):
        arrays[f"mu_w_{i}"] = t.mu_w
        arrays[f"sigma_w_{i}"] = t.sigma_w
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    np.savez_compressed(path, allow_pickle=False, **arrays)


def load_library(path: str) -> TaskLibrary:
    """Read a library written by :func:`save_library`.

    Raises:
        ModelError: missing file, not a library, or a version this code cannot read.
    """
    try:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(bytes(z["header"]).decode("utf-8"))
            if header.get("format") != FORMAT:
                raise ModelError(f"{path!r} is not a ProMP library (format {header.get('format')!r}); train one with `teleop train`")
            if header.get("version") != VERSION:
                raise ModelError(
                    f"{path!r} has library version {header.get('version')!r}; this code reads version {VERSION}: retrain it with `teleop train`"
                )
            config = PrompConfig(**header["config"])
            n_ch = len(header["channels"])
            tasks = []
            for i, td in enumerate(header["tasks"]):
                mu = np.array(z[f"mu_w_{i}"], dtype=np.float64)
                sigma = np.array(z[f"sigma_w_{i}"], dtype=np.float64)
                mean_table, var_table = prior_tables(mu, sigma, n_ch, config)
                tasks.append(
                    TaskPromp(
                        task=td["task"],
                        n_channels=n_ch,
                        n_basis=config.n_basis,
                        duration_s=float(td["duration_s"]),
                        n_samples=int(td["n_samples"]),
                        n_demos=int(td["n_demos"]),
                        mu_w=mu,
                        sigma_w=sigma,
                        mean_table=mean_table,
                        var_table=var_table,
                    )
                )
            scale = np.array(z["channel_scale"], dtype=np.float64)
    except (OSError, KeyError, ValueError) as e:
        raise ModelError(f"cannot read ProMP library {path!r}: {e}") from e
    cal = header.get("calibration")
    return TaskLibrary(
        channels=tuple(header["channels"]),
        config=config,
        tasks=tuple(tasks),
        channel_scale=scale,
        calibration=None if cal is None else Calibration.from_dict(cal),
        meta=header.get("meta", {}),
    )
