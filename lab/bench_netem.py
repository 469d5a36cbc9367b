"""``teleop bench netem``: how faithfully the emulator delivers a profile between two separate processes.

Three processes on loopback: the emulator (``python -m netem --annotate``), an operator-side peer sending
100 Hz commands, and a robot-side peer sending 30 Hz video frames of about 25 KB (real JPEG), both through the
emulator (:mod:`lab.bench_peer`). Both peers stamp send and arrival with the machine's one monotonic clock.

Figures:

- ``release_error_ms_p50`` / ``_p99``: end to end, (arrival - send) - intended delay, over every message of
  both directions (target: p99 at most max(2 ms, the machine floor's sleep-jitter p99 + 1 ms),
  ``release_error_bound_ms``). It includes both Zenoh hops and the release thread's lateness.
- per direction, the delivered one-way delay's mean and standard deviation against the profile's
  (targets: mean within 5 ms and standard deviation within 5 ms; a constant direction within 1 ms plus the
  floor's sleep-jitter p50, ``tolerance_ms``, the fixed part in ``tolerance_fixed_ms``).
- ``machine_floor``: the machine's floor measured before the processes start (:mod:`lab.machine_floor`).
- ``lost_fraction``: messages sent and never delivered (0 without a loss profile).
- ``reordered_adjacent_fraction`` (forward): how often a command arrived before the one sent just before it.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from shared.delay_profiles import ConstantDelay, load_profile, profile_names
from lab.machine_floor import FloorConfig, FloorRun, add_floor_arguments, bound_ms, floor_config_from_args, floor_lines
from lab.process_group import ProcessGroup
from shared.errors import ConfigError
from shared.transport import free_tcp_port

__all__ = ["RELEASE_P99_FIXED_MS", "RELEASE_P99_MARGIN_MS", "run_bench", "summarise", "main"]

#: the fixed bound of the release error's p99 [ms] and the margin over the floor's sleep-jitter p99 [ms]
RELEASE_P99_FIXED_MS = 2.0
RELEASE_P99_MARGIN_MS = 1.0
#: a constant direction's mean within this [ms] plus the floor's sleep-jitter p50; a jittered one within 5 ms
CONSTANT_MEAN_FIXED_MS = 1.0
JITTERED_TOLERANCE_MS = 5.0


def _wait_ready(proc, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if "netem: ready" in proc.tail(200):
            return
        if not proc.running:
            break
        time.sleep(0.05)
    raise RuntimeError(f"the emulator did not start:\n{proc.tail()}")


def _direction_figures(rows: list[list[Any]], sent: int, mean_ms: float, std_ms: float, constant: bool,
                       floor_p50_ms: float | None = None) -> dict[str, Any]:
    a = np.array(rows, dtype=np.float64).reshape(-1, 5)
    originals = a[a[:, 4] == 0] if a.size else a
    delay_ms = (originals[:, 2] - originals[:, 1]) * 1e-6
    unique = len(np.unique(a[:, 0])) if a.size else 0
    fixed_ms = CONSTANT_MEAN_FIXED_MS if constant else JITTERED_TOLERANCE_MS
    tol_ms = fixed_ms + (floor_p50_ms or 0.0) if constant else fixed_ms
    missing = sorted(set(range(sent)) - set(int(x) for x in a[:, 0])) if sent else []
    out: dict[str, Any] = {
        "sent": sent,
        "delivered_unique": int(unique),
        "duplicates_delivered": int(len(a) - unique),
        "lost_fraction": float(1.0 - unique / sent) if sent else float("nan"),
        "delay_ms_mean": float(delay_ms.mean()) if delay_ms.size else float("nan"),
        "delay_ms_std": float(delay_ms.std(ddof=1)) if delay_ms.size > 1 else float("nan"),
        "delay_ms_p50": float(np.median(delay_ms)) if delay_ms.size else float("nan"),
        "profile_delay_ms_mean": mean_ms,
        "profile_delay_ms_std": std_ms,
        "tolerance_ms": tol_ms,
        "tolerance_fixed_ms": fixed_ms,
        "missing_seqs": missing[:20],
    }
    out["mean_error_ms"] = out["delay_ms_mean"] - mean_ms
    out["std_error_ms"] = out["delay_ms_std"] - std_ms
    out["mean_ok"] = bool(abs(out["mean_error_ms"]) <= tol_ms)
    out["std_ok"] = bool(abs(out["std_error_ms"]) <= fixed_ms)
    if a.size:
        order = np.argsort(a[:, 2], kind="stable")
        seq_in_arrival = a[order, 0]
        out["reordered_adjacent_fraction"] = _adjacent_reorder(originals)
        out["arrived_behind_newest_fraction"] = float(
            np.mean(seq_in_arrival[1:] < np.maximum.accumulate(seq_in_arrival)[:-1])
        )
    return out


def _adjacent_reorder(rows: np.ndarray) -> float:
    """Fraction of consecutive pairs (seq i, i+1) where i+1 arrived first."""
    arr = {int(s): t for s, t in zip(rows[:, 0], rows[:, 2])}
    pairs = [(arr[s], arr[s + 1]) for s in arr if s + 1 in arr]
    return float(np.mean([b < a for a, b in pairs])) if pairs else float("nan")


def summarise(profile_name: str, operator_out: dict, robot_out: dict, netem_stats: dict | None,
              floor: dict[str, Any] | None = None) -> dict[str, Any]:
    """The bench figures from the two peers' records (see the module docstring); ``floor`` is the
    ``machine_floor`` block the bounds are judged against (None: the fixed bounds alone)."""
    prof = load_profile(profile_name)
    floor = floor or {}
    p50 = floor.get("sleep_jitter_ms_p50")
    fwd = _direction_figures(
        robot_out["arrivals"], operator_out["sent"], prof.forward.delay.mean_ms, prof.forward.delay.std_ms,
        isinstance(prof.forward.delay, ConstantDelay), p50,
    )
    bwd = _direction_figures(
        operator_out["arrivals"], robot_out["sent"], prof.backward.delay.mean_ms, prof.backward.delay.std_ms,
        isinstance(prof.backward.delay, ConstantDelay), p50,
    )
    rows = np.array(robot_out["arrivals"] + operator_out["arrivals"], dtype=np.float64).reshape(-1, 5)
    rows = rows[rows[:, 3] >= 0]
    err_ms = (rows[:, 2] - rows[:, 1] - rows[:, 3]) * 1e-6
    per_dir = {}
    for name, rec in (("forward", robot_out["arrivals"]), ("backward", operator_out["arrivals"])):
        r = np.array(rec, dtype=np.float64).reshape(-1, 5)
        e = (r[:, 2] - r[:, 1] - r[:, 3]) * 1e-6
        per_dir[name] = {
            "p50": float(np.median(e)) if e.size else float("nan"),
            "p99": float(np.percentile(e, 99)) if e.size else float("nan"),
            "max": float(e.max()) if e.size else float("nan"),
        }
    sent = operator_out["sent"] + robot_out["sent"]
    unique = fwd["delivered_unique"] + bwd["delivered_unique"]
    p99 = float(np.percentile(err_ms, 99))
    bound = bound_ms(RELEASE_P99_FIXED_MS, floor.get("sleep_jitter_ms_p99"), RELEASE_P99_MARGIN_MS)
    out = {
        "profile": profile_name,
        "release_error_ms_p50": float(np.median(err_ms)),
        "release_error_ms_p99": float(np.percentile(err_ms, 99)),
        "release_error_ms_max": float(err_ms.max()),
        "release_error_ms_by_direction": per_dir,
        "release_error_bound_ms": bound,
        "release_error_bound_fixed_ms": RELEASE_P99_FIXED_MS,
        "release_error_p99_ok": bool(p99 <= bound),
        "lost_fraction": float(1.0 - unique / sent),
        "forward": fwd,
        "backward": bwd,
        "command_payload_bytes": operator_out["payload_bytes"],
        "frame_payload_bytes": robot_out["payload_bytes"],
    }
    if netem_stats is not None:
        out["emulator"] = {
            d: {"release_lateness_ms": netem_stats[d]["release_error_ms"], "lost": netem_stats[d]["lost"]}
            for d in ("forward", "backward")
        }
    return out


def run_bench(
    *,
    profile: str = "paper",
    duration_s: float = 30.0,
    command_rate_hz: float = 100.0,
    frame_rate_hz: float = 30.0,
    frame_bytes: int = 25_000,
    seed: int = 0,
    log_dir: Path | None = None,
    realtime: bool = True,
    floor: FloorConfig | None = None,
    spin_ms: float = 0.0,
) -> dict[str, Any]:
    """Run the machine floor (``floor``; default 10 s, no load), then the three processes; return the figures."""
    prof = load_profile(profile)
    max_delay_s = max(
        prof.forward.delay.mean_ms + 6 * prof.forward.delay.std_ms, prof.backward.delay.mean_ms + 6 * prof.backward.delay.std_ms
    ) * 1e-3
    drain_s = max_delay_s + 1.5
    floor_run = FloorRun(floor)
    with floor_run, tempfile.TemporaryDirectory(prefix="bench-netem-") as tmp:
        work = Path(log_dir) if log_dir else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        rt = ["--realtime"] if realtime else ["--no-realtime"]
        ea, eb = f"tcp/127.0.0.1:{free_tcp_port()}", f"tcp/127.0.0.1:{free_tcp_port()}"
        with ProcessGroup(work) as pg:
            em = pg.start(
                "netem",
                "netem",
                ["--operator-listen", ea, "--robot-listen", eb, "--profile", profile, "--seed", str(seed),
                 "--annotate", "--stats-json", str(work / "netem_stats.json"), "--stats-period-s", "0",
                 "--spin-ms", str(spin_ms), *rt],
            )
            _wait_ready(em)
            common = [*rt, "--duration-s", str(duration_s), "--drain-s", f"{drain_s:.2f}", "--warmup-s", "1.5"]
            op = pg.start("operator", "lab.bench_peer",
                          ["--role", "operator", "--connect", ea, "--rate-hz", str(command_rate_hz),
                           "--out", str(work / "operator.json"), *common])
            rb = pg.start("robot", "lab.bench_peer",
                          ["--role", "robot", "--connect", eb, "--rate-hz", str(frame_rate_hz),
                           "--frame-bytes", str(frame_bytes), "--out", str(work / "robot.json"), *common])
            timeout = duration_s + drain_s + 30
            for proc in (op, rb):
                code = pg.wait_for(proc, timeout)
                if code != 0:
                    raise RuntimeError(f"bench peer {proc.name} failed ({code}):\n{proc.tail()}")
            em.stop()
        operator_out = json.loads((work / "operator.json").read_text())
        robot_out = json.loads((work / "robot.json").read_text())
        stats_path = work / "netem_stats.json"
        netem_stats = json.loads(stats_path.read_text()) if stats_path.is_file() else None
    out = summarise(profile, operator_out, robot_out, netem_stats, floor_run.figures)
    out.update(spin_ms=spin_ms, machine_floor=floor_run.figures, load_processes=floor_run.cfg.load_processes, realtime=realtime, duration_s=duration_s, command_rate_hz=command_rate_hz, frame_rate_hz=frame_rate_hz, seed=seed)
    return out


def _print(fig: dict[str, Any]) -> None:
    print(f"profile {fig['profile']}{' (SCHED_FIFO)' if fig['realtime'] else ''}: {fig['duration_s']:g} s, commands {fig['command_rate_hz']:g} Hz "
          f"({fig['command_payload_bytes']} B), frames {fig['frame_rate_hz']:g} Hz ({fig['frame_payload_bytes']} B)")
    for line in floor_lines(fig["machine_floor"]):
        print(line)
    print(f"release_error_ms_p50 {fig['release_error_ms_p50']:.3f}  release_error_ms_p99 {fig['release_error_ms_p99']:.3f}"
          f"  (max {fig['release_error_ms_max']:.3f}; target p99 <= {fig['release_error_bound_ms']:.3f} ms = max(2, "
          f"floor sleep p99 + 1): {'ok' if fig['release_error_p99_ok'] else 'MISSED'})")
    for d in ("forward", "backward"):
        f = fig[d]
        print(f"{d:<8} delay mean {f['delay_ms_mean']:.2f} ms (profile {f['profile_delay_ms_mean']:.2f}, "
              f"{'ok' if f['mean_ok'] else 'MISSED'})  std {f['delay_ms_std']:.2f} ms (profile "
              f"{f['profile_delay_ms_std']:.2f}, {'ok' if f['std_ok'] else 'MISSED'}; tolerance {f['tolerance_ms']:g} ms)  "
              f"lost {f['lost_fraction']:.4f}  adjacent reordered {f.get('reordered_adjacent_fraction', float('nan')):.3f}")
    print(f"lost_fraction {fig['lost_fraction']:.4f}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="teleop bench netem",
        description="Emulator fidelity: 100 Hz commands and 30 Hz 25 KB frames through the emulator between two "
        "separate processes. Prints release error [ms], delivered delay mean/std [ms] per direction against the "
        "profile's, and the lost fraction; writes them as JSON.",
    )
    p.add_argument("--json", required=True, metavar="PATH", help="write the figures here")
    p.add_argument("--profile", default="paper", help=f"profile name or file (default paper); names: {', '.join(profile_names())}")
    p.add_argument("--duration-s", type=float, default=30.0, help="sending time [s] (default 30)")
    p.add_argument("--command-rate-hz", type=float, default=100.0, help="command rate [Hz] (default 100)")
    p.add_argument("--frame-rate-hz", type=float, default=30.0, help="frame rate [Hz] (default 30)")
    p.add_argument("--frame-bytes", type=int, default=25_000, help="JPEG size [bytes] (default 25000)")
    p.add_argument("--seed", type=int, default=0, help="emulator seed (default 0)")
    p.add_argument("--realtime", action=argparse.BooleanOptionalAction, default=True,
                   help="run the emulator and both peers under SCHED_FIFO when permitted (root or CAP_SYS_NICE; "
                   "default on, as the emulator runs by default)")
    p.add_argument("--log-dir", default=None, help="keep the processes' logs and records here")
    p.add_argument("--spin-ms", type=float, default=0.0, metavar="MS",
                   help="the emulator's --spin-ms: yield the processor this long before each release [ms] (default 0)")
    add_floor_arguments(p)
    args = p.parse_args(argv)
    try:
        fig = run_bench(
            profile=args.profile, duration_s=args.duration_s, command_rate_hz=args.command_rate_hz,
            frame_rate_hz=args.frame_rate_hz, frame_bytes=args.frame_bytes, seed=args.seed,
            log_dir=Path(args.log_dir) if args.log_dir else None, realtime=args.realtime,
            floor=floor_config_from_args(args), spin_ms=args.spin_ms,
        )
    except (RuntimeError, ConfigError) as e:
        print(f"teleop bench netem: {e}", file=sys.stderr)
        return 1
    _print(fig)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(fig, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
