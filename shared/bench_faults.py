"""``teleop bench faults``: the fault campaign through the emulator and the real processes (issue 7, item 3).

Three processes on loopback, as in a deployment: the robot station (``teleop robot``, listening), the delay
emulator (``netem``, paper profile by default) and the operator station (``teleop operator``, synthetic
operator). Two probe sessions watch without taking part: one joined to the robot's endpoint sees the robot's
telemetry as it is produced (the ground truth: mode, executed reference; each tick stamped on arrival at the
probe with this machine's monotonic clock, under a millisecond after the tick), one joined to the emulator's operator endpoint sees what reaches the operator and injects the faults
that come from the network side (profile switches, garbage). Faults are injected one after the other, each
followed by ``settle_s`` of normal operation (:data:`FAULTS`):

- ``loss_5``, ``loss_20``: Bernoulli loss both ways for ``duration_s``; ``loss_bursts``: Gilbert-Elliott bursts;
- ``outage_2s``: everything lost both ways for 2 s;
- ``delay_spike``: the forward and backward delays jump to 2.5 s constant for 3 s (beyond any jitter buffer
  chosen for the paper's profile);
- ``emulator_restart``, ``robot_restart``, ``operator_restart``: the process is stopped (SIGINT) and started
  again with the same arguments;
- ``operator_clock_step``, ``robot_clock_step``: that station's clock steps by +3 s (what an NTP step looks
  like; both scheduled when the process starts, so they come first in the order given);
- ``garbage_flood``: ``garbage_n`` malformed messages (not msgpack, NaN, out of range, wrong channel count,
  wrong type) on the command, e-stop, pong and announcement keys, as fast as they can be sent.

Figures per fault (from the probes and the stations' statistics; see :func:`fault_figures`):
``time_to_safe_stop_ms`` (fault start to the first tick in ``stopped``, when the fault made the robot stop),
``time_to_stop_decision_ms`` (to the first tick that was not ``running``), ``time_to_resume_s`` (fault end to
``running`` again), ``time_to_resume_compensation_s`` (fault end to a blend weight >= 0.95, prescient policy
only), ``longest_freeze_s`` (longest gap between telemetry messages reaching the operator side: what the
operator's view of the robot froze for), ``modes`` seen by the robot, and ``operator_saw`` (the operator
station's own display of the robot: mode, e-stop state, presence changes). Campaign figures: ``crashes`` (a
process that exited unexpectedly or with a non-zero code), ``bad_commands_executed`` (executed references that
are non-finite, outside the channel bounds, or carry a garbage marker value), ``commands_sent`` /
``commands_accepted`` / ``commands_lost``.

Not measured here: the video jitter buffer's ``late_dropped_fraction`` (this campaign runs without cameras, to
fit a 2-core machine).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from shared.errors import ConfigError, PrescientError

__all__ = ["FaultSpec", "FAULTS", "CI_SUBSET", "FaultCampaignConfig", "run_campaign", "fault_figures", "main"]

GARBAGE_MARKER = 1e3  # [m] the out-of-range garbage's value on channel 4: an executed reference never has it


@dataclass(frozen=True)
class FaultSpec:
    """One fault: ``name``, ``kind`` (how it is injected), ``duration_s`` (how long it lasts) and parameters."""

    name: str
    kind: str
    duration_s: float = 0.0
    params: dict[str, Any] = field(default_factory=dict)


def _loss(p: float) -> dict[str, Any]:
    return {"kind": "bernoulli", "p": p}


FAULTS: dict[str, FaultSpec] = {f.name: f for f in (
    FaultSpec("operator_clock_step", "operator_clock_step", 0.0, {"delta_s": 3.0}),
    FaultSpec("robot_clock_step", "robot_clock_step", 0.0, {"delta_s": 3.0}),
    FaultSpec("loss_5", "profile", 5.0, {"loss": _loss(0.05)}),
    FaultSpec("loss_20", "profile", 5.0, {"loss": _loss(0.20)}),
    FaultSpec("loss_bursts", "profile", 5.0, {"loss": {"kind": "gilbert_elliott", "p_good_to_bad": 0.01,
                                                       "p_bad_to_good": 0.05, "loss_good": 0.0, "loss_bad": 1.0}}),
    FaultSpec("outage_2s", "profile", 2.0, {"loss": _loss(1.0)}),
    FaultSpec("delay_spike", "profile", 3.0, {"delay": {"kind": "constant", "delay_ms": 2500.0}}),
    FaultSpec("garbage_flood", "garbage", 1.0, {"n": 2000}),
    FaultSpec("emulator_restart", "restart", 0.0, {"process": "netem"}),
    FaultSpec("robot_restart", "restart", 0.0, {"process": "robot"}),
    FaultSpec("operator_restart", "restart", 0.0, {"process": "operator"}),
)}  # fmt: skip

#: the subset run in CI (short outage, garbage flood, one restart)
CI_SUBSET = ("outage_2s", "garbage_flood", "robot_restart")


@dataclass(frozen=True)
class FaultCampaignConfig:
    """Campaign settings.

    Attributes:
        faults: fault names in the order injected (keys of :data:`FAULTS`).
        profile: the emulator's normal profile (name or JSON file).
        seed: emulator seed.
        settle_s: normal operation before the first fault and after each one [s].
        policy: the robot's policy (``"delayed"``; ``"prescient"`` needs ``library``).
        library: trained task library for the prescient policy.
        startup_timeout_s: longest wait for a process to be ready [s].
        robot_id: key namespace.
        playout_latency_ms: the video playout latency L the operator announces (the robot's tau_b_hat; the
            prescient policy compensates only once it is known) [ms]; about the paper profile's backward delay.
    """

    faults: tuple[str, ...] = tuple(FAULTS)
    profile: str = "paper"
    seed: int = 0
    settle_s: float = 4.0
    policy: str = "delayed"
    library: str | None = None
    startup_timeout_s: float = 90.0
    robot_id: str = "icub"
    playout_latency_ms: float = 800.0

    def __post_init__(self) -> None:
        unknown = [f for f in self.faults if f not in FAULTS]
        if unknown:
            raise ConfigError(f"unknown faults {unknown}; valid: {', '.join(FAULTS)}")
        steps = [i for i, f in enumerate(self.faults) if FAULTS[f].kind.endswith("clock_step")]
        if steps != list(range(len(steps))):
            raise ConfigError("clock steps are scheduled at start-up: put them first in the fault order")
        if not 1.0 <= self.settle_s <= 120.0:
            raise ConfigError(f"settle_s must be in [1, 120] s, got {self.settle_s!r}")
        if self.policy not in ("delayed", "prescient"):
            raise ConfigError(f"policy must be 'delayed' or 'prescient', got {self.policy!r}")
        if self.policy == "prescient" and not self.library:
            raise ConfigError("the prescient policy needs library (a trained task library, teleop train)")


# ---------------------------------------------------------------------------------------------------- figures
def fault_figures(ticks: np.ndarray, modes: Sequence[str], blend: np.ndarray, t_start_ns: int, t_end_ns: int,
                  t_window_end_ns: int, operator_arrivals_ns: np.ndarray) -> dict[str, Any]:  # fmt: skip
    """Figures of one fault from the robot's tick stream and the operator side's telemetry arrivals (pure).

    Args:
        ticks: robot tick times (n,) [ns], increasing, on the same clock as the fault times.
        modes: the robot's mode at each tick (n,).
        blend: the blend weight at each tick (n,) (NaN where not reported).
        t_start_ns, t_end_ns: when the fault started and ended [ns].
        t_window_end_ns: end of the observation window (end + settle) [ns].
        operator_arrivals_ns: arrival times of telemetry at the operator side (m,) [ns], increasing.
    """
    modes = np.asarray(modes, dtype=object)
    w = (ticks >= t_start_ns) & (ticks < t_window_end_ns)
    out: dict[str, Any] = {"modes": sorted({str(m) for m in modes[w]})}

    def first(mask: np.ndarray, t_from: int) -> int | None:
        idx = np.flatnonzero(mask & (ticks >= t_from) & (ticks < t_window_end_ns))
        return int(ticks[idx[0]]) if idx.size else None

    not_running = np.array([m not in ("running",) for m in modes])
    stopped = np.array([m == "stopped" for m in modes])
    t_dec = first(not_running, t_start_ns)
    t_stop = first(stopped, t_start_ns)
    out["time_to_stop_decision_ms"] = None if t_dec is None else (t_dec - t_start_ns) * 1e-6
    out["time_to_safe_stop_ms"] = None if t_stop is None else (t_stop - t_start_ns) * 1e-6
    # resumed: the first running tick after the fault's end that is followed by running ticks only (or the
    # first after the last non-running one in the window)
    after = (ticks >= t_end_ns) & (ticks < t_window_end_ns)
    idx_nr = np.flatnonzero(not_running & after)
    idx_r = np.flatnonzero(~not_running & after)
    if idx_r.size:
        later = idx_r[idx_r > idx_nr[-1]] if idx_nr.size else idx_r
        out["time_to_resume_s"] = None if not later.size else max(0.0, (int(ticks[later[0]]) - t_end_ns) * 1e-9)
    else:
        out["time_to_resume_s"] = None
    # compensating again: the policy's output executed (running) with a blend weight >= 0.95 (the policy reports
    # its weight also while the station holds a stop, when its output is not executed)
    comp = np.flatnonzero(after & ~not_running & (np.nan_to_num(blend, nan=0.0) >= 0.95))
    out["time_to_resume_compensation_s"] = None if not comp.size else (int(ticks[comp[0]]) - t_end_ns) * 1e-9
    a = operator_arrivals_ns[(operator_arrivals_ns >= t_start_ns) & (operator_arrivals_ns < t_window_end_ns)]
    edges = np.concatenate([[t_start_ns], a, [t_window_end_ns]])
    out["longest_freeze_s"] = float(np.max(np.diff(edges)) * 1e-9)
    return out


# ---------------------------------------------------------------------------------------------------- probes
class _Probe:
    """A Zenoh session joined to one endpoint that records telemetry arrivals (and can publish)."""

    def __init__(self, endpoint: str, keys: Any, record_ticks: bool) -> None:
        from shared.transport import TransportConfig, open_session

        self.session = open_session(TransportConfig(connect=(endpoint,)))
        self.keys = keys
        self.record_ticks = record_ticks
        self.lock = threading.Lock()
        self.arrivals: list[int] = []
        self.ticks: list[tuple[int, str, float, bool]] = []  # (t_arrival_ns, mode, blend, bad reference)
        self.sub = self.session.declare_subscriber(keys.telemetry, self._on)

    def _on(self, sample: Any) -> None:
        from shared.channels import lower_bounds, upper_bounds
        from shared.messages import Telemetry, decode

        t = time.monotonic_ns()
        try:
            msg = decode(sample.payload.to_bytes())
        except Exception:
            return
        if not isinstance(msg, Telemetry):
            return
        with self.lock:
            self.arrivals.append(t)
            if self.record_ticks:
                ref = np.asarray(msg.reference, dtype=float)
                bad = (not np.all(np.isfinite(ref)) or bool(np.any(np.abs(ref - GARBAGE_MARKER) < 1e-6))
                       or bool(np.any(ref < lower_bounds() - 1e-6)) or bool(np.any(ref > upper_bounds() + 1e-6)))  # fmt: skip
                b = msg.info.get("blend_weight")
                # stamped on arrival (this probe is joined to the robot directly: under a millisecond after the
                # tick), not with t_robot_ns, which a step of the robot's clock would shift
                self.ticks.append((t, str(msg.info.get("mode", "")),
                                   float(b) if isinstance(b, (int, float)) else float("nan"), bad))  # fmt: skip

    def close(self) -> None:
        try:
            self.sub.undeclare()
        finally:
            self.session.close()


def _garbage(n: int) -> list[tuple[str, bytes]]:
    """``n`` malformed messages over the operator's keys (decodable-but-invalid and undecodable)."""
    from shared.channels import lower_bounds, upper_bounds
    from shared.messages import ClockPong, Command

    mid = 0.5 * (lower_bounds() + upper_bounds())
    nan = mid.copy()
    nan[4] = np.nan
    far = mid.copy()
    far[4] = GARBAGE_MARKER
    kinds = [
        ("command", b"not msgpack \xc1"),
        ("command", Command(seq=10**9, t_operator_ns=0, values=nan).encode()),
        ("command", Command(seq=10**9 + 1, t_operator_ns=0, values=far).encode()),
        ("command", b"\x93\x01\x02"),  # msgpack, but not a message
        ("command", ClockPong(seq=1, t1_ns=0, t2_ns=0, t3_ns=0).encode()),  # wrong type
        ("estop", b"\xc1\xc1"),
        ("clock_pong", b"\x00" * 64),
        ("announce_operator", b"{}"),
    ]
    return [kinds[i % len(kinds)] for i in range(n)]


