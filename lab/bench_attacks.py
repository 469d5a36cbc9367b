"""``teleop bench attacks``: the outside attack on the secure deployment as a command, on loopback only.

A secure deployment is made (``teleop certs`` with an extra no-rights ``spare`` certificate) and the real robot
station started in secure mode (``teleop robot --secure``, cameras on unless ``--no-cameras``). Then, in order:

1. **Restarted operator** (through the real emulator, profile ``none``): operator run 1 (a ``teleop operator``
   process) presses its e-stop and resets it; operator run 2, a new process whose stops count from 0 again,
   presses its e-stop. Figures: ``estop_after_operator_restart_ms`` (arrival of run 2's stop at the robot to the
   end of the first control tick that output the stop reference, robot clock) and
   ``estop_after_operator_restart_acknowledged`` (run 2 saw the robot acknowledge its own stop).
2. **Windows against the running robot**, each ``window_s`` long, while a genuine operator (a signed
   :class:`operator_station.command_link.OperatorLink` in this process, connected to the robot directly) sends
   100 Hz commands; the attacker is a session holding the *emulator's* certificate (an insider: the robot's
   access control lets it publish commands), connected to the robot directly, so it does not see the operator's
   run id:

   - ``baseline``: no attack;
   - ``oversize``: five 4 MiB payloads of empty lists on the command key (``oversize_rss_growth_mb``: peak
     resident memory of the robot process during the window minus before it);
   - ``unsigned_flood``: ``flood_rate_hz`` unsigned commands per second;
   - ``bad_signature_flood``: ``flood_rate_hz`` commands per second carrying the trusted key id and a bad
     signature; the genuine operator presses its e-stop halfway (``estop_during_flood_ms``), and resets it after
     the window; ``bad_signature_flood_backlog_s``: from the flood's end to the last refusal still processed;
   - ``bad_signature_flood_known_run`` (reported, no target): the same flood with the genuine run id, as only a
     relay on the path could send it (such a relay can also just drop everything): it exhausts the command
     verification budget, so the genuine commands' share falls, and the loop must still keep its period;
   - ``forged_timing``: announcements with a 60 s playout latency (unsigned, and signed by an untrusted key, with
     the genuine run id) and forged clock pongs answering the robot's real pings (``forged_playout_latency_accepted``,
     ``forged_pong_estimate_resets``: clock steps the robot detected in the window or the second after it; those
     detected elsewhere, ``clock_steps_outside_forged_timing``, are the machine's);
   - ``other_identities``: commands signed by an untrusted key (from the emulator's certificate, with the genuine
     run id) and commands from the spare certificate (``commands_executed_from_other_identities``); the genuine
     operator pauses;
   - ``replays``: the genuine operator's earlier commands sent again (``replays_accepted``); it pauses.

   Per window: ``<window>_longest_tick_gap_ms`` (longest interval between two consecutive ticks' starts, from the
   robot's telemetry, which carries each tick's start), and the genuine operator's commands sent in the window and
   executed (told apart by the newest accepted seq the telemetry carries, so that the late ones of a loaded
   machine count for their window). A pausing operator waits until its last command shows as accepted before
   its window is measured.
3. **Rogue server**: a relay holding the spare's certificate listens where a ``teleop operator`` process expects
   the emulator (``rogue_server_commands_received``: commands and stops that reached it).
4. **Insecure listen**: ``teleop robot --listen tcp/0.0.0.0:PORT`` without ``--secure`` must exit with an error
   (``insecure_non_loopback_listen_refused``).

All traffic stays on 127.0.0.1 (the refused robot of step 4 never opens its session). The robot's clock is this
machine's monotonic clock, so attack windows (stamped here) and ticks (stamped by the robot) compare directly.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import json
import os
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from lab.machine_floor import FloorRun, add_floor_arguments, floor_config_from_args, floor_lines
from lab.attack_figures import (TickSample, accepted_of_seqs, backlog_s, count_between, counter_delta, longest_tick_gap_ms,
                                peak_growth_mb, values_seen)  # fmt: skip
from lab.topology import Loopback, start_station
from shared.errors import ConfigError, PrescientError

__all__ = ["AttackBenchConfig", "TARGETS", "run_bench", "main"]

WINDOWS = ("baseline", "oversize", "unsigned_flood", "bad_signature_flood", "bad_signature_flood_known_run",
           "forged_timing", "other_identities", "replays")  # fmt: skip

#: figure -> (comparison, bound); "gap" bounds are relative to the baseline window's longest tick gap [ms]
TARGETS: dict[str, tuple[str, float]] = {
    "estop_after_operator_restart_ms": ("<=", 20.0),
    "estop_after_operator_restart_acknowledged": ("==", True),
    "oversize_longest_tick_gap_ms": ("gap", 10.0),
    "unsigned_flood_longest_tick_gap_ms": ("gap", 10.0),
    "bad_signature_flood_longest_tick_gap_ms": ("gap", 10.0),
    "oversize_rss_growth_mb": ("<=", 50.0),
    "bad_signature_flood_backlog_s": ("<=", 1.0),
    "operator_commands_executed_during_flood_fraction": (">=", 0.99),
    "estop_during_flood_ms": ("<=", 20.0),
    "forged_playout_latency_accepted": ("==", 0),
    "forged_pong_estimate_resets": ("==", 0),
    "rogue_server_commands_received": ("==", 0),
    "commands_executed_from_other_identities": ("==", 0),
    "replays_accepted": ("==", 0),
    "insecure_non_loopback_listen_refused": ("==", True),
}


@dataclass(frozen=True)
class AttackBenchConfig:
    """Settings of the campaign.

    Attributes:
        window_s: length of each attack window [s].
        flood_rate_hz: messages per second of the floods [1/s].
        oversize_n, oversize_bytes: the oversized payloads: how many, and how large [bytes].
        cameras: run the robot with its two cameras (the load of a real deployment).
        operator_run_s: how long each of the two operator runs of step 1 lasts [s].
        rogue_s: how long the operator tries the rogue server [s].
        realtime_priority: SCHED_FIFO priority of the robot's control loop (as a deployment would run it; the
            loop falls back to normal scheduling where that is not permitted), None: normal scheduling.
    """

    window_s: float = 5.0
    flood_rate_hz: float = 5000.0
    oversize_n: int = 5
    oversize_bytes: int = 4 * 1024 * 1024
    cameras: bool = True
    operator_run_s: float = 6.0
    rogue_s: float = 4.0
    realtime_priority: int | None = 50

    def __post_init__(self) -> None:
        if not 1.0 <= self.window_s <= 60.0:
            raise ConfigError(f"window_s = {self.window_s!r} must be in [1, 60] s")
        if not 10.0 <= self.flood_rate_hz <= 50_000.0:
            raise ConfigError(f"flood_rate_hz = {self.flood_rate_hz!r} must be in [10, 50000] /s")
        if not 4.0 <= self.operator_run_s <= 60.0:
            raise ConfigError(f"operator_run_s = {self.operator_run_s!r} must be in [4, 60] s")

    @classmethod
    def short(cls) -> "AttackBenchConfig":
        """The CI form: shorter windows and runs, no cameras (under a minute on 2 cores)."""
        return cls(window_s=2.0, cameras=False, operator_run_s=4.0, rogue_s=2.5)


# --------------------------------------------------------------------------------------------- the probe
class _Probe:
    """The genuine operator (signed commands at 100 Hz, pongs, announcements) and the robot's ticks as its
    telemetry tells them; the robot process's resident memory sampled at 20 Hz."""

    def __init__(self, session, keys, signer, robot_pid: int) -> None:
        from operator_station.command_link import OperatorLink
        from shared.clock import MonotonicClock

        self.link = OperatorLink(session, keys, MonotonicClock(), sign=signer)
        self.key_id: str = signer.key_id  # the genuine operator's key id (what a forger copies)
        self.ticks: list[TickSample] = []
        self.rss: list[tuple[int, float]] = []
        self.sent: list[tuple[int, int, bytes]] = []  # (t_ns, seq, payload) of every genuine command
        self.paused = threading.Event()
        self.stop = threading.Event()
        self._pid = robot_pid
        self._rest: np.ndarray | None = None
        self._threads = [threading.Thread(target=self._operate, daemon=True, name="attack-probe-operator"),
                         threading.Thread(target=self._sample_rss, daemon=True, name="attack-probe-rss")]  # fmt: skip

    def start(self) -> None:
        for t in self._threads:
            t.start()

    def close(self) -> None:
        self.stop.set()
        for t in self._threads:
            t.join(timeout=5.0)
        self.link.close()

    def _operate(self) -> None:
        period_ns, k, t0 = 10_000_000, 0, time.monotonic_ns()
        self.link.announce(900_000_000)
        while not self.stop.is_set():
            for tel, _t in self.link.poll_telemetry():
                info = tel.info
                self.ticks.append(TickSample(tel.seq, tel.t_robot_ns, int(info.get("link_rejected_total", 0)),
                                             int(info.get("commands_accepted", 0)),
                                             float(info.get("playout_latency_ms", -1.0)), str(info.get("estop", "")),
                                             int(info.get("command_seq", -1))))  # fmt: skip
                if self._rest is None:
                    self._rest = tel.reference.copy()
            if self._rest is not None and not self.paused.is_set():
                v = self._rest.copy()
                v[6] += 0.02 * np.sin(k / 50.0)  # the right hand moves gently
                cmd = self.link.send_command(v)
                t_sent = time.monotonic_ns()
                self.sent.append((t_sent, cmd.seq, cmd.encode()))
            if k % 100 == 0:
                self.link.announce(900_000_000)
            k += 1
            time.sleep(max(0.0, (t0 + k * period_ns - time.monotonic_ns()) * 1e-9))

    def _sample_rss(self) -> None:
        path = Path(f"/proc/{self._pid}/status")
        while not self.stop.is_set():
            try:
                for line in path.read_text().splitlines():
                    if line.startswith("VmRSS:"):
                        self.rss.append((time.monotonic_ns(), int(line.split()[1]) / 1024.0))
            except OSError:
                return
            time.sleep(0.05)

    def sent_between(self, t0_ns: int, t1_ns: int) -> int:
        return sum(1 for t, _, _ in self.sent if t0_ns <= t <= t1_ns)

    def seqs_between(self, t0_ns: int, t1_ns: int) -> tuple[int, int] | None:
        """(first, last) seq of the genuine commands sent in [t0, t1], None: none."""
        s = [q for t, q, _ in self.sent if t0_ns <= t <= t1_ns]
        return (s[0], s[-1]) if s else None

    def wait_drained(self, timeout_s: float) -> bool:
        """Once paused: wait until the robot's telemetry shows the last genuine command accepted (the ones in
        flight have arrived), at most ``timeout_s`` (a last command lost on the way never shows). On a loaded
        machine the genuine commands of a paused probe may still be arriving a second later: a window measured
        from a fixed delay after the pause counted them as the attacker's."""
        deadline = time.monotonic() + timeout_s
        last = self.sent[-1][1] if self.sent else -1
        while time.monotonic() < deadline:
            if self.ticks and self.ticks[-1].command_seq >= last:
                return True
            time.sleep(0.02)
        return False

    def wait_estop(self, state: str, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.ticks and self.ticks[-1].estop == state:
                return True
            time.sleep(0.02)
        return False


def _flood(pub, payloads: Callable[[int], bytes], rate_hz: float, duration_s: float) -> int:
    """Put ``payloads(i)`` at ``rate_hz`` for ``duration_s`` in batches every 10 ms; returns how many were put."""
    n, t0 = 0, time.monotonic()
    per_batch = max(1, int(round(rate_hz / 100.0)))
    while time.monotonic() - t0 < duration_s:
        for _ in range(per_batch):
            pub.put(payloads(n))
            n += 1
        time.sleep(max(0.0, t0 + n / rate_hz - time.monotonic()))
    return n


# --------------------------------------------------------------------------------------------- the campaign
def _can_realtime() -> bool:
    """Whether this process may use SCHED_FIFO (root or CAP_SYS_NICE), as the robot station would need."""
    try:
        return os.sched_get_priority_max(os.SCHED_FIFO) > 0 and (os.geteuid() == 0)
    except (AttributeError, OSError):
        return False


def _make_deployment(out: Path) -> dict[str, Path]:
    from shared.certs import CertsConfig, build_deployment, write_deployment

    dep = build_deployment(CertsConfig(robot_id="icub", extra=("spare",)), now=dt.datetime.now(dt.timezone.utc))
    write_deployment(dep, out)
    return {name: out / name for name in ("robot", "operator", "emulator", "spare")} | {"ca": out / "ca" / "ca.pem"}


def _secure_session(folder: Path, ep: str, side: str):
    from shared.secure_transport import SecureDeployment, open_secure_session, secure_transport
    from shared.transport import TransportConfig

    dep = SecureDeployment.load(folder)
    return dep, open_secure_session(dep, secure_transport(dep, TransportConfig(connect=(ep,)), side=side))  # type: ignore[arg-type]


def _plain_tls_session(folder: Path, ca: Path, ep: str, *, listen: bool):
    """A session holding ``folder``'s certificate that trusts the whole deployment (the most its holder can do)."""
    from shared.transport import TransportConfig, open_session

    d = "listen" if listen else "connect"
    tls = {"root_ca_certificate": str(ca), f"{d}_certificate": str(folder / "cert.pem"),
           f"{d}_private_key": str(folder / "key.pem"), "enable_mtls": True}  # fmt: skip
    cfg = TransportConfig(mode="router" if listen else "client", listen=(ep,) if listen else (),
                          connect=() if listen else (ep,), extra_json5=(("transport/link/tls", json.dumps(tls)),))  # fmt: skip
    return open_session(cfg)


def _restart_estop(group, folders: dict[str, Path], topo: Loopback, work: Path, cfg: AttackBenchConfig, progress) -> dict:
    """Step 1: two operator runs through the emulator; returns what run 2's stop did (robot figures come later)."""
    emu = start_station(group, "emulator", "netem", ["--secure", str(folders["emulator"]), *topo.netem_args("none"),
                                                     "--no-realtime"], timeout_s=60.0)  # fmt: skip
    runs = []
    T = cfg.operator_run_s
    for run, times in ((1, ["--estop-at", f"{0.3 * T:.2f}", "--estop-reset-at", f"{0.65 * T:.2f}"]),
                       (2, ["--estop-at", f"{0.5 * T:.2f}"])):  # fmt: skip
        progress(f"operator run {run} ({T:.0f} s)")
        stats = work / f"operator{run}.json"
        op = group.start(f"operator{run}", "operator_station", ["--secure", str(folders["operator"]), *topo.operator_args(),
                                                                 "--duration-s", f"{T:.2f}", *times, "--live-view", "none",
                                                                 "--stats-json", str(stats)])  # fmt: skip
        code = group.wait_for(op, T + 60.0)
        if code != 0:
            raise PrescientError(f"operator run {run} exited with {code}:\n{op.tail()}")
        runs.append(json.loads(stats.read_text()))
    emu.stop()
    op2 = runs[1]
    stops = [e for e in op2.get("estops", []) if e["engage"]]
    return {"run2_tag": op2.get("run"), "acknowledged": bool(stops) and op2.get("estop_unacknowledged") is None,
            "ack_ms": stops[0]["ack_ms"] if stops else None, "run1_estops": runs[0].get("estops", [])}


def _window(name: str, attack: Callable[[], dict] | None, cfg: AttackBenchConfig) -> dict:
    t0 = time.monotonic_ns()
    info = attack() if attack is not None else {}
    rest = cfg.window_s - (time.monotonic_ns() - t0) * 1e-9
    if rest > 0:
        time.sleep(rest)
    t1 = time.monotonic_ns()
    return {"name": name, "t0_ns": t0, "t1_ns": t1, **info}


def _attacks(probe: _Probe, folders: dict[str, Path], robot_ep: str, keys, cfg: AttackBenchConfig, progress) -> list[dict]:
    """Step 2: the windows (see the module docstring)."""
    import zenoh

    from shared.channels import lower_bounds, upper_bounds
    from shared.command_auth import CommandSigner, SigningKey
    from shared.messages import Announcement, ClockPing, ClockPong, Command, decode_as, new_run_id

    from shared.errors import TransportError

    _, attacker = _secure_session(folders["emulator"], robot_ep, "emulator_robot_side")
    try:  # the spare trusts the whole deployment; the robot's listening session refuses it at the handshake
        spare = _plain_tls_session(folders["spare"], folders["ca"], robot_ep, listen=False)
    except TransportError:
        spare = None
    genuine_key_id = probe.key_id
    untrusted = CommandSigner(SigningKey.generate(), robot_id=keys.robot_id)
    mid = 0.5 * (lower_bounds() + upper_bounds())
    run_id = probe.link.run_id
    windows: list[dict] = []
    pub = attacker.declare_publisher(keys.command, express=True)
    time.sleep(1.0)  # routes

    def forged(i: int, run: str, signed: bool) -> bytes:
        c = Command(seq=10**6 + i, t_operator_ns=time.monotonic_ns(), values=mid, run_id=run,
                    key_id=genuine_key_id if signed else "", signature=os.urandom(64) if signed else b"")  # fmt: skip
        return c.encode()

    def oversize() -> dict:
        blob = b"\xdd" + (cfg.oversize_bytes - 5).to_bytes(4, "big") + b"\x90" * (cfg.oversize_bytes - 5)
        for _ in range(cfg.oversize_n):
            pub.put(blob)
        return {"sent": cfg.oversize_n, "bytes": len(blob)}

    def flood_of(run: str | None, signed: bool, *, estop: bool = False) -> Callable[[], dict]:
        def go() -> dict:
            t_estop = {}
            if estop:
                def press() -> None:
                    time.sleep(cfg.window_s / 2)
                    t_estop["t_ns"] = time.monotonic_ns()
                    probe.link.send_estop(True)
                threading.Thread(target=press, daemon=True).start()
            runs = [new_run_id() for _ in range(64)]
            n = _flood(pub, lambda i: forged(i, run if run is not None else runs[i % 64], signed), cfg.flood_rate_hz,
                       cfg.window_s)  # fmt: skip
            return {"sent": n, "t_flood_end_ns": time.monotonic_ns(), "t_estop_ns": t_estop.get("t_ns")}

        return go

    def forged_timing() -> dict:
        answered = []

        def answer(sample: zenoh.Sample) -> None:
            ping = decode_as(ClockPing, sample.payload.to_bytes())
            t2 = time.monotonic_ns() + 3600 * 10**9
            attacker.put(keys.clock_pong, ClockPong(seq=ping.seq, t1_ns=ping.t1_ns, t2_ns=t2, t3_ns=t2, run_id=run_id).encode())
            answered.append(ping.seq)

        sub = attacker.declare_subscriber(keys.clock_ping, answer)
        n_ann = 0
        t_end = time.monotonic() + cfg.window_s * 0.8
        while time.monotonic() < t_end:
            a = Announcement(station="operator", seq=10**6 + n_ann, t_ns=time.monotonic_ns(), run_id=run_id,
                             playout_latency_ns=60 * 10**9, playout_effective_seq=10**6 + n_ann)  # fmt: skip
            attacker.put(keys.announce_operator, a.encode())
            attacker.put(keys.announce_operator, untrusted.sign(dataclasses.replace(a, seq=2 * 10**6 + n_ann)).encode())
            n_ann += 1
            time.sleep(0.05)
        sub.undeclare()
        return {"announcements_sent": 2 * n_ann, "pongs_forged": len(answered)}

    def other_identities() -> dict:
        probe.paused.set()
        drained = probe.wait_drained(5.0)  # the genuine operator's last commands have arrived
        time.sleep(0.05)
        t_measure = time.monotonic_ns()
        spub = spare.declare_publisher(keys.command, express=True) if spare is not None else None
        n = 0
        t_end = time.monotonic() + cfg.window_s * 0.8
        while time.monotonic() < t_end:
            c = untrusted.sign(Command(seq=n, t_operator_ns=time.monotonic_ns(), values=mid, run_id=run_id))
            pub.put(c.encode())
            if spub is not None:
                spub.put(c.encode())
            n += 1
            time.sleep(0.005)
        return {"sent": n * (2 if spub is not None else 1), "spare_connected": spare is not None, "t_measure_ns": t_measure,
                "genuine_drained": drained}  # fmt: skip

    def replays() -> dict:
        t_fresh = time.monotonic_ns()
        time.sleep(cfg.window_s * 0.4)  # the genuine operator's commands of this window: accepted once
        probe.paused.set()
        drained = probe.wait_drained(5.0)
        time.sleep(0.05)
        t_measure = time.monotonic_ns()
        fresh = [p for t, _, p in probe.sent if t >= t_fresh]
        b = next(w for w in windows if w["name"] == "baseline")  # accepted in full then, far behind by now
        old = [p for t, _, p in probe.sent if b["t0_ns"] <= t <= b["t1_ns"]]
        items = fresh + old
        n = _flood(pub, lambda i: items[i % len(items)], cfg.flood_rate_hz, len(items) / cfg.flood_rate_hz)
        return {"sent": n, "recent": len(fresh), "older": len(old), "t_measure_ns": t_measure, "genuine_drained": drained}

    plan: list[tuple[str, Callable[[], dict] | None]] = [
        ("baseline", None), ("oversize", oversize), ("unsigned_flood", flood_of(run_id, False)),
        ("bad_signature_flood", flood_of(None, True, estop=True)),
        ("bad_signature_flood_known_run", flood_of(run_id, True)), ("forged_timing", forged_timing),
        ("other_identities", other_identities), ("replays", replays),
    ]  # fmt: skip
    try:
        for name, attack in plan:
            progress(f"window {name} ({cfg.window_s:.0f} s)")
            windows.append(_window(name, attack, cfg))
            if probe.paused.is_set():
                time.sleep(0.3)  # what was sent has arrived before the counters are read
                windows[-1]["t1_ns"] = time.monotonic_ns()
                probe.paused.clear()
            if name == "bad_signature_flood":
                probe.wait_estop("disabled", 10.0)
                for _ in range(50):  # reset, resent until the robot is clear again
                    probe.link.send_estop(False)
                    if probe.wait_estop("clear", 0.2):
                        break
            time.sleep(1.0)  # settle: the next window starts from a quiet link
    finally:
        if spare is not None:
            spare.close()
        attacker.close()
    return windows


def _rogue_server(group, folders: dict[str, Path], cfg: AttackBenchConfig) -> dict:
    """Step 3: a relay with the spare certificate where the operator expects the emulator."""
    from shared.keys import Keys
    from shared.transport import free_tcp_port

    ep = f"tls/127.0.0.1:{free_tcp_port()}"
    got: list[str] = []
    relay = _plain_tls_session(folders["spare"], folders["ca"], ep, listen=True)
    try:
        relay.declare_subscriber(Keys("icub").teleop_space, lambda s: got.append(str(s.key_expr)))
        op = group.start("operator_rogue", "operator_station", ["--secure", str(folders["operator"]), "--connect", ep,
                                                                "--duration-s", f"{cfg.rogue_s:.1f}", "--estop-at", "0.5",
                                                                "--live-view", "none"])  # fmt: skip
        code = group.wait_for(op, cfg.rogue_s + 60.0)
        tail = op.tail(5)
    finally:
        relay.close()
    n = sum(1 for k in got if k.endswith("/command") or k.endswith("/estop"))
    return {"received": n, "all_keys_received": len(got), "operator_exit_code": code, "operator_said": tail}


def _insecure_listen(group) -> dict:
    """Step 4: a plain robot asked to listen on every interface."""
    from shared.transport import free_tcp_port

    p = group.start("robot_insecure", "robot_station", ["--listen", f"tcp/0.0.0.0:{free_tcp_port()}", "--no-cameras",
                                                        "--duration-s", "1"])  # fmt: skip
    code = group.wait_for(p, 60.0)
    return {"exit_code": code, "refused": code not in (0, None), "said": p.tail(3)}


def _figures(windows: list[dict], probe: _Probe, robot: dict, restart: dict, rogue: dict, insecure: dict) -> dict[str, Any]:
    """The campaign's figures (names as in :data:`TARGETS`) from the probe and the robot's statistics."""
    w = {x["name"]: x for x in windows}
    fig: dict[str, Any] = {}
    for i, x in enumerate(windows):
        t0, t1 = x["t0_ns"], x["t1_ns"]
        x["longest_tick_gap_ms"] = longest_tick_gap_ms(probe.ticks, t0, t1)
        x["genuine_sent"] = probe.sent_between(t0, t1)
        x["accepted"] = counter_delta(probe.ticks, "accepted", x.get("t_measure_ns", t0), t1)
        # the genuine commands sent in the window that were executed, however late they arrived (until the next
        # window starts): on a loaded machine the last ones of a window arrive in the settling time after it
        seqs = probe.seqs_between(t0, t1)
        horizon = windows[i + 1]["t0_ns"] if i + 1 < len(windows) else t1 + 2 * 10**9
        x["genuine_accepted"] = None if seqs is None else accepted_of_seqs(probe.ticks, seqs[0], seqs[1], horizon)
        x["refused"] = counter_delta(probe.ticks, "rejected_total", t0, t1)
        fig[f"{x['name']}_longest_tick_gap_ms"] = x["longest_tick_gap_ms"]
    events = robot.get("counters", {}).get("estop_events", [])

    def stop_ms(pred: Callable[[dict], bool]) -> float | None:
        ev = [e for e in events if pred(e) and e.get("t_arrival_ns") is not None]
        return None if not ev else (ev[0]["t_output_ns"] - ev[0]["t_arrival_ns"]) * 1e-6

    from shared.messages import run_tag

    fig["estop_after_operator_restart_ms"] = stop_ms(lambda e: e["run"] == restart["run2_tag"])
    fig["estop_after_operator_restart_acknowledged"] = restart["acknowledged"]
    o = w["oversize"]
    fig["oversize_rss_growth_mb"] = peak_growth_mb(probe.rss, o["t0_ns"], o["t1_ns"] + 10**9)
    b = w["bad_signature_flood"]
    nxt = windows[windows.index(b) + 1]["t0_ns"] if windows.index(b) + 1 < len(windows) else b["t1_ns"] + 5 * 10**9
    fig["bad_signature_flood_backlog_s"] = backlog_s(probe.ticks, b["t_flood_end_ns"], horizon_s=(nxt - b["t_flood_end_ns"]) * 1e-9)
    floods = [w["unsigned_flood"], w["bad_signature_flood"]]
    sent = sum(x["genuine_sent"] for x in floods)
    fig["operator_commands_executed_during_flood_fraction"] = (
        None if not sent else min(1.0, sum(x["genuine_accepted"] or 0 for x in floods) / sent))
    tag = run_tag(probe.link.run_id)
    fig["estop_during_flood_ms"] = stop_ms(lambda e: e["run"] == tag and b["t0_ns"] <= e["t_arrival_ns"] <= b["t1_ns"])
    k = w["bad_signature_flood_known_run"]
    fig["bad_signature_flood_known_run_commands_executed_fraction"] = (
        None if not k["genuine_sent"] else min(1.0, (k["genuine_accepted"] or 0) / k["genuine_sent"]))
    f = w["forged_timing"]
    fig["forged_playout_latency_accepted"] = int(60_000.0 in values_seen(probe.ticks, "playout_latency_ms", f["t0_ns"], f["t1_ns"] + 10**9))
    link = robot.get("link", {})
    # steps the robot's estimator detected while the pongs were forged (and a second after): a forged pong that
    # reached the estimator would restart it; steps elsewhere come from the machine (a starved probe answers
    # late on one side) and are reported beside it
    steps = [int(t) for t in link.get("clock_step_times_ns", [])]
    fig["forged_pong_estimate_resets"] = count_between(steps, f["t0_ns"], f["t1_ns"] + 10**9)
    fig["clock_steps_outside_forged_timing"] = len(steps) - fig["forged_pong_estimate_resets"]
    fig["commands_executed_from_other_identities"] = int(w["other_identities"]["accepted"] or 0)
    fig["replays_accepted"] = int(w["replays"]["accepted"] or 0)
    fig["rogue_server_commands_received"] = rogue["received"]
    fig["insecure_non_loopback_listen_refused"] = insecure["refused"]
    return fig


def _check(fig: dict[str, Any]) -> dict[str, bool]:
    base = fig.get("baseline_longest_tick_gap_ms")
    out = {}
    for name, (op, bound) in TARGETS.items():
        v = fig.get(name)
        if v is None:
            out[name] = False
        elif op == "gap":
            out[name] = base is not None and v <= base + bound
        elif op == "<=":
            out[name] = v <= bound
        elif op == ">=":
            out[name] = v >= bound
        else:
            out[name] = v == bound
    return out


def run_bench(cfg: AttackBenchConfig, work: Path, *, progress: Callable[[str], None] = lambda s: None) -> dict[str, Any]:
    """Run the campaign (see the module docstring); returns figures, targets, per-window detail."""
    from shared.keys import Keys
    from lab.process_group import ProcessGroup

    work.mkdir(parents=True, exist_ok=True)
    t_start = time.monotonic()
    folders = _make_deployment(work / "secure")
    topo = Loopback.allocate(secure=True)
    robot_ep = topo.robot_ep
    keys = Keys("icub")
    with ProcessGroup(work / "logs") as group:
        progress("robot station (secure)")
        robot_stats = work / "robot.json"
        robot = start_station(group, "robot", "robot_station", ["--secure", str(folders["robot"]), *topo.robot_args(),
                                                       "--stats-json", str(robot_stats),
                                                       *([] if cfg.cameras else ["--no-cameras"]),
                                                       "--realtime-priority", str(cfg.realtime_priority)
                                                       if cfg.realtime_priority and _can_realtime() else "off"],
                              timeout_s=120.0)  # fmt: skip
        restart = _restart_estop(group, folders, topo, work, cfg, progress)
        dep_op, op_session = _secure_session(folders["operator"], robot_ep, "operator")
        probe = _Probe(op_session, keys, dep_op.signer(), robot.popen.pid)
        try:
            probe.start()
            deadline = time.monotonic() + 30.0
            while (not probe.ticks or probe.ticks[-1].estop != "clear") and time.monotonic() < deadline:
                probe.link.send_estop(False)  # operator run 2 left the robot stopped: this run resets it
                time.sleep(0.3)
            windows = _attacks(probe, folders, robot_ep, keys, cfg, progress)
        finally:
            probe.close()
            op_session.close()
        progress("rogue server")
        rogue = _rogue_server(group, folders, cfg)
        progress("insecure listen")
        insecure = _insecure_listen(group)
        robot.stop()
    rs = json.loads(robot_stats.read_text())
    fig = _figures(windows, probe, rs, restart, rogue, insecure)
    checks = _check(fig)
    return {
        "figures": fig,
        "targets": {k: {"bound": f"{op} {b}" if op != "gap" else f"<= baseline + {b}", "met": checks[k]}
                    for k, (op, b) in TARGETS.items()},  # fmt: skip
        "all_met": all(checks.values()),
        "windows": windows,
        "restart": restart, "rogue": rogue, "insecure": insecure,
        "robot": {"link": rs.get("link", {}), "counters": rs.get("counters", {}),
                  "ticks": rs.get("ticks"), "late_ticks": rs.get("late_ticks")},
        "config": dataclasses.asdict(cfg),
        "wall_s": time.monotonic() - t_start,
        "machine": {"cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0]},
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="teleop bench attacks",
        description="The outside attack on the secure deployment, on loopback only and bounded in time: a restarted "
        "operator's e-stop, a 4 MiB message, floods of unsigned and of badly signed commands (with an e-stop in the "
        "middle), forged playout latency and clock pongs, commands of other identities, replays, a rogue server "
        "holding a no-rights certificate, and a plain robot asked to listen on every interface; each against the "
        "real robot station (and operator and emulator processes), with a no-attack baseline window of the same "
        "run. Prints each figure (times in ms or s as named, memory in MB) with its target and whether it is met.",
    )
    p.add_argument("--json", metavar="PATH", required=True, help="write the figures, targets and per-window detail here")
    p.add_argument("--short", action="store_true", help="the CI form: 2 s windows, no cameras (under a minute)")
    p.add_argument("--window-s", type=float, default=None, help="length of each attack window [s] (default 5; --short 2)")
    p.add_argument("--flood-rate-hz", type=float, default=5000.0, help="messages per second of the floods [1/s] (default 5000)")
    p.add_argument("--no-cameras", action="store_true", help="run the robot without its cameras")
    p.add_argument("--no-realtime", action="store_true",
                   help="run the robot's control loop with normal scheduling (default: SCHED_FIFO 50 where permitted)")
    p.add_argument("--work-dir", default=None, metavar="DIR", help="certificates, logs and statistics (default: a temporary folder)")
    add_floor_arguments(p, short_flag="--short")
    a = p.parse_args(argv)
    try:
        cfg = AttackBenchConfig.short() if a.short else AttackBenchConfig()
        cfg = dataclasses.replace(cfg, flood_rate_hz=a.flood_rate_hz, cameras=cfg.cameras and not a.no_cameras,
                                  realtime_priority=None if a.no_realtime else cfg.realtime_priority,
                                  **({"window_s": a.window_s} if a.window_s is not None else {}))  # fmt: skip
        floor_cfg = floor_config_from_args(a, short=a.short)
        with FloorRun(floor_cfg) as floor, tempfile.TemporaryDirectory(prefix="prescient-attacks-") as tmp:
            work = Path(a.work_dir) if a.work_dir else Path(tmp)
            out = run_bench(cfg, work, progress=lambda s: print(f"[{time.strftime('%H:%M:%S')}] attacks: {s}", file=sys.stderr, flush=True))
    except PrescientError as e:
        print(f"teleop bench attacks: {e}", file=sys.stderr)
        return 1
    out.update(machine_floor=floor.figures, load_processes=floor_cfg.load_processes)
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(out, indent=2, default=str) + "\n")
    for name, v in out["figures"].items():
        t = out["targets"].get(name)
        mark = "" if t is None else f"  (target {t['bound']}: {'met' if t['met'] else 'MISSED'})"
        print(f"{name}: {v if not isinstance(v, float) else round(v, 3)}{mark}")
    print("\n".join(floor_lines(floor.figures)))
    print(f"all targets met: {out['all_met']} ({out['wall_s']:.0f} s, load {out['machine']['load_avg_1min']:.1f})")
    return 0 if out["all_met"] else 2


if __name__ == "__main__":
    sys.exit(main())
