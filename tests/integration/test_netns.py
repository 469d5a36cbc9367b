"""Three network namespaces (operator, emulator, robot) built by deploy/netns.sh: messages cross them both
ways through the emulator process, and there is no other path between operator and robot.

The emulator listens on the namespaces' addresses, beyond loopback, so every hop runs in secure mode (as on
real hosts): certificates from ``teleop certs`` with the emulator's two addresses as ``--host``, mutual TLS and
the emulator's access control on both sides.

Needs root and ``ip netns``; skipped otherwise (CI runs as root). Uses only 10.199.0.0/16 on interfaces it
creates, and deletes the namespaces afterwards.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lab.machine_floor import FloorConfig, delay_bound_ms, measure_floor

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "deploy" / "netns.sh"


def _netns_available() -> str | None:
    if os.geteuid() != 0:
        return "needs root to create network namespaces"
    if shutil.which("ip") is None:
        return "the ip command (iproute2) is not installed"
    probe = f"ptprobe{os.getpid() % 10000}"
    r = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if r.returncode != 0:
        return f"ip netns add failed: {r.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


_REASON = _netns_available()


@pytest.mark.netns
@pytest.mark.slow
@pytest.mark.skipif(_REASON is not None, reason=f"network namespaces unavailable: {_REASON}")
def test_messages_cross_three_namespaces_only_through_the_emulator(tmp_path: Path) -> None:
    prefix = f"pt{os.getpid() % 10000}"
    n = 100 + 2 * (os.getpid() % 70)  # 10.199.n.0/24 and 10.199.(n+1).0/24
    em_op, em_rb, rb_addr = f"10.199.{n}.2", f"10.199.{n + 1}.2", f"10.199.{n + 1}.1"
    procs: list[subprocess.Popen] = []
    logs = []

    def start(ns: str, name: str, args: list[str]) -> subprocess.Popen:
        log = open(tmp_path / f"{name}.log", "wb")
        logs.append(log)
        p = subprocess.Popen(["ip", "netns", "exec", f"{prefix}-{ns}", sys.executable, *args], cwd=ROOT,
                             stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ, PYTHONUNBUFFERED="1"))
        procs.append(p)
        return p

    # this machine's floor, before anything else runs: the delay bounds below grow with it
    floor = measure_floor(FloorConfig(duration_s=1.0))
    up = subprocess.run(["bash", str(SCRIPT), "up", prefix, str(n)], capture_output=True, text=True)
    assert up.returncode == 0, up.stderr
    try:
        # no path from the operator's namespace to the robot's address except through the emulator process
        direct = subprocess.run(
            ["ip", "netns", "exec", f"{prefix}-op", sys.executable, "-c",
             f"import socket; s = socket.socket(); s.settimeout(1); s.connect(('{rb_addr}', 7448))"],
            capture_output=True, text=True,
        )
        assert direct.returncode != 0 and ("unreachable" in direct.stderr or "timed out" in direct.stderr), direct.stderr

        # the emulator listens beyond loopback: secure mode, certificates naming the addresses it is reached at
        certs = subprocess.run([sys.executable, "-m", "shared.certs", "--out", str(tmp_path / "secure"),
                                "--host", em_op, "--host", em_rb], cwd=ROOT, capture_output=True, text=True)  # fmt: skip
        assert certs.returncode == 0, certs.stderr
        sec = tmp_path / "secure"
        start("em", "netem", ["-m", "netem", "--secure", str(sec / "emulator"), "--operator-listen", f"tls/{em_op}:7447",
                              "--robot-listen", f"tls/{em_rb}:7448", "--profile", "fig7_rtt_500ms", "--annotate",
                              "--duration-s", "20"])  # fmt: skip
        deadline = time.monotonic() + 20
        while b"netem: ready" not in (tmp_path / "netem.log").read_bytes():
            assert time.monotonic() < deadline and procs[0].poll() is None, (tmp_path / "netem.log").read_text()
            time.sleep(0.05)
        common = ["--duration-s", "3", "--drain-s", "1.5", "--warmup-s", "1.5"]
        op = start("op", "operator", ["-m", "lab.bench_peer", "--role", "operator", "--secure", str(sec / "operator"),
                                      "--connect", f"tls/{em_op}:7447", "--rate-hz", "100",
                                      "--out", str(tmp_path / "op.json"), *common])  # fmt: skip
        rb = start("rb", "robot", ["-m", "lab.bench_peer", "--role", "robot", "--secure", str(sec / "robot"),
                                   "--connect", f"tls/{em_rb}:7448", "--rate-hz", "30",
                                   "--out", str(tmp_path / "rb.json"), *common])  # fmt: skip
        assert op.wait(timeout=30) == 0, (tmp_path / "operator.log").read_text()
        assert rb.wait(timeout=30) == 0, (tmp_path / "robot.log").read_text()
        op_out = json.loads((tmp_path / "op.json").read_text())
        rb_out = json.loads((tmp_path / "rb.json").read_text())
        # commands reached the robot namespace, frames the operator namespace, with the profile's delays
        assert len(rb_out["arrivals"]) >= 0.95 * op_out["sent"] > 0
        assert len(op_out["arrivals"]) >= 0.95 * rb_out["sent"] > 0
        fwd_ms = [(a[2] - a[1]) * 1e-6 for a in rb_out["arrivals"]]
        back_ms = [(a[2] - a[1]) * 1e-6 for a in op_out["arrivals"]]
        assert 230 < sum(fwd_ms) / len(fwd_ms) < 270  # Normal(250 ms, 33 ms)
        back_ms.sort()
        # 250 ms constant: never early; the median 5 ms above on a quiet machine (two TLS hops), more by each
        # wake-up's lateness beyond a quiet floor's on a slower one
        back_bound = delay_bound_ms(250.0, 5.0, floor)
        assert 249 < back_ms[0] and back_ms[len(back_ms) // 2] < back_bound, (back_bound, floor, back_ms)
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        for log in logs:
            log.close()
        subprocess.run(["bash", str(SCRIPT), "down", prefix], capture_output=True)
    r = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
    assert prefix not in r.stdout