# ---------------------------------------------------------------------------------------------------- campaign
def run_campaign(cfg: FaultCampaignConfig, out_dir: Path, *, log: Callable[[str], None] = print,
                 progress: bool = True) -> dict[str, Any]:  # fmt: skip
    """Run the campaign (module docstring); returns the figures (also written to ``out_dir/faults.json``)."""
    from tqdm import tqdm

    from shared.keys import Keys
    from shared.process_group import ProcessGroup
    from shared.transport import free_tcp_port

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    keys = Keys(cfg.robot_id)
    ep_robot = f"tcp/127.0.0.1:{free_tcp_port()}"
    ep_op = f"tcp/127.0.0.1:{free_tcp_port()}"
    specs = [FAULTS[n] for n in cfg.faults]
    total_s = cfg.settle_s * (len(specs) + 1) + sum(s.duration_s + (8.0 if s.kind == "restart" else 0.0) for s in specs)
    n_robot = n_op = 0
    robot_args = ["--listen", ep_robot, "--no-cameras", "--policy", cfg.policy, "--robot-id", cfg.robot_id]
    if cfg.library:
        robot_args += ["--library", cfg.library]
    netem_args = ["--operator-listen", ep_op, "--robot-connect", ep_robot, "--profile", cfg.profile, "--seed",
                  str(cfg.seed), "--robot-id", cfg.robot_id, "--stats-period-s", "0"]  # fmt: skip
    clock_steps = [s for s in specs if s.kind == "operator_clock_step"]
    robot_step = next((s for s in specs if s.kind == "robot_clock_step"), None)
    robot_step_at_s = 3 * cfg.settle_s + 15.0  # after the robot's loop starts: beyond the others' start-up
    results: list[dict[str, Any]] = []
    intentional: set[int] = set()  # pids stopped on purpose
    stats_files: dict[str, list[Path]] = {"robot": [], "operator": []}

    with ProcessGroup(out_dir / "logs") as group:

        def start_robot() -> Any:
            nonlocal n_robot
            n_robot += 1
            path = out_dir / f"robot_{n_robot}.json"
            stats_files["robot"].append(path)
            extra = []
            if n_robot == 1 and robot_step is not None:
                extra = ["--clock-step", f"{robot_step_at_s:.3f}:{robot_step.params['delta_s']}"]
            p = group.start(f"robot_{n_robot}", "robot_station", [*robot_args, "--stats-json", str(path), *extra])
            p.wait_for_line("running: scene", cfg.startup_timeout_s)
            return p

        def start_operator(step_at_s: float | None) -> Any:
            nonlocal n_op
            n_op += 1
            path = out_dir / f"operator_{n_op}.json"
            stats_files["operator"].append(path)
            args = ["--connect", ep_op, "--robot-id", cfg.robot_id, "--stats-json", str(path), "--seed", str(n_op),
                    "--playout-latency-ms", f"{cfg.playout_latency_ms:g}"]  # fmt: skip
            if step_at_s is not None:
                args += ["--clock-step", f"{step_at_s:.3f}:{clock_steps[0].params['delta_s']}"]
            p = group.start(f"operator_{n_op}", "operator_station", args)
            p.wait_for_line("operator: running", cfg.startup_timeout_s)
            return p

        def start_netem(k: int) -> Any:
            p = group.start(f"netem_{k}", "netem", netem_args)
            p.wait_for_line("netem: ready", cfg.startup_timeout_s)
            return p

        log(f"faults: starting the robot station ({cfg.policy} policy), the emulator ({cfg.profile}) and the operator")
        procs = {"robot": start_robot()}
        t_robot_start = time.monotonic_ns()
        procs["netem"] = start_netem(1)
        # the operator's clock step is scheduled at launch: it is the first fault when asked for
        step_at = cfg.settle_s + 0.5 if clock_steps else None
        t_op_start = time.monotonic_ns()
        procs["operator"] = start_operator(step_at)
        robot_probe = _Probe(ep_robot, keys, record_ticks=True)
        op_probe = _Probe(ep_op, keys, record_ticks=False)
        n_netem = 1
        bar = tqdm(total=len(specs), unit="fault", desc="faults", disable=not progress, file=sys.stderr)
        try:
            time.sleep(cfg.settle_s)
            for spec in specs:
                log(f"faults: {spec.name}")
                t0 = time.monotonic_ns()
                if spec.kind == "operator_clock_step":
                    t0 = t_op_start + int(step_at * 1e9)  # type: ignore[operator]
                    time.sleep(max(0.0, (t0 - time.monotonic_ns()) * 1e-9) + 0.2)
                elif spec.kind == "robot_clock_step":
                    t0 = t_robot_start + int(robot_step_at_s * 1e9)
                    if time.monotonic_ns() > t0:
                        raise PrescientError("the robot's clock step came before the campaign reached it (slow start-up)")
                    time.sleep(max(0.0, (t0 - time.monotonic_ns()) * 1e-9) + 0.2)
                elif spec.kind == "profile":
                    from shared.delay_profiles import load_profile

                    base = load_profile(cfg.profile).to_dict()
                    faulty = json.loads(json.dumps(base))
                    faulty["name"] = f"{base.get('name', 'profile')}_{spec.name}"
                    for d in ("forward", "backward"):
                        faulty[d] = dict(faulty.get(d, {}))
                        if "loss" in spec.params:
                            faulty[d]["loss"] = spec.params["loss"]
                        if "delay" in spec.params:
                            faulty[d]["delay"] = spec.params["delay"]
                    op_probe.session.put(keys.netem_control, json.dumps(faulty))
                    t0 = time.monotonic_ns()
                    time.sleep(spec.duration_s)
                    op_probe.session.put(keys.netem_control, json.dumps({"profile": cfg.profile}))
                elif spec.kind == "garbage":
                    items = _garbage(int(spec.params["n"]))
                    t_end_flood = time.monotonic() + spec.duration_s
                    for key_name, payload in items:
                        op_probe.session.put(getattr(keys, key_name), payload)
                    time.sleep(max(0.0, t_end_flood - time.monotonic()))
                elif spec.kind == "restart":
                    which = spec.params["process"]
                    p = procs[which]
                    intentional.add(p.popen.pid)
                    p.stop()
                    if which == "robot":
                        procs["robot"] = start_robot()
                    elif which == "netem":
                        time.sleep(1.0)
                        n_netem += 1
                        procs["netem"] = start_netem(n_netem)
                    else:
                        procs["operator"] = start_operator(None)
                t1 = time.monotonic_ns()
                time.sleep(cfg.settle_s)
                results.append({"fault": spec.name, "t_start_ns": t0, "t_end_ns": t1, "t_window_end_ns": time.monotonic_ns(),
                                "injected": asdict(spec)})  # fmt: skip
                bar.update(1)
        finally:
            bar.close()
            for name in ("operator", "netem", "robot"):
                if name in procs:
                    intentional.add(procs[name].popen.pid)
            codes = group.stop_all()
            robot_probe.close()
            op_probe.close()
    crashes = [{"process": p.name, "exit_code": p.popen.returncode} for p in group.processes
               if p.popen.returncode not in (0, None) or p.popen.pid not in intentional]  # fmt: skip
    with robot_probe.lock:
        ticks_l = sorted(robot_probe.ticks)
    ticks = np.array([t[0] for t in ticks_l], dtype=np.int64)
    modes = [t[1] for t in ticks_l]
    blend = np.array([t[2] for t in ticks_l], dtype=float)
    bad = int(sum(t[3] for t in ticks_l))
    arrivals = np.array(sorted(op_probe.arrivals), dtype=np.int64)
    op_stats = [_read(p) for p in stats_files["operator"]]
    robot_stats = [_read(p) for p in stats_files["robot"]]
    saw = [{**e, "t_mono_ns": _operator_to_mono(s, e["t_operator_ns"])} for s in op_stats if s for e in s.get("robot_seen", [])]
    for r in results:
        r.update(fault_figures(ticks, modes, blend, r["t_start_ns"], r["t_end_ns"], r["t_window_end_ns"], arrivals))
        r["operator_saw"] = [{"t_from_fault_start_s": round((e["t_mono_ns"] - r["t_start_ns"]) * 1e-9, 3), "mode": e["mode"],
                              "estop": e["estop"], "presence": e["presence"]}
                             for e in saw if r["t_start_ns"] - 1e8 <= e["t_mono_ns"] <= r["t_window_end_ns"]]  # fmt: skip
        r["duration_s"] = (r["t_end_ns"] - r["t_start_ns"]) * 1e-9
    sent = sum(int(s.get("commands_sent", 0)) for s in op_stats if s)
    accepted = sum(int(s["counters"]["commands_accepted"]) for s in robot_stats if s)
    rejected = {}
    for s in robot_stats:
        if s:
            for k, v in s["counters"]["commands_rejected"].items():
                rejected[k] = rejected.get(k, 0) + v
            for k, v in s["link"].get("commands_rejected", {}).items():
                rejected[f"link_{k}"] = rejected.get(f"link_{k}", 0) + v
    figures = {
        "config": {**asdict(cfg), "library": Path(cfg.library).name if cfg.library else None},  # no host paths
        "crashes": len(crashes),
        "crashed": crashes,
        "exit_codes": codes,
        "bad_commands_executed": bad,
        "robot_ticks_observed": int(ticks.size),
        "commands_sent": sent,
        "commands_accepted": accepted,
        "commands_lost": sent - accepted,
        "commands_rejected": rejected,
        "stats_complete": all(s is not None for s in op_stats + robot_stats),
        "faults": results,
        "planned_s": total_s,
    }
    (out_dir / "faults.json").write_text(json.dumps(figures, indent=2, default=str) + "\n")
    return figures


