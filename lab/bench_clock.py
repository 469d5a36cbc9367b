"""``teleop bench clock``: the robot's clock offset estimate against the truth, through the emulator.

Per profile, three processes on loopback: the emulator, the real operator station (its clock offset by
``--offset-s`` (+3.2 s) and drifting ``--drift-ppm`` (50 ppm), optionally stepped), and a robot-side probe
(``python -m lab.bench_clock --probe``) running :class:`robot_station.command_link.RobotLink`, pinging at
``--ping-rate-hz`` (at most 20 Hz) and recording its estimate every 100 ms. Both stations' clocks derive from
the machine's one monotonic clock, so the true offset theta = operator clock - robot clock is known exactly
from the operator's recorded clock parameters.

Figures per profile (errors = estimate - truth):

- ``offset_error_ms_mean`` and ``offset_error_ms_p95`` (of the absolute error) over the steady state, i.e.
  from ``--steady-after-s`` (15 s, the convergence budget) to the end;
- ``converged_after_s``: the time from the probe's start after which the absolute error stays below twice
  the profile's p95 target (paper 2 x 10 ms, loopback 2 x 0.5 ms, queueing 2 x 5 ms) until the end.

``machine_floor``: the machine's floor, measured once before the first profile (:mod:`lab.machine_floor`;
``--floor-s``, ``--load N``).

Targets: paper |mean| < 2 ms and p95 < 10 ms; loopback without delay p95 < 0.5 ms; queueing (750 ms +
Exp(20 ms) both ways) p95 < 5 ms; converged within 15 s on each. Remember that any difference between the
mean delays of the two directions is invisible to the estimator (see :mod:`shared.clock_sync`); these
profiles have equal means.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from lab.machine_floor import FloorRun, add_floor_arguments, floor_config_from_args, floor_lines

__all__ = ["PROFILE_TARGETS_P95_MS", "truth_theta_ns", "clock_figures", "run_profile", "main"]

#: the p95 target of each benchmarked profile [ms]
PROFILE_TARGETS_P95_MS: dict[str, float] = {"paper": 10.0, "none": 0.5, "queueing": 5.0}
_LABEL = {"paper": "paper", "none": "loopback", "queueing": "queueing"}


def truth_theta_ns(mono_ns: np.ndarray, operator_clock: dict[str, Any]) -> np.ndarray:
    """True theta = operator clock - robot clock at machine monotonic times ``mono_ns`` (robot clock =
    monotonic), from the operator's recorded reference reading, drift and steps."""
    m = np.asarray(mono_ns, dtype=np.float64)
    ref_m = float(operator_clock["mono_ref_ns"])
    theta = (float(operator_clock["op_ref_ns"]) - ref_m) + operator_clock["drift_ppm"] * 1e-6 * (m - ref_m)
    for st in operator_clock.get("steps", []):
        theta = theta + np.where(m >= st["mono_ns"], st["delta_ns"], 0.0)
    return theta


def clock_figures(
    t_s: np.ndarray, error_ms: np.ndarray, target_p95_ms: float, *, steady_after_s: float = 15.0,
    step_at_s: float | None = None,
) -> dict[str, Any]:
    """Figures of one run from the error series (time since the probe's start [s], error [ms])."""
    bound = 2.0 * target_p95_ms
    bad = np.flatnonzero(np.abs(error_ms) >= bound)
    converged_after = float(t_s[bad[-1] + 1]) if bad.size and bad[-1] + 1 < t_s.size else (
        float("inf") if bad.size else float(t_s[0])
    )
    steady = t_s >= steady_after_s
    if step_at_s is not None:
        steady &= t_s < step_at_s
    e = error_ms[steady]
    out: dict[str, Any] = {
        "offset_error_ms_mean": float(e.mean()) if e.size else float("nan"),
        "offset_error_ms_p95": float(np.percentile(np.abs(e), 95)) if e.size else float("nan"),
        "offset_error_ms_max": float(np.abs(e).max()) if e.size else float("nan"),
        "converged_after_s": converged_after,
        "target_p95_ms": target_p95_ms,
        "steady_state_from_s": steady_after_s,
        "n_estimates": int(e.size),
    }
    if step_at_s is not None:
        after = t_s >= step_at_s
        ta, ea = t_s[after], error_ms[after]
        b = np.flatnonzero(np.abs(ea) >= bound)
        out["step_at_s"] = step_at_s
        out["reconverged_after_step_s"] = (
            float(ta[b[-1] + 1] - step_at_s) if b.size and b[-1] + 1 < ta.size else (float("inf") if b.size else 0.0)
        )
    return out


