"""The install: deploy/setup.sh puts the project into the virtual environment .venv/ at exactly the versions of
deploy/constraints.txt, and the README's test command runs the suite with that venv's interpreter.

- The suite itself, run as the README says (`.venv/bin/python -m pytest`), checks its own interpreter: a venv,
  every constrained version installed, every dependency of `.[robot,test,lstm,plot]` constrained (under CI=true it
  fails when run any other way).
- A slow test builds a venv with Debian's own Python (externally managed, PEP 668) from a copy of this checkout
  and checks the same in it, then that a second run of setup.sh installs nothing.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONSTRAINTS = ROOT / "deploy" / "constraints.txt"
README_TEST_COMMAND = "bash deploy/setup.sh && .venv/bin/python -m pytest"
DEBIAN_PYTHON = Path("/usr/bin/python3")

# Run by the interpreter under test: its prefixes and, for every distribution that the project's extras pull in
# (walked through the installed metadata), its installed version.
INSPECT = r"""
import importlib.metadata as md, json, sys
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name as cn
dists = {cn(d.metadata["Name"]): d for d in md.distributions()}
closure, todo, done = {}, [("prescient", frozenset({"robot", "test", "lstm", "plot"}))], set()
while todo:
    name, extras = todo.pop()
    if (name, extras) in done:
        continue
    done.add((name, extras))
    d = dists.get(name)
    closure[name] = d.version if d else None
    for r in (d.requires or []) if d else []:
        req = Requirement(r)
        if req.marker and not any(req.marker.evaluate({"extra": e}) for e in (extras or {""})):
            continue
        todo.append((cn(req.name), frozenset(req.extras)))
closure.pop("prescient", None)
print(json.dumps({"prefix": sys.prefix, "base_prefix": sys.base_prefix, "executable": sys.executable,
                  "installed": closure}))
"""


def _canon(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def read_constraints(path: Path = CONSTRAINTS) -> dict[str, str]:
    pins = {}
    for line in path.read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep and version, f"{path.name}: not an exact pin: {line!r}"
            pins[_canon(name)] = version.strip()
    return pins


def mismatches(pins: dict[str, str], installed: dict[str, str | None]) -> list[str]:
    """What differs between the constraints and the installed dependency closure (empty when they agree).
    A local label is ignored, as pip's == does: torch==2.13.0 is satisfied by 2.13.0+cpu."""
    out = []
    for name, version in sorted(pins.items()):
        got = installed.get(name)
        if got is None:
            out.append(f"{name}: constrained to {version}, not installed")
        elif got.split("+")[0] != version:
            out.append(f"{name}: constrained to {version}, installed {got}")
    for name, got in sorted(installed.items()):
        if name not in pins:
            out.append(f"{name}: installed {got}, not in {CONSTRAINTS.name} (resolved freely)")
    return out


def inspect(python: Path | str) -> dict:
    r = subprocess.run([str(python), "-I", "-c", INSPECT], capture_output=True, text=True, timeout=120, cwd="/")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_constraints_file_pins_placo_pin_and_torch():
    pins = read_constraints()
    assert pins["placo"] == "0.10.2" and pins["pin"] == "3.8.0"
    assert pins["torch"] == "2.13.0"  # the CPU build, 2.13.0+cpu, from the machine's find-links
    assert "prescient" not in pins


def test_mismatches_catch_a_newer_release_a_missing_pin_and_a_missing_package():
    pins = {"numpy": "2.3.5", "torch": "2.13.0", "scipy": "1.17.1"}
    assert mismatches(pins, {"numpy": "2.3.5", "torch": "2.13.0+cpu", "scipy": "1.17.1"}) == []
    found = mismatches(pins, {"numpy": "2.4.0", "torch": "2.13.0+cpu", "tqdm": "4.70.2"})
    assert found == ["numpy: constrained to 2.3.5, installed 2.4.0", "scipy: constrained to 1.17.1, not installed",
                     f"tqdm: installed 4.70.2, not in {CONSTRAINTS.name} (resolved freely)"]


