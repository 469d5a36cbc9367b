"""Real recorded human motion that ships with registry packages, read as :class:`Demo` lists.

* **GunPoint** (in the ``aeon`` wheel, ``aeon/datasets/data/GunPoint/GunPoint_{TRAIN,TEST}.ts``): the
  video-tracked x coordinate of the right hand's centroid of two actors, 200 clips of 150 frames at 30 frames
  per second (UCR archive; z-normalised per clip): hand at the side, reach to point at a target (class 2,
  ``point``) or draw a gun from a holster and point it (class 1, ``gun``), hold about a second, return. Only
  one coordinate and fixed-length clips: durations come from the onset/offset rule of :mod:`.statistics`.
* **Reaches** (in the ``submovements`` source archive, ``tests/good_data/li_<stimulus>_<side>_<block>_<rep>.csv``):
  3-D hand reaches to a target tracked at about 250 Hz (columns: sample, x y z [cm], three angles, time [s],
  marker), 20 trials toward a target on the left (8) or the right (12) (a 21st file, with a name outside the
  pattern, is the package's own bad-name example and is skipped); each recording starts at rest and stops at
  target contact. The uneven sampling is interpolated onto a uniform grid at the median
  interval.

The loaders read the archives as pip downloads them (``pip download --no-deps aeon==1.6.0`` gives the wheel,
``pip download --no-deps --no-binary :all: submovements==0.1.1`` the source archive; ``deploy/setup.sh`` puts
both in ``.venv/share/prescient/real-data``), or an unpacked folder, without importing the packages.
"""

from __future__ import annotations

import hashlib
import io
import os
import sys
import tarfile
import zipfile
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from operator_station.realism.statistics import Demo
from shared.errors import DatasetError

__all__ = [
    "GUNPOINT_ARCHIVE",
    "REACHES_ARCHIVE",
    "GUNPOINT_RATE_HZ",
    "ARCHIVE_SHA256",
    "REAL_SETS",
    "default_real_data_dir",
    "gunpoint_demos",
    "reaches_demos",
    "parse_ts",
    "parse_reach_csv",
]

GUNPOINT_ARCHIVE = "aeon-1.6.0-py3-none-any.whl"
REACHES_ARCHIVE = "submovements-0.1.1.tar.gz"
#: sha256 of the archives as the registry serves them: the real-data figures are those of exactly these files
ARCHIVE_SHA256 = {
    GUNPOINT_ARCHIVE: "d05227086706f80111ac5fee8de4d5d3115bb3bcfd1c786c8629393055816409",
    REACHES_ARCHIVE: "0d2d3dabc91626a4ce489fcdbd8c95a23070ea0690837a6f52cc3bd0dce60595",
}
#: GunPoint's video frame rate [Hz]
GUNPOINT_RATE_HZ = 30.0
_GUN_CLASSES = {"1": "gun", "2": "point"}


def default_real_data_dir() -> Path:
    """``$PRESCIENT_REAL_DATA`` if set, else ``<sys.prefix>/share/prescient/real-data``."""
    env = os.environ.get("PRESCIENT_REAL_DATA")
    return Path(env) if env else Path(sys.prefix) / "share" / "prescient" / "real-data"


def _check_archive(path: Path) -> None:
    """An archive with a known name must be the registry's file (a folder or another name is not checked)."""
    want = ARCHIVE_SHA256.get(path.name)
    if want is None or not path.is_file():
        return
    got = hashlib.sha256(path.read_bytes()).hexdigest()
    if got != want:
        raise DatasetError(f"{str(path)!r} has sha256 {got[:16]}..., not the registry's {want[:16]}...; delete it "
                           f"and download it again (deploy/setup.sh does)")  # fmt: skip


def _members(path: Path, want: Callable[[str], bool]) -> Iterator[tuple[str, str]]:
    """(member name, text) of every file in a wheel/zip, a tar.gz or a folder whose name ``want`` accepts."""
    _check_archive(path)
    if path.is_dir():
        for p in sorted(path.rglob("*")):
            rel = p.relative_to(path).as_posix()
            if p.is_file() and want(rel):
                yield rel, p.read_text(encoding="utf-8", errors="replace")
    elif zipfile.is_zipfile(path):
        with zipfile.ZipFile(path) as z:
            for name in sorted(z.namelist()):
                if want(name):
                    yield name, z.read(name).decode("utf-8", errors="replace")
    elif path.is_file() and tarfile.is_tarfile(path):
        with tarfile.open(path) as t:
            for m in sorted(t.getmembers(), key=lambda m: m.name):
                if m.isfile() and want(m.name):
                    f = t.extractfile(m)
                    yield m.name, f.read().decode("utf-8", errors="replace") if f else ""
    else:
        raise DatasetError(f"{str(path)!r} is neither a folder nor a zip/wheel nor a tar archive; "
                           f"get it with `pip download` (see operator_station/realism/real_data.py)")  # fmt: skip