# ---------------------------------------------------------------------------------------------- probe
def _probe(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="python -m lab.bench_clock --probe")
    p.add_argument("--connect", action="append", required=True)
    p.add_argument("--duration-s", type=float, required=True)
    p.add_argument("--ping-rate-hz", type=float, default=20.0)
    p.add_argument("--out", required=True)
    p.add_argument("--robot-id", default="icub")
    p.add_argument("--realtime", action="store_true", help="SCHED_FIFO scheduling if permitted")
    p.add_argument("--secure", metavar="DIR", default=None,
                   help="the robot folder written by `teleop certs`: mutual TLS to the emulator, endpoints "
                   "tls/HOST:PORT (default: plain)")
    args = p.parse_args(argv)

    from robot_station.command_link import RobotLink, RobotLinkConfig
    from shared.clock import MonotonicClock
    from shared.keys import Keys
    from shared.transport import TransportConfig, open_session

    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    sys.setswitchinterval(2e-4)
    if args.realtime:
        from shared.realtime import try_realtime

        try_realtime(10)  # before the session opens, so Zenoh's threads inherit it
    clock = MonotonicClock()  # robot clock = the machine's monotonic clock
    rows: list[tuple[int, int, int, bool]] = []
    samples: list[tuple[int, float, int, bool]] = []  # t_robot_ns, offset_ns, round_trip_ns, step

    def on_sample(cs, stepped: bool) -> None:
        samples.append((cs.t_robot_ns, cs.offset_ns, cs.round_trip_ns, stepped))

    transport = TransportConfig(connect=tuple(args.connect))
    if args.secure is not None:
        from shared.secure_transport import SecureDeployment, open_secure_session, secure_transport

        dep = SecureDeployment.load(args.secure)
        session_cm = open_secure_session(dep, secure_transport(dep, transport, side="robot"))
    else:
        session_cm = open_session(transport)
    with session_cm as s:
        with RobotLink(s, Keys(args.robot_id), clock, config=RobotLinkConfig(ping_rate_hz=args.ping_rate_hz),
                       on_clock_sample=on_sample) as link:
            t0 = time.monotonic_ns()
            print("probe: running", flush=True)
            while not stop.is_set() and time.monotonic_ns() - t0 < args.duration_s * 1e9:
                c = link.clock_estimate()
                rows.append((c.t_robot_ns, c.theta_ns, c.theta_std_ns, c.converged))
                stop.wait(0.1)
            stats = link.stats()
    Path(args.out).write_text(json.dumps({"t0_ns": t0, "rows": rows, "samples": samples, "stats": stats}, default=str))
    return 0


# ---------------------------------------------------------------------------------------------- bench
def run_profile(
    profile: str, *, duration_s: float, offset_s: float, drift_ppm: float, ping_rate_hz: float,
    steady_after_s: float, step: tuple[float, float] | None = None, log_dir: Path | None = None, seed: int = 0,
    realtime: bool = True,
) -> dict[str, Any]:
    """Run emulator + operator station + robot probe with ``profile``; return the figures."""
    from lab.process_group import ProcessGroup
    from lab.topology import Loopback, start_station

    if not 0 < ping_rate_hz <= 20.0:
        raise ValueError(f"ping rate {ping_rate_hz} Hz must be in (0, 20]")
    with tempfile.TemporaryDirectory(prefix="bench-clock-") as tmp:
        work = Path(log_dir) / profile if log_dir else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        topo = Loopback.allocate()  # the robot side is a probe that connects to the emulator
        with ProcessGroup(work) as pg:
            em = start_station(pg, "netem", "netem", [*topo.netem_args(profile, robot_side="listen"), "--seed", str(seed),
                                                      "--stats-period-s", "0", "--realtime" if realtime else "--no-realtime"],
                               timeout_s=20.0)  # fmt: skip
            op_args = [*topo.operator_args(), "--clock-offset-s", str(offset_s), "--clock-drift-ppm", str(drift_ppm),
                       "--playout-latency-ms", "900", "--motions", "1", "--stats-json", str(work / "operator.json")]
            if step is not None:
                op_args += ["--clock-step", f"{step[0]}:{step[1]}"]
            if realtime:
                op_args.append("--realtime")
            op = start_station(pg, "operator", "operator_station", op_args, timeout_s=60.0)
            probe = pg.start("probe", "lab.bench_clock", ["--probe", "--connect", topo.robot_ep, "--duration-s", str(duration_s),
                                                             "--ping-rate-hz", str(ping_rate_hz), "--out", str(work / "probe.json"),
                                                             *(["--realtime"] if realtime else [])])
            code = pg.wait_for(probe, duration_s + 30)
            if code != 0:
                raise RuntimeError(f"the robot probe failed ({code}):\n{probe.tail()}")
            op.stop()
            em.stop()
        probe_out = json.loads((work / "probe.json").read_text())
        if not (work / "operator.json").is_file():
            raise RuntimeError(f"the operator station wrote no statistics:\n{op.tail()}")
        op_out = json.loads((work / "operator.json").read_text())
    rows = np.array([r[:3] for r in probe_out["rows"]], dtype=np.float64)
    has = np.array([r[3] or r[2] > 0 for r in probe_out["rows"]])  # an estimate exists (std > 0 once fitted)
    rows = rows[has]
    truth = truth_theta_ns(rows[:, 0], op_out["operator_clock"])
    err_ms = (rows[:, 1] - truth) * 1e-6
    t_s = (rows[:, 0] - probe_out["t0_ns"]) * 1e-9
    step_rel = None
    if step is not None and op_out["operator_clock"]["steps"]:
        step_rel = (op_out["operator_clock"]["steps"][0]["mono_ns"] - probe_out["t0_ns"]) * 1e-9
    fig = clock_figures(t_s, err_ms, PROFILE_TARGETS_P95_MS.get(profile, 10.0), steady_after_s=steady_after_s,
                        step_at_s=step_rel)
    fig.update(
        profile=profile,
        seed=seed,
        realtime=realtime,
        duration_s=duration_s,
        ping_rate_hz=ping_rate_hz,
        first_estimate_after_s=float(t_s[0]) if t_s.size else float("nan"),
        pongs_received=probe_out["stats"]["pongs_received"],
        pings_sent=probe_out["stats"]["pings_sent"],
        steps_detected=probe_out["stats"]["clock_steps_detected"],
        final_theta_std_ms=float(rows[-1, 2] * 1e-6) if rows.size else float("nan"),
        drift_ppm_estimated=probe_out["stats"]["clock"]["drift_ppm"],
    )
    return fig