def test_ci_runs_the_readme_test_command():
    assert f"\n{README_TEST_COMMAND}\n" in (ROOT / "README.md").read_text()
    lines = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if line and not line.startswith("#")]
    assert lines[-1] == README_TEST_COMMAND


def test_readme_command_runs_in_the_project_venv_at_the_constrained_versions():
    in_project_venv = Path(sys.prefix).resolve() == (ROOT / ".venv").resolve()
    if not in_project_venv:
        if os.environ.get("CI"):
            pytest.fail(f"CI must run the README's command ({README_TEST_COMMAND}); this is {sys.executable}")
        pytest.skip(f"not run through the README's command ({README_TEST_COMMAND}): {sys.prefix}")
    assert sys.prefix != sys.base_prefix
    found = inspect(sys.executable)
    assert found["prefix"] == sys.prefix and found["prefix"] != found["base_prefix"]
    assert mismatches(read_constraints(), found["installed"]) == []


def _copy_checkout(dst: Path) -> None:
    """What setup.sh needs to install the project: the build files, setup.sh with its constraints, the packages."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, dst / name)
    (dst / "deploy").mkdir()
    for name in ("setup.sh", "constraints.txt"):
        shutil.copy2(ROOT / "deploy" / name, dst / "deploy" / name)
    for package in ("shared", "operator_station", "robot_station", "netem", "lab"):
        shutil.copytree(ROOT / package, dst / package, ignore=ignore)


@pytest.mark.slow
@pytest.mark.skipif(not DEBIAN_PYTHON.exists(), reason="no /usr/bin/python3 (Debian's own Python) on this machine")
def test_setup_sh_builds_the_venv_with_debians_own_python(tmp_path):
    """About 1.5 min (2.1 GB venv, torch included) when the packages come from a local index or pip's cache."""
    work = tmp_path / "checkout"
    work.mkdir()
    _copy_checkout(work)
    env = dict(os.environ, PYTHON=str(DEBIAN_PYTHON))
    env.pop("VIRTUAL_ENV", None)
    try:
        t0 = time.monotonic()
        first = subprocess.run(["bash", "deploy/setup.sh"], cwd=work, env=env, capture_output=True, text=True,
                               timeout=1200)
        first_s = time.monotonic() - t0
        assert first.returncode == 0, first.stderr[-4000:]
        assert first.stdout == ""  # progress goes to stderr
        venv_python = work / ".venv" / "bin" / "python"
        found = inspect(venv_python)
        assert Path(found["prefix"]) == work / ".venv"
        assert found["prefix"] != found["base_prefix"] == "/usr"  # a venv over Debian's own interpreter
        assert mismatches(read_constraints(work / "deploy" / "constraints.txt"), found["installed"]) == []
        smoke = subprocess.run([str(venv_python), "-I", "-c", "import placo, mujoco, zenoh, msgpack, torch, shared"],
                               capture_output=True, text=True, timeout=300, cwd="/")
        assert smoke.returncode == 0, smoke.stderr
        helped = subprocess.run([str(work / ".venv" / "bin" / "teleop"), "--help"], capture_output=True, text=True,
                                timeout=120)
        assert helped.returncode == 0 and "usage: teleop" in helped.stdout, helped.stderr

        t0 = time.monotonic()
        second = subprocess.run(["bash", "deploy/setup.sh"], cwd=work, env=env, capture_output=True, text=True,
                                timeout=300)
        second_s = time.monotonic() - t0
        assert second.returncode == 0, second.stderr[-4000:]
        assert "nothing to install" in second.stderr
        assert second_s < 30, f"second run took {second_s:.1f} s (first {first_s:.1f} s)"
    finally:
        shutil.rmtree(work / ".venv", ignore_errors=True)  # 2 GB: do not leave it to pytest's tmp_path retention
