"""Secure by default at the command line: a station or emulator told to listen beyond loopback without --secure
exits with the fix in its message, and starts (with a warning) when --insecure is given.

The accepted stations listen on 0.0.0.0 (every interface) for about two seconds; this test talks to them only
through 127.0.0.1, so no traffic leaves the machine.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from shared.keys import Keys
from shared.transport import TransportConfig, free_tcp_port, open_session

ROOT = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONUNBUFFERED="1")


def _run(module: str, args: list[str], timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], cwd=ROOT, env=ENV, capture_output=True, text=True,
                          timeout=timeout_s)  # fmt: skip


def _assert_refused(r: subprocess.CompletedProcess, endpoint: str) -> None:
    assert r.returncode != 0, r.stdout + r.stderr
    msg = " ".join(r.stderr.split())
    assert endpoint in msg and "--secure DIR" in msg and "teleop certs" in msg and "--insecure" in msg, r.stderr


@pytest.mark.parametrize("endpoint", ["tcp/0.0.0.0:{port}", "tcp/[::]:{port}"])
def test_robot_station_refuses_a_plain_listen_beyond_loopback(endpoint):
    ep = endpoint.format(port=free_tcp_port())
    r = _run("robot_station", ["--listen", ep, "--duration-s", "1", "--no-cameras"])
    _assert_refused(r, ep)
    assert "running" not in r.stderr  # refused before the station started


def test_emulator_refuses_either_side_beyond_loopback():
    a, b = free_tcp_port(), free_tcp_port()
    op_wide = ["--operator-listen", f"tcp/0.0.0.0:{a}", "--robot-listen", f"tcp/127.0.0.1:{b}"]
    _assert_refused(_run("netem", [*op_wide, "--duration-s", "1", "--no-realtime"]), f"tcp/0.0.0.0:{a}")
    rb_wide = ["--operator-listen", f"tcp/127.0.0.1:{a}", "--robot-listen", f"tcp/[::]:{b}"]
    _assert_refused(_run("netem", [*rb_wide, "--duration-s", "1", "--no-realtime"]), f"tcp/[::]:{b}")
    # --insecure: it runs, and says loudly that it is insecure
    r = _run("netem", [*op_wide, "--duration-s", "1", "--no-realtime", "--insecure"])
    assert r.returncode == 0, r.stdout + r.stderr
    assert "netem: ready" in r.stdout and "INSECURE" in r.stderr and f"tcp/0.0.0.0:{a}" in r.stderr


def test_operator_station_refuses_a_plain_listen_beyond_loopback():
    ep = f"tcp/0.0.0.0:{free_tcp_port()}"
    _assert_refused(_run("operator_station", ["--listen", ep, "--duration-s", "1", "--live-view", "none"]), ep)


@pytest.mark.slow
def test_robot_station_starts_with_insecure_and_answers_on_loopback():
    pytest.importorskip("placo")
    pytest.importorskip("mujoco")
    port = free_tcp_port()
    keys = Keys("insecure_ci")
    proc = subprocess.Popen(
        [sys.executable, "-m", "robot_station", "--robot-id", keys.robot_id, "--listen", f"tcp/0.0.0.0:{port}",
         "--insecure", "--duration-s", "2", "--no-cameras"],
        cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    got = threading.Event()
    try:
        with open_session(TransportConfig(connect=(f"tcp/127.0.0.1:{port}",))) as s:
            sub = s.declare_subscriber(keys.telemetry, lambda _sample: got.set())
            t_end = time.monotonic() + 90.0
            while not got.is_set() and proc.poll() is None and time.monotonic() < t_end:
                time.sleep(0.05)
            out, _ = proc.communicate(timeout=60)
            sub.undeclare()
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=20)
    assert proc.returncode == 0, out
    assert got.is_set(), f"no telemetry through 127.0.0.1:{port}\n{out}"
    assert "INSECURE" in out and f"tcp/0.0.0.0:{port}" in out
