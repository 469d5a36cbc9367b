"""Operator motion datasets: the on-disk format, its reader and writer, and a loader for the published layout.

Format (documented for users in ``docs/datasets.md``)::

    DIR/manifest.json          format, generator version, preset, seed, rate, channels with units, one entry
                               per trajectory (name, task, split, file, seed, speed factor, ...)
    DIR/train/<name>.csv       robot-space commands, one file per trajectory
    DIR/test/<name>.csv
    DIR/human/<name>.csv       optional: the same motion in human space (before retargeting)

Each CSV has one header line ``t_s,<channel>,<channel>,...`` then one row per sample (100 Hz, t_s from 0),
comma-separated, SI units (m, rad) as listed in the manifest. Robot-space files hold exactly
:data:`shared.channels.CHANNEL_NAMES`.

Published layout (Zenodo record 5913573, Penco et al.): ``datasetMultipleTasks/<Task>/p*.csv`` with 7 columns
(waist z, right hand x y z, left hand x y z), comma-separated, no header, 100 Hz; ``c*.csv`` (centre of mass)
and other ``*.csv`` (the 32 joint positions) when present. Their column layouts are not documented, so
:class:`PublishedLayout` makes them configurable.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from shared.channels import CHANNEL_INDEX, CHANNEL_NAMES, COMMAND_CHANNELS
from shared.errors import DatasetError
from shared.trajectory import Trajectory

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "RATE_HZ",
    "Dataset",
    "save_dataset",
    "append_trajectories",
    "load_dataset",
    "read_trajectory_csv",
    "write_trajectory_csv",
    "PublishedLayout",
    "ICUB_32_JOINTS",
    "load_published",
]

FORMAT_NAME = "prescient-dataset"
FORMAT_VERSION = 1
#: sample rate of every dataset trajectory [Hz]
RATE_HZ = 100.0
SPLITS = ("train", "test")


@dataclass(frozen=True)
class Dataset:
    """Train and test trajectories of one dataset, in robot space.

    Attributes:
        train: training trajectories (channels == :data:`shared.channels.CHANNEL_NAMES`, t_s from 0 at 100 Hz,
            ``task`` set, ``meta`` with at least split, seed, generator_version, speed_factor, preset).
        test: test trajectories (same conventions).
        manifest: dataset-level facts (format, generator_version, preset, seed, rate_hz, channels, ...).
        human: optional human-space version of trajectories, by trajectory name.
    """

    train: tuple[Trajectory, ...]
    test: tuple[Trajectory, ...]
    manifest: Mapping[str, Any]
    human: Mapping[str, Trajectory] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "train", tuple(self.train))
        object.__setattr__(self, "test", tuple(self.test))
        names = [t.name for t in self.train + self.test]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise DatasetError(f"dataset has duplicate trajectory names {dup}; names must be unique")
        for tr in self.train + self.test:
            if tr.channels != CHANNEL_NAMES:
                raise DatasetError(
                    f"trajectory {tr.name!r} has channels {list(tr.channels)[:4]}...; dataset trajectories must hold "
                    f"exactly shared.channels.CHANNEL_NAMES in that order"
                )
            if tr.task is None:
                raise DatasetError(f"trajectory {tr.name!r} has no task label")

    @property
    def tasks(self) -> tuple[str, ...]:
        """Task labels in order of first appearance (train, then test)."""
        seen: dict[str, None] = {}
        for t in self.train + self.test:
            seen.setdefault(str(t.task), None)
        return tuple(seen)

    def split(self, name: str) -> tuple[Trajectory, ...]:
        """``"train"`` or ``"test"`` trajectories."""
        if name not in SPLITS:
            raise DatasetError(f"unknown split {name!r}; valid: {SPLITS}")
        return self.train if name == "train" else self.test

    def of_task(self, task: str, split: str) -> tuple[Trajectory, ...]:
        """The trajectories of ``task`` in ``split``."""
        return tuple(t for t in self.split(split) if t.task == task)


# ---------------------------------------------------------------------------------------------------- CSV
def write_trajectory_csv(traj: Trajectory, path: Path) -> None:
    """Write ``traj`` as ``t_s,<channels>`` header + rows (6 decimals for t_s, 7 significant digits below 1 mm)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    data = np.column_stack([traj.t_s, traj.values])
    header = ",".join(("t_s",) + tuple(traj.channels))
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.7g")


