"""Shared fixtures: free loopback endpoints and real station processes started and always stopped.

``spawn(name, module, args)`` starts ``python -m module args...`` (output to ``<tmp>/<name>.log``) and returns a
:class:`lab.process_group.ManagedProcess`; every process a test started is stopped at teardown (SIGINT, then
SIGTERM, then SIGKILL), whatever the test's outcome. ``wait_for_line(proc, text)`` waits until the process
has printed ``text`` and fails with the log's tail if it exits or times out first.
``foxglove_first_message(url, topic)`` connects to a Foxglove live server as the app does and returns the first
message on ``topic``.
"""

from __future__ import annotations

import json
import struct
import time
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


def foxglove_first_message_of(url: str, topic: str, timeout_s: float = 10.0) -> tuple[dict, int, bytes]:
    """Connect as the Foxglove app does (subprotocol ``foxglove.sdk.v1``), wait for ``topic`` to be advertised,
    subscribe and return (its channel, log time [ns], payload) of the first message."""
    from websockets.sync.client import connect

    deadline = time.monotonic() + timeout_s
    with connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=timeout_s) as ws:
        channel = None
        while channel is None:
            m = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
            if isinstance(m, str) and json.loads(m).get("op") == "advertise":
                channel = next((c for c in json.loads(m)["channels"] if c["topic"] == topic), None)
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": channel["id"]}]}))
        while True:
            m = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
            if isinstance(m, bytes) and m[0] == 0x01:  # message data: opcode, subscription id, log time, payload
                sub, log_time_ns = struct.unpack_from("<IQ", m, 1)
                assert sub == 7
                return channel, log_time_ns, m[13:]


@pytest.fixture
def foxglove_first_message() -> Callable[..., tuple[dict, int, bytes]]:
    """The :func:`foxglove_first_message_of` helper as a fixture."""
    return foxglove_first_message_of