def main(argv: list[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list and args_list[0] == "--probe":
        return _probe(args_list[1:])
    p = argparse.ArgumentParser(
        prog="teleop bench clock",
        description="Clock synchronisation through the emulator: operator clock offset by +3.2 s and drifting "
        "50 ppm; per profile prints the offset error's mean and p95 [ms] over the steady state and the "
        "convergence time [s]; writes them as JSON. Profiles: paper (forward Normal(750 ms, 100 ms), backward "
        "750 ms), none (loopback, no delay), queueing (750 ms + Exp(20 ms) both ways).",
    )
    p.add_argument("--json", required=True, metavar="PATH", help="write the figures here")
    p.add_argument("--profiles", default="paper,none,queueing", help="comma-separated profiles (default paper,none,queueing)")
    p.add_argument("--duration-s", type=float, default=60.0, help="run time per profile [s] (default 60)")
    p.add_argument("--offset-s", type=float, default=3.2, help="operator clock offset [s] (default 3.2)")
    p.add_argument("--drift-ppm", type=float, default=50.0, help="operator clock drift [ppm] (default 50)")
    p.add_argument("--ping-rate-hz", type=float, default=20.0, help="clock pings per second, at most 20 (default 20)")
    p.add_argument("--steady-after-s", type=float, default=15.0, help="steady state starts here [s] (default 15)")
    p.add_argument("--step", default=None, metavar="AT_S:DELTA_S",
                   help="also step the operator clock by DELTA_S seconds AT_S seconds after its start")
    p.add_argument("--seed", type=int, default=0, help="emulator seed (default 0)")
    p.add_argument("--realtime", action=argparse.BooleanOptionalAction, default=True,
                   help="run the emulator, the operator station and the probe under SCHED_FIFO when permitted "
                   "(default on: on a loaded machine, late timestamps of a starved process bias the offset)")
    p.add_argument("--log-dir", default=None, help="keep the processes' logs here")
    add_floor_arguments(p)
    args = p.parse_args(argv if argv is None else args_list)
    step = tuple(float(x) for x in args.step.split(":")) if args.step else None
    figures: dict[str, Any] = {"offset_s": args.offset_s, "drift_ppm": args.drift_ppm, "profiles": {}}
    try:
        from tqdm import tqdm

        names = [n.strip() for n in args.profiles.split(",") if n.strip()]
        floor = FloorRun(floor_config_from_args(args))
        with floor:
            for name in tqdm(names, desc="profiles", unit="profile", file=sys.stderr):
                fig = run_profile(name, duration_s=args.duration_s, offset_s=args.offset_s, drift_ppm=args.drift_ppm,
                                  ping_rate_hz=args.ping_rate_hz, steady_after_s=args.steady_after_s,
                                  step=step, log_dir=Path(args.log_dir) if args.log_dir else None,  # type: ignore[arg-type]
                                  seed=args.seed, realtime=args.realtime)
                figures["profiles"][_LABEL.get(name, name)] = fig
                line = (f"{_LABEL.get(name, name):<9} offset_error_ms_mean {fig['offset_error_ms_mean']:+.3f}  "
                        f"offset_error_ms_p95 {fig['offset_error_ms_p95']:.3f} (target {fig['target_p95_ms']:g})  "
                        f"converged_after_s {fig['converged_after_s']:.2f}  pongs {fig['pongs_received']}/{fig['pings_sent']}")
                if "reconverged_after_step_s" in fig:
                    line += f"  step detected {fig['steps_detected']}, re-converged {fig['reconverged_after_step_s']:.2f} s"
                tqdm.write(line)
    except (RuntimeError, ValueError) as e:  # ConfigError is a ValueError
        print(f"teleop bench clock: {e}", file=sys.stderr)
        return 1
    figures.update(machine_floor=floor.figures, load_processes=floor.cfg.load_processes)
    print("\n".join(floor_lines(floor.figures)))
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
