"""The import rules of pyproject.toml ([tool.importlinter]) hold for the tree, and fail when one is broken.

Each broken case is a copy of the packages in a temporary tree with one import added, checked by the same
``lint-imports`` CI runs (``.ci/run``), on that copy only."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("shared", "robot_station", "operator_station", "netem", "lab")
LINT = Path(sys.executable).with_name("lint-imports")


def _lint(tree: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return subprocess.run([str(LINT), str(tree / "pyproject.toml"), "--no-cache"], cwd=tree, env=env,
                          capture_output=True, text=True, timeout=300)  # fmt: skip


def _copy(tmp: Path) -> Path:
    for p in PACKAGES:
        shutil.copytree(ROOT / p, tmp / p, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copy(ROOT / "pyproject.toml", tmp / "pyproject.toml")
    return tmp


pytestmark = pytest.mark.skipif(not LINT.is_file(), reason=f"lint-imports is not installed beside {sys.executable}")


def test_the_tree_keeps_every_contract(tmp_path: Path) -> None:
    r = _lint(_copy(tmp_path))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "3 kept, 0 broken" in r.stdout


@pytest.mark.parametrize("where, line, contract", [
    ("shared/errors.py", "import robot_station.estop", "shared is the contract"),
    ("operator_station/retargeting.py", "from robot_station import estop", "the stations meet only on the wire"),
    ("netem/delay_line.py", "import operator_station.jitter_buffer", "the stations meet only on the wire"),
    ("robot_station/estop.py", "def _later():\n    import lab.cli  # a function-level import counts too", "nothing imports lab"),
])  # fmt: skip
def test_each_contract_fails_when_broken(tmp_path: Path, where: str, line: str, contract: str) -> None:
    tree = _copy(tmp_path)
    f = tree / where
    f.write_text(f.read_text() + "\n\n" + line + "\n")
    r = _lint(tree)
    assert r.returncode != 0, r.stdout
    broken = [ln for ln in r.stdout.splitlines() if ln.startswith(contract)]
    assert broken and broken[0].rstrip().endswith("BROKEN"), r.stdout