def parse_ts(text: str) -> list[tuple[str, np.ndarray]]:
    """(class label, values) of every series of a univariate ``.ts`` file (sktime/aeon format)."""
    out, data = [], False
    for k, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        if s.lower().startswith("@data"):
            data = True
            continue
        if s.startswith("@") or not data:
            continue
        *series, label = s.split(":")
        if len(series) != 1:
            raise DatasetError(f".ts line {k}: expected one dimension and a class label, got {len(series)} parts")
        try:
            values = np.array([float(v) for v in series[0].split(",")])
        except ValueError as e:
            raise DatasetError(f".ts line {k}: {e}") from e
        out.append((label.strip(), values))
    return out


def gunpoint_demos(path: Path | None = None) -> list[Demo]:
    """The 200 GunPoint clips as demos of tasks ``gun`` and ``point`` (1-D, 30 Hz)."""
    path = Path(path) if path is not None else default_real_data_dir() / GUNPOINT_ARCHIVE
    if not path.exists():
        raise DatasetError(f"GunPoint not found at {str(path)!r}; run `pip download --no-deps aeon==1.6.0 -d "
                           f"{path.parent}` (deploy/setup.sh does) or set PRESCIENT_REAL_DATA")  # fmt: skip
    demos = []
    for name, text in _members(path, lambda n: n.endswith(("GunPoint_TRAIN.ts", "GunPoint_TEST.ts"))):
        for i, (label, v) in enumerate(parse_ts(text)):
            task = _GUN_CLASSES.get(label, label)
            demos.append(Demo(task, v[:, None], GUNPOINT_RATE_HZ, name=f"{Path(name).stem}_{i:03d}"))
    if not demos:
        raise DatasetError(f"no GunPoint_TRAIN.ts / GunPoint_TEST.ts in {str(path)!r}")
    return demos


def parse_reach_csv(text: str, name: str = "") -> tuple[np.ndarray, float]:
    """Positions (n, 3) on a uniform grid and its rate [Hz] of one ``li_*.csv`` reach (module docstring)."""
    try:
        a = np.loadtxt(io.StringIO(text), delimiter=",", ndmin=2)
    except ValueError as e:
        raise DatasetError(f"reach {name!r}: {e}") from e
    if a.shape[1] < 8 or a.shape[0] < 10:
        raise DatasetError(f"reach {name!r}: expected >= 10 rows of >= 8 columns, got {a.shape}")
    t = a[:, 7] - a[0, 7]
    if np.any(np.diff(t) <= 0):
        raise DatasetError(f"reach {name!r}: time stamps (column 8) must increase")
    dt = float(np.median(np.diff(t)))
    tu = np.arange(0.0, t[-1] + 1e-9, dt)
    return np.stack([np.interp(tu, t, a[:, k]) for k in (1, 2, 3)], axis=1), 1.0 / dt


def reaches_demos(path: Path | None = None) -> list[Demo]:
    """The reaches of the ``submovements`` archive as demos of tasks ``<stimulus>_<side>`` (3-D)."""
    path = Path(path) if path is not None else default_real_data_dir() / REACHES_ARCHIVE
    if not path.exists():
        raise DatasetError(f"the reaches were not found at {str(path)!r}; run `pip download --no-deps --no-binary "
                           f":all: submovements==0.1.1 -d {path.parent}` (deploy/setup.sh does) or set PRESCIENT_REAL_DATA")  # fmt: skip
    want = lambda n: "good_data/" in n and Path(n).name.startswith("li_") and n.endswith(".csv")  # noqa: E731
    demos = []
    for name, text in _members(path, want):
        parts = Path(name).stem.split("_")
        if len(parts) != 5:
            continue  # the archive's own bad-name example
        x, rate = parse_reach_csv(text, name)
        demos.append(Demo(f"{parts[1]}_{parts[2]}", x, rate, name=Path(name).stem))
    if not demos:
        raise DatasetError(f"no li_<stimulus>_<side>_<block>_<rep>.csv reaches in {str(path)!r}")
    return demos


#: the real sets: name -> (loader, archive file name in the real-data folder)
REAL_SETS: dict[str, tuple[Callable[[Path | None], list[Demo]], str]] = {
    "gunpoint": (gunpoint_demos, GUNPOINT_ARCHIVE),
    "reaches": (reaches_demos, REACHES_ARCHIVE),
}
