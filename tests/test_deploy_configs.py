"""Deployment files: the Zenoh configs load and keep scouting and shared memory off; a Python process in router
mode carries traffic between two clients; the scripts parse."""

from __future__ import annotations

import json
import subprocess
import threading
import time
from pathlib import Path

import pytest
import zenoh

from shared.transport import TransportConfig, free_tcp_port, open_session

DEPLOY = Path(__file__).resolve().parents[1] / "deploy"


@pytest.mark.parametrize("name, mode", [("peer", "peer"), ("router", "router"), ("client", "client")])
def test_zenoh_configs_load_with_scouting_and_shm_off(name: str, mode: str) -> None:
    conf = zenoh.Config.from_file(str(DEPLOY / "zenoh" / f"{name}.json5"))
    assert json.loads(conf.get_json("mode")) == mode
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("scouting/gossip/enabled")) is False
    assert json.loads(conf.get_json("transport/shared_memory/enabled")) is False


def test_a_python_router_carries_traffic_between_two_clients() -> None:
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    router = TransportConfig(mode="router", listen=(ep,), config_file=str(DEPLOY / "zenoh" / "router.json5"))
    client = TransportConfig(mode="client", connect=(ep,), config_file=str(DEPLOY / "zenoh" / "client.json5"))
    got: list[bytes] = []
    done = threading.Event()
    with open_session(router), open_session(client) as a, open_session(client) as b:
        b.declare_subscriber("prescient/test/x", lambda s: (got.append(s.payload.to_bytes()), done.set()))
        time.sleep(0.3)
        for _ in range(20):
            a.put("prescient/test/x", b"hello")
            if done.wait(0.1):
                break
    assert got and got[0] == b"hello"


def test_netns_script_parses_and_explains_itself() -> None:
    r = subprocess.run(["bash", "-n", str(DEPLOY / "netns.sh")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    r = subprocess.run(["bash", str(DEPLOY / "netns.sh")], capture_output=True, text=True)
    assert r.returncode == 2 and "three network namespaces" in r.stdout.lower()