def _operator_to_mono(stats: dict[str, Any], t_operator_ns: int) -> int:
    """This machine's monotonic time of an operator-clock time, undoing the operator's artificial offset and
    clock steps (recorded in its statistics; drift is 0 in the campaign) [ns]."""
    oc = stats.get("operator_clock", {})
    t = int(t_operator_ns) - int(round(float(oc.get("offset_s", 0.0)) * 1e9))
    steps = sorted(oc.get("steps", []), key=lambda st: st["mono_ns"])
    cum = 0.0
    for st in steps:
        if t - cum - st["delta_ns"] >= st["mono_ns"]:  # this operator time is after the step
            cum += st["delta_ns"]
        else:
            break
    return int(t - cum)


def _read(p: Path) -> dict[str, Any] | None:
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="teleop bench faults",
        description="Fault campaign through the emulator and the real robot and operator processes on loopback: "
        "loss (5 %%, 20 %%, bursts), a 2 s outage, a 2.5 s delay spike, emulator / robot / operator restarts, a +3 s "
        "step of the operator's clock and a flood of malformed messages, each followed by SETTLE seconds of normal "
        "operation. Prints and writes the figures: crashes, bad_commands_executed, time_to_safe_stop_ms and "
        "time_to_stop_decision_ms [ms] from the fault's start, time_to_resume_s [s] from its end, longest_freeze_s "
        "[s] of what reaches the operator, commands sent/accepted/lost, and what the operator station showed.",
    )
    p.add_argument("--json", metavar="PATH", required=True, help="write the figures here (JSON)")
    p.add_argument("--faults", default=",".join(FAULTS), help=f"comma-separated faults in order (default all: {', '.join(FAULTS)})")
    p.add_argument("--ci", action="store_true", help=f"the CI subset only ({', '.join(CI_SUBSET)})")
    p.add_argument("--profile", default="paper", help="the emulator's normal profile (default paper)")
    p.add_argument("--seed", type=int, default=0, help="emulator seed (default 0)")
    p.add_argument("--settle-s", type=float, default=4.0, help="normal operation before and after each fault [s] (default 4)")
    p.add_argument("--policy", choices=("delayed", "prescient"), default="delayed", help="robot policy (default delayed)")
    p.add_argument("--library", default=None, metavar="PATH", help="task library for --policy prescient")
    p.add_argument("--work-dir", default=None, metavar="DIR", help="process logs and statistics (default: beside --json)")
    a = p.parse_args(argv)
    try:
        faults = CI_SUBSET if a.ci else tuple(f for f in a.faults.split(",") if f)
        cfg = FaultCampaignConfig(faults=faults, profile=a.profile, seed=a.seed, settle_s=a.settle_s, policy=a.policy,
                                  library=a.library)  # fmt: skip
        work = Path(a.work_dir) if a.work_dir else Path(a.json).with_suffix("")
        fig = run_campaign(cfg, work, log=lambda s: print(s, file=sys.stderr))
    except PrescientError as e:
        print(f"teleop bench faults: {e}", file=sys.stderr)
        return 1
    Path(a.json).write_text(json.dumps(fig, indent=2, default=str) + "\n")
    summary = {k: fig[k] for k in ("crashes", "bad_commands_executed", "commands_sent", "commands_accepted", "commands_lost")}
    print(json.dumps(summary))
    for r in fig["faults"]:
        print(f"{r['fault']:>20}: stop decision {r['time_to_stop_decision_ms']} ms, safe stop {r['time_to_safe_stop_ms']} ms, "
              f"resume {r['time_to_resume_s']} s, longest freeze {r['longest_freeze_s']:.2f} s, modes {r['modes']}")  # fmt: skip
    return 0 if fig["crashes"] == 0 and fig["bad_commands_executed"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