def _parse_rows(path: Path, lines: Sequence[str], first_line_no: int, n_cols: int | None) -> np.ndarray:
    rows: list[list[float]] = []
    for i, line in enumerate(lines):
        line_no = first_line_no + i
        s = line.strip()
        if not s:
            continue
        parts = s.split(",")
        if n_cols is not None and len(parts) != n_cols:
            raise DatasetError(f"{path}: line {line_no}: expected {n_cols} comma-separated values, found {len(parts)}")
        try:
            row = [float(p) for p in parts]
        except ValueError:
            bad = next(p for p in parts if not _is_float(p))
            raise DatasetError(f"{path}: line {line_no}: {bad.strip()!r} is not a number") from None
        if not all(math.isfinite(x) for x in row):
            raise DatasetError(f"{path}: line {line_no}: NaN or infinite value")
        if n_cols is None:
            n_cols = len(parts)
        rows.append(row)
    if not rows:
        raise DatasetError(f"{path}: no data rows")
    return np.array(rows, dtype=np.float64)


def _is_float(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def _read_lines(path: Path) -> list[str]:
    try:
        return path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise DatasetError(f"{path}: file not found (is the dataset complete?)") from None
    except UnicodeDecodeError as e:
        raise DatasetError(f"{path}: not a text file ({e})") from e


def read_trajectory_csv(path: Path, *, expected_channels: Sequence[str] | None = None, **traj_kwargs: Any) -> Trajectory:
    """Read a dataset CSV (header ``t_s,<channels>``). Raises DatasetError naming the file and line."""
    lines = _read_lines(path)
    if not lines:
        raise DatasetError(f"{path}: line 1: empty file, expected a header 't_s,<channel>,...'")
    header = [h.strip() for h in lines[0].split(",")]
    if header[0] != "t_s" or len(header) < 2:
        raise DatasetError(f"{path}: line 1: header must start with 't_s' followed by channel names, got {lines[0][:60]!r}")
    channels = tuple(header[1:])
    if expected_channels is not None and channels != tuple(expected_channels):
        missing = [c for c in expected_channels if c not in channels]
        raise DatasetError(f"{path}: line 1: channels do not match the manifest (missing {missing}, got {len(channels)})")
    data = _parse_rows(path, lines[1:], 2, len(header))
    t = data[:, 0]
    if t.shape[0] > 1 and not np.all(np.diff(t) > 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise DatasetError(f"{path}: line {k + 3}: t_s does not increase")
    return Trajectory(t, data[:, 1:], channels, **traj_kwargs)


# ------------------------------------------------------------------------------------------------ dataset
_META_KEYS = ("split", "seed", "generator_version", "speed_factor", "preset")


def save_dataset(dataset: Dataset, path: str | Path) -> Path:
    """Write ``dataset`` to directory ``path`` (created; existing trajectory files are overwritten).

    Returns:
        The manifest path.
    """
    root = Path(path)
    root.mkdir(parents=True, exist_ok=True)
    entries = []
    for split in SPLITS:
        for tr in dataset.split(split):
            if not re.fullmatch(r"[A-Za-z0-9_.-]+", tr.name or ""):
                raise DatasetError(f"trajectory name {tr.name!r} cannot be a file name (use letters, digits, _ . -)")
            rel = f"{split}/{tr.name}.csv"
            write_trajectory_csv(tr, root / rel)
            entry: dict[str, Any] = {"name": tr.name, "task": tr.task, "file": rel}
            entry.update({k: _jsonable(v) for k, v in tr.meta.items()})
            entry["split"] = split
            h = dataset.human.get(tr.name)
            if h is not None:
                hrel = f"human/{tr.name}.csv"
                write_trajectory_csv(h, root / hrel)
                entry["human_file"] = hrel
                entry["human_meta"] = {k: _jsonable(v) for k, v in h.meta.items()}
            entry["n_samples"] = tr.n_samples
            entry["duration_s"] = round(tr.duration_s, 6)
            entries.append(entry)
    manifest = {k: _jsonable(v) for k, v in dataset.manifest.items() if k != "trajectories"}
    manifest.update(
        {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "rate_hz": RATE_HZ,
            "channels": [{"name": c.name, "unit": c.unit, "description": c.description} for c in COMMAND_CHANNELS],
            "tasks": list(dataset.tasks),
            "trajectories": entries,
        }
    )
    mpath = root / "manifest.json"
    mpath.write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    return mpath


def append_trajectories(path: str | Path, trajectories: Sequence[Trajectory], *, split: str = "train",
                        human: Mapping[str, Trajectory] | None = None,
                        manifest_defaults: Mapping[str, Any] | None = None) -> Path:
    """Add robot-space ``trajectories`` (names not yet in the dataset) to ``split`` of the dataset at ``path``,
    with their human-space versions from ``human`` (by name) where given, created if it has no manifest yet
    (then with ``manifest_defaults``, e.g. its preset). Only the new CSVs and the manifest are written; the
    manifest is replaced atomically (a crash leaves the old one).

    Returns:
        The manifest path.
    """
    root = Path(path)
    root.mkdir(parents=True, exist_ok=True)
    mpath = root / "manifest.json"
    if split not in SPLITS:
        raise DatasetError(f"unknown split {split!r}; valid: {SPLITS}")
    if mpath.exists():
        load_dataset(root, with_human=False)  # refuse to append to something that is not a dataset
        manifest = json.loads(mpath.read_text(encoding="utf-8"))
    else:
        manifest = {"preset": None, "seed": None, "generator_version": None, **dict(manifest_defaults or {}),
                    "trajectories": []}  # fmt: skip
    entries = list(manifest.get("trajectories", []))
    names = {e.get("name") for e in entries}
    for tr in trajectories:
        if tr.channels != CHANNEL_NAMES:
            raise DatasetError(f"trajectory {tr.name!r}: a dataset holds robot-space trajectories on CHANNEL_NAMES")
        if tr.name in names or not re.fullmatch(r"[A-Za-z0-9_.-]+", tr.name or ""):
            raise DatasetError(f"trajectory name {tr.name!r} is already in {root} or cannot be a file name")
        rel = f"{split}/{tr.name}.csv"
        write_trajectory_csv(tr, root / rel)
        entry: dict[str, Any] = {"name": tr.name, "task": tr.task, "file": rel}
        entry.update({k: _jsonable(v) for k, v in tr.meta.items()})
        h = (human or {}).get(tr.name)
        if h is not None:
            write_trajectory_csv(h, root / f"human/{tr.name}.csv")
            entry.update(human_file=f"human/{tr.name}.csv", human_meta={k: _jsonable(v) for k, v in h.meta.items()})
        entry.update(split=split, n_samples=tr.n_samples, duration_s=round(tr.duration_s, 6))
        entries.append(entry)
        names.add(tr.name)
    manifest.update(format=FORMAT_NAME, format_version=FORMAT_VERSION, rate_hz=RATE_HZ,
                    channels=[{"name": c.name, "unit": c.unit, "description": c.description} for c in COMMAND_CHANNELS],
                    tasks=list(dict.fromkeys(str(e["task"]) for e in entries)), trajectories=entries)  # fmt: skip
    tmp = mpath.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    tmp.replace(mpath)
    return mpath


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, Mapping):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def load_dataset(path: str | Path, *, with_human: bool = True) -> Dataset:
    """Read a dataset written by :func:`save_dataset` (robot-space trajectories, and human-space ones if any)."""
    root = Path(path)
    mpath = root / "manifest.json"
    try:
        manifest = json.loads("\n".join(_read_lines(mpath)))
    except json.JSONDecodeError as e:
        raise DatasetError(f"{mpath}: line {e.lineno}: invalid JSON ({e.msg})") from e
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT_NAME:
        raise DatasetError(f"{mpath}: not a {FORMAT_NAME} manifest (missing \"format\": \"{FORMAT_NAME}\")")
    if int(manifest.get("format_version", -1)) > FORMAT_VERSION:
        raise DatasetError(f"{mpath}: format_version {manifest.get('format_version')} is newer than this reader ({FORMAT_VERSION})")
    splits: dict[str, list[Trajectory]] = {s: [] for s in SPLITS}
    human: dict[str, Trajectory] = {}
    for i, entry in enumerate(manifest.get("trajectories", [])):
        try:
            name, task, rel, split = entry["name"], entry["task"], entry["file"], entry["split"]
        except (KeyError, TypeError):
            raise DatasetError(f"{mpath}: trajectory entry {i} lacks name, task, file or split") from None
        if split not in SPLITS:
            raise DatasetError(f"{mpath}: trajectory {name!r} has split {split!r}; valid: {SPLITS}")
        meta = {k: v for k, v in entry.items() if k not in ("name", "task", "file", "human_file", "human_meta", "n_samples", "duration_s")}
        for k in _META_KEYS:
            meta.setdefault(k, manifest.get(k))
        splits[split].append(read_trajectory_csv(root / rel, expected_channels=CHANNEL_NAMES, task=task, name=name, meta=meta))
        if with_human and entry.get("human_file"):
            hmeta = dict(entry.get("human_meta", {}))
            human[name] = read_trajectory_csv(root / entry["human_file"], task=task, name=name, meta=hmeta)
    return Dataset(tuple(splits["train"]), tuple(splits["test"]), {k: v for k, v in manifest.items() if k != "trajectories"}, human)


# -------------------------------------------------------------------------------------- published layout
#: assumed order of the 32 joint columns of the published joint files (YARP part order: torso, head, arms,
#: legs; the publication does not document it -- override with PublishedLayout.joint_columns)
ICUB_32_JOINTS: tuple[str, ...] = (
    "torso_pitch", "torso_roll", "torso_yaw",
    "neck_pitch", "neck_roll", "neck_yaw",
    "l_shoulder_pitch", "l_shoulder_roll", "l_shoulder_yaw", "l_elbow", "l_wrist_prosup", "l_wrist_pitch", "l_wrist_yaw",
    "r_shoulder_pitch", "r_shoulder_roll", "r_shoulder_yaw", "r_elbow", "r_wrist_prosup", "r_wrist_pitch", "r_wrist_yaw",
    "l_hip_pitch", "l_hip_roll", "l_hip_yaw", "l_knee", "l_ankle_pitch", "l_ankle_roll",
    "r_hip_pitch", "r_hip_roll", "r_hip_yaw", "r_knee", "r_ankle_pitch", "r_ankle_roll",
)

#: values given to channels a published trajectory does not contain (robot's nominal stance) [m, rad]
NOMINAL_COMMAND: Mapping[str, float] = {
    "com_x": 0.0, "com_y": 0.0, "waist_z": 0.606,
    "l_hand_x": 0.11, "l_hand_y": 0.16, "l_hand_z": 0.55,
    "r_hand_x": 0.11, "r_hand_y": -0.16, "r_hand_z": 0.55,
    "l_shoulder_yaw": 0.0, "l_elbow": 0.5, "l_wrist_prosup": 0.0,
    "r_shoulder_yaw": 0.0, "r_elbow": 0.5, "r_wrist_prosup": 0.0,
    "neck_pitch": 0.0, "neck_yaw": 0.0, "torso_pitch": 0.0, "torso_yaw": 0.0, "torso_roll": 0.0,
}


@dataclass(frozen=True)
class PublishedLayout:
    """Column layout and frame of the published files.

    Attributes:
        position_columns: channel of each column of ``p*.csv`` (documented: waist z, right hand xyz, left hand xyz).
        com_columns: channels of the columns of ``c*.csv`` (undocumented; default x, y, then a z ignored as
            ``None``). ``None`` entries are skipped.
        joint_columns: joint name of each column of the joint files (undocumented; default
            :data:`ICUB_32_JOINTS`); only names among the command channels are used.
        joint_unit: ``"rad"``, ``"deg"`` or ``"auto"`` (degrees if any |value| > 2 pi).
        position_signs: sign applied to x, y, z of every position, to turn the published frame into ours
            (x forward, y left, z up).
        position_offset_m: added to x, y, z after the signs [m].
        rate_hz: sample rate of the files [Hz].
        test_fraction: share of each task's files (highest ids) put in the test split.
    """

    position_columns: tuple[str, ...] = ("waist_z", "r_hand_x", "r_hand_y", "r_hand_z", "l_hand_x", "l_hand_y", "l_hand_z")
    com_columns: tuple[str | None, ...] = ("com_x", "com_y", None)
    joint_columns: tuple[str, ...] = ICUB_32_JOINTS
    joint_unit: str = "auto"
    position_signs: tuple[float, float, float] = (1.0, 1.0, 1.0)
    position_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rate_hz: float = RATE_HZ
    test_fraction: float = 0.5

    def __post_init__(self) -> None:
        from shared.errors import ConfigError

        for cols, nm in ((self.position_columns, "position_columns"), (self.com_columns, "com_columns")):
            bad = [c for c in cols if c is not None and c not in CHANNEL_INDEX]
            if bad:
                raise ConfigError(f"PublishedLayout.{nm}: unknown channels {bad}; valid: {CHANNEL_NAMES}")
        if self.joint_unit not in ("rad", "deg", "auto"):
            raise ConfigError(f"PublishedLayout.joint_unit = {self.joint_unit!r}; valid: 'rad', 'deg', 'auto'")
        if not (0.0 <= self.test_fraction <= 1.0):
            raise ConfigError(f"PublishedLayout.test_fraction = {self.test_fraction!r} outside [0, 1]")
        if not self.rate_hz > 0:
            raise ConfigError(f"PublishedLayout.rate_hz = {self.rate_hz!r} must be > 0 Hz")


_ID = re.compile(r"^([A-Za-z_]*?)(\d+)$")


def _read_plain_csv(path: Path, n_cols: int | None) -> np.ndarray:
    lines = _read_lines(path)
    return _parse_rows(path, lines, 1, n_cols)


def _convert_position(layout: PublishedLayout, name: str, v: np.ndarray) -> np.ndarray:
    axis = {"x": 0, "y": 1, "z": 2}[name[-1]]
    return layout.position_signs[axis] * v + layout.position_offset_m[axis]


def _published_task(task_dir: Path, task: str, layout: PublishedLayout) -> list[Trajectory]:
    files = sorted(p for p in task_dir.iterdir() if p.suffix == ".csv" and p.is_file())
    groups: dict[int, dict[str, Path]] = {}
    for f in files:
        m = _ID.match(f.stem)
        if not m:
            continue
        prefix, idx = m.group(1), int(m.group(2))
        kind = "p" if prefix == "p" else "c" if prefix == "c" else "q"
        groups.setdefault(idx, {})[kind] = f
    out = []
    for idx in sorted(groups):
        g = groups[idx]
        if "p" not in g:
            continue
        p = _read_plain_csv(g["p"], len(layout.position_columns))
        n = p.shape[0]
        values = np.tile(np.array([NOMINAL_COMMAND[c] for c in CHANNEL_NAMES]), (n, 1))
        measured = []
        for j, name in enumerate(layout.position_columns):
            values[:, CHANNEL_INDEX[name]] = _convert_position(layout, name, p[:, j])
            measured.append(name)
        files_used = [g["p"].name]
        for kind in ("c", "q"):
            if kind not in g:
                continue
            cols = layout.com_columns if kind == "c" else layout.joint_columns
            arr = _read_plain_csv(g[kind], len(cols))
            if arr.shape[0] != n:
                raise DatasetError(
                    f"{g[kind]}: has {arr.shape[0]} rows but {g['p'].name} has {n}; files of one trajectory must align"
                )
            if kind == "q":
                deg = layout.joint_unit == "deg" or (layout.joint_unit == "auto" and np.max(np.abs(arr)) > 2 * np.pi)
                if deg:
                    arr = np.deg2rad(arr)
            for j, col in enumerate(cols):
                if col is None or col not in CHANNEL_INDEX:
                    continue
                v = arr[:, j]
                if kind == "c":
                    v = _convert_position(layout, col, v)
                values[:, CHANNEL_INDEX[col]] = v
                measured.append(col)
            files_used.append(g[kind].name)
        t = np.arange(n) / layout.rate_hz
        meta = {
            "source": "published",
            "files": files_used,
            "measured_channels": measured,
            "seed": None,
            "generator_version": None,
            "speed_factor": None,
            "preset": None,
            "published_id": idx,
        }
        out.append(Trajectory(t, values, CHANNEL_NAMES, task=task, name=f"{task}_p{idx}", meta=meta))
    return out


def load_published(root: str | Path, *, layout: PublishedLayout | None = None) -> Dataset:
    """Load the published layout into robot-space trajectories on the command channels.

    Args:
        root: a dataset folder such as ``datasetMultipleTasks`` (holding ``<Task>/p*.csv``), or one task folder
            holding ``p*.csv`` directly (the folder name is the task).
        layout: column layouts and frame; see :class:`PublishedLayout`.

    Channels that the files do not contain keep the robot's nominal stance value (:data:`NOMINAL_COMMAND`);
    ``meta["measured_channels"]`` lists the ones that were read. Files of one trajectory share their number
    (``p3.csv``, ``c3.csv``, ``q3.csv`` or ``3.csv``). In each task the highest ``test_fraction`` of the
    numbers form the test split.

    Raises:
        DatasetError: no ``p*.csv`` found, or a malformed file (the message names the file and line).
    """
    lay = layout or PublishedLayout()
    base = Path(root)
    if not base.is_dir():
        raise DatasetError(f"{base}: not a directory (expected e.g. datasetMultipleTasks/ with one folder per task)")
    task_dirs = sorted(d for d in base.iterdir() if d.is_dir())
    if any(base.glob("p*.csv")):
        task_dirs = [base]
    train: list[Trajectory] = []
    test: list[Trajectory] = []
    for d in task_dirs:
        trajs = _published_task(d, d.name, lay)
        n_test = int(round(len(trajs) * lay.test_fraction))
        cut = len(trajs) - n_test
        for i, tr in enumerate(trajs):
            split = "train" if i < cut else "test"
            meta = dict(tr.meta)
            meta["split"] = split
            tr = Trajectory(tr.t_s, tr.values, tr.channels, task=tr.task, name=tr.name, meta=meta)
            (train if split == "train" else test).append(tr)
    if not train and not test:
        raise DatasetError(f"{base}: no p*.csv files found under it (layout: <Task>/p<number>.csv)")
    manifest = {
        "format": FORMAT_NAME,
        "source": "published",
        "preset": None,
        "seed": None,
        "generator_version": None,
        "rate_hz": lay.rate_hz,
    }
    return Dataset(tuple(train), tuple(test), manifest)
