"""What the secure link costs: signing and verifying one command, and one-way delivery plain TCP vs mutual TLS.

    python -m lab.bench_secure --commands 2000 --messages 500

Prints medians and 99th percentiles. The delivery figure is one Zenoh hop on loopback: a router session (the
robot) and a client session (the operator) in this process, a signed command put at ``--rate-hz`` and stamped on
the monotonic clock at put and in the subscriber callback. Times are noisy on a shared machine: compare the two
transports from the same run.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, cast

import numpy as np
from tqdm import tqdm

from lab.machine_floor import FloorRun, add_floor_arguments, floor_config_from_args, floor_lines
from shared.certs import CertsConfig, build_deployment, write_deployment
from shared.channels import lower_bounds, upper_bounds
from shared.command_auth import CommandSigner, CommandVerifier, Keyring, SigningKey
from shared.keys import Keys
from shared.messages import Command, new_run_id
from shared.secure_transport import SecureDeployment, open_secure_session, secure_transport
from shared.transport import TransportConfig, free_tcp_port, open_session

__all__ = ["bench_signatures", "bench_delivery", "main"]


def _summary(x_us: list[float]) -> dict[str, float]:
    a = np.asarray(x_us, dtype=np.float64)
    return {"n": int(a.size), "p50_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99))}


def bench_signatures(n_commands: int) -> dict[str, dict[str, float]]:
    """Time to sign and to verify (signature + replay window) one command [us]."""
    key = SigningKey.generate()
    signer = CommandSigner(key, robot_id="bench")
    verifier = CommandVerifier(Keyring({"op": key.public_key}), robot_id="bench")
    values = 0.5 * (lower_bounds() + upper_bounds())
    run_id = new_run_id()
    sign_us, verify_us = [], []
    for seq in tqdm(range(n_commands), desc="sign+verify", unit="cmd", leave=False):
        cmd = Command(seq=seq, t_operator_ns=seq, values=values, run_id=run_id)
        t0 = time.perf_counter_ns()
        signed = signer.sign(cmd)
        t1 = time.perf_counter_ns()
        verdict = verifier.check(signed)
        t2 = time.perf_counter_ns()
        assert verdict is None
        sign_us.append((t1 - t0) * 1e-3)
        verify_us.append((t2 - t1) * 1e-3)
    return {"sign": _summary(sign_us), "verify": _summary(verify_us)}


def bench_delivery(n_messages: int, rate_hz: float, deployment_dir: Path | None) -> dict[str, float]:
    """One-way delivery of signed commands over one hop [us]; TLS when ``deployment_dir`` is given."""
    keys = Keys("bench")
    if deployment_dir is None:
        ep = f"tcp/127.0.0.1:{free_tcp_port()}"
        open_router = lambda: open_session(TransportConfig(mode="router", listen=(ep,)))  # noqa: E731
        open_client = lambda: open_session(TransportConfig(mode="client", connect=(ep,)))  # noqa: E731
    else:
        ep = f"tls/127.0.0.1:{free_tcp_port()}"
        rd, od = SecureDeployment.load(deployment_dir / "robot"), SecureDeployment.load(deployment_dir / "operator")
        open_router = lambda: open_secure_session(rd, secure_transport(rd, TransportConfig(listen=(ep,)), side="robot"))  # noqa: E731
        open_client = lambda: open_secure_session(od, secure_transport(od, TransportConfig(connect=(ep,)), side="operator"))  # noqa: E731
    signer = CommandSigner(SigningKey.generate(), robot_id="bench")
    values = 0.5 * (lower_bounds() + upper_bounds())
    run_id = new_run_id()
    t_put: dict[int, int] = {}
    delays_us: list[float] = []
    done = threading.Event()
    lock = threading.Lock()

    def on_sample(sample) -> None:
        t = time.monotonic_ns()
        seq = Command.decode(sample.payload.to_bytes()).seq
        with lock:
            if seq in t_put:
                delays_us.append((t - t_put[seq]) * 1e-3)
                if len(delays_us) >= n_messages:
                    done.set()

    with open_router() as router, open_client() as client:
        router.declare_subscriber(keys.command, on_sample)
        pub = client.declare_publisher(keys.command)
        deadline = time.monotonic() + 5.0
        # zenoh's type stub says bool; at run time it is a MatchingStatus with .matching
        while not cast(Any, pub.matching_status).matching and time.monotonic() < deadline:
            time.sleep(0.01)
        period_s = 1.0 / rate_hz
        for seq in tqdm(range(n_messages), desc="delivery " + ep.split("/")[0], unit="msg", leave=False):
            payload = signer.sign(Command(seq=seq, t_operator_ns=seq, values=values, run_id=run_id)).encode()
            with lock:
                t_put[seq] = time.monotonic_ns()
            pub.put(payload)
            time.sleep(period_s)
        done.wait(5.0)
    out = _summary(delays_us)
    out["lost"] = n_messages - len(delays_us)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lab.bench_secure", description=__doc__.split("\n\n")[0]
                                + " Times in microseconds; rate in Hz.")  # fmt: skip
    p.add_argument("--commands", type=int, default=2000, help="commands signed and verified (default 2000)")
    p.add_argument("--messages", type=int, default=500, help="commands delivered per transport (default 500)")
    p.add_argument("--rate-hz", type=float, default=100.0, help="delivery rate [Hz] (default 100)")
    p.add_argument("--json", metavar="PATH", help="also write the figures here")
    add_floor_arguments(p)
    a = p.parse_args(argv)
    floor_cfg = floor_config_from_args(a)
    with FloorRun(floor_cfg) as floor:
        out: dict[str, object] = {"signatures": bench_signatures(a.commands)}
        with tempfile.TemporaryDirectory() as tmp:
            write_deployment(build_deployment(CertsConfig(robot_id="bench"), now=dt.datetime.now(dt.timezone.utc)), tmp)
            out["delivery_tcp"] = bench_delivery(a.messages, a.rate_hz, None)
            out["delivery_tls_mtls_acl"] = bench_delivery(a.messages, a.rate_hz, Path(tmp))
    out.update(machine_floor=floor.figures, load_processes=floor_cfg.load_processes)
    print("\n".join(floor_lines(floor.figures)))
    s = out["signatures"]
    print(f"sign   p50 {s['sign']['p50_us']:.1f} us  p99 {s['sign']['p99_us']:.1f} us  (n={s['sign']['n']})")  # type: ignore[index]
    print(f"verify p50 {s['verify']['p50_us']:.1f} us  p99 {s['verify']['p99_us']:.1f} us")  # type: ignore[index]
    for k in ("delivery_tcp", "delivery_tls_mtls_acl"):
        d = out[k]
        print(f"{k:<22} p50 {d['p50_us']:.0f} us  p99 {d['p99_us']:.0f} us  lost {d['lost']} of {a.messages}")  # type: ignore[index]
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
