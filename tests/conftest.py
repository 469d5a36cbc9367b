"""Shared fixtures: free loopback endpoints and real station processes started and always stopped.

``spawn(name, module, args)`` starts ``python -m module args...`` (output to ``<tmp>/<name>.log``) and returns a
:class:`lab.process_group.ManagedProcess`; every process a test started is stopped at teardown (SIGINT, then
SIGTERM, then SIGKILL), whatever the test's outcome. ``wait_for_line(proc, text)`` waits until the process
has printed ``text`` and fails with the log's tail if it exits or times out first.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Iterator, Sequence

import pytest

# MuJoCo fixes its offscreen GL backend when first imported: choose it (robot_station/__init__.py, no heavy
# import) before any test module's importorskip("mujoco"), or the cameras' tests fail in a whole-suite run
import robot_station  # noqa: F401,E402
from shared.errors import PrescientError
from lab.process_group import ManagedProcess, ProcessGroup
from shared.transport import free_tcp_port


@pytest.fixture
def free_port() -> Callable[[], int]:
    """A function returning a TCP port free on 127.0.0.1 right now."""
    return free_tcp_port


@pytest.fixture
def loopback_endpoint() -> Callable[[], str]:
    """A function returning a fresh Zenoh endpoint ``tcp/127.0.0.1:<free port>``."""
    return lambda: f"tcp/127.0.0.1:{free_tcp_port()}"


@pytest.fixture
def process_logs(tmp_path: Path) -> Path:
    d = tmp_path / "logs"
    d.mkdir()
    return d


@pytest.fixture
def spawn(process_logs: Path) -> Iterator[Callable[..., ManagedProcess]]:
    """Start ``python -m module args`` processes that are stopped when the test ends."""
    group = ProcessGroup(process_logs)

    def start(name: str, module: str, args: Sequence[str], *, env: dict[str, str] | None = None) -> ManagedProcess:
        return group.start(name, module, list(args), env=env)

    try:
        yield start
    finally:
        group.stop_all(grace_s=5.0)


def wait_for_line(proc: ManagedProcess, text: str, timeout_s: float = 30.0) -> None:
    """Wait until ``proc`` has printed ``text``; fail with its log if it exits or ``timeout_s`` passes."""
    try:
        proc.wait_for_line(text, timeout_s)
    except PrescientError as e:
        pytest.fail(str(e))


@pytest.fixture
def wait_line() -> Callable[..., None]:
    """The :func:`wait_for_line` helper as a fixture."""
    return wait_for_line
