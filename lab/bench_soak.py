"""``teleop bench soak``: a long run of the three processes showing memory flat and the robot loop on time.

The robot station (cameras on unless ``--no-cameras``), the emulator (paper profile) and the operator station
(synthetic operator, 100 Hz commands) run for ``--minutes`` on loopback. Every ``sample_s`` the resident memory
(RSS) of each process *and its children* (the robot's render process) is read from ``/proc``; at the end the
robot's loop statistics give the ticks, late ticks and lateness percentiles.

Figures: per process, RSS at the end of the warm-up (the first ``warmup_fraction`` of the run, at most 2 min:
caches, the allocator and Zenoh's buffers fill up there), RSS at the end, ``growth_mb`` (median of the last
minute's samples minus the median of the first minute after the warm-up) and ``slope_mb_per_min`` (least-squares
line through the samples after the warm-up); ``total_growth_mb`` over the three; ``memory_flat`` (total growth
under ``max_growth_mb``, 20 MB by the issue); the robot's ``late_ticks`` fraction and ``tick_lateness_ms``
percentiles (``loop_on_time``: fewer than 1 % late ticks).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from lab.machine_floor import FloorRun, add_floor_arguments, floor_config_from_args, floor_lines
from shared.errors import ConfigError, PrescientError

__all__ = ["SoakConfig", "rss_tree_bytes", "memory_figures", "run_soak", "main"]


@dataclass(frozen=True)
class SoakConfig:
    """Attributes:
    minutes: run length [min].
    sample_s: RSS sampling period [s].
    warmup_fraction: fraction of the run (at most 2 min) before the baseline.
    cameras: render and send the robot's video.
    profile: emulator profile.
    max_growth_mb: the flat-memory criterion [MB].
    realtime_priority: SCHED_FIFO priority of the robot's control loop (1-99, root or CAP_SYS_NICE), None off:
        on a machine shared with other work this is what keeps the loop on time (as on a robot computer).
    """

    minutes: float = 30.0
    sample_s: float = 5.0
    warmup_fraction: float = 0.2
    cameras: bool = True
    profile: str = "paper"
    max_growth_mb: float = 20.0
    realtime_priority: int | None = None

    def __post_init__(self) -> None:
        if not 0.5 <= self.minutes <= 24 * 60:
            raise ConfigError(f"minutes must be in [0.5, 1440], got {self.minutes!r}")
        if not 0.5 <= self.sample_s <= 60:
            raise ConfigError(f"sample_s must be in [0.5, 60] s, got {self.sample_s!r}")
        if not 0.0 <= self.warmup_fraction < 0.9:
            raise ConfigError(f"warmup_fraction must be in [0, 0.9), got {self.warmup_fraction!r}")
        if self.realtime_priority is not None and not 1 <= self.realtime_priority <= 99:
            raise ConfigError(f"realtime_priority must be in [1, 99] or None, got {self.realtime_priority!r}")


def _children(pid: int) -> list[int]:
    out: list[int] = []
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{tid}/children") as f:
                out += [int(x) for x in f.read().split()]
    except OSError:
        pass
    return out


def rss_tree_bytes(pid: int) -> int:
    """Resident memory of ``pid`` and all its descendants [bytes] (Linux ``/proc``; 0 if it is gone)."""
    total, stack, seen = 0, [pid], set()
    while stack:
        p = stack.pop()
        if p in seen:
            continue
        seen.add(p)
        try:
            with open(f"/proc/{p}/status") as f:
                for line in f:
                    if line.startswith("VmRSS:"):
                        total += int(line.split()[1]) * 1024
                        break
        except OSError:
            continue
        stack += _children(p)
    return total


def memory_figures(t_s: np.ndarray, rss_mb: np.ndarray, warmup_s: float) -> dict[str, float]:
    """Growth figures of one RSS series (pure).

    Args:
        t_s: sample times since the start (n,) [s].
        rss_mb: RSS at those times (n,) [MB].
        warmup_s: samples before this are not part of the baseline [s].
    """
    keep = t_s >= warmup_s
    t, r = t_s[keep], rss_mb[keep]
    if t.size < 2:
        raise ConfigError("not enough samples after the warm-up for memory figures")
    first = r[t <= t[0] + 60.0]
    last = r[t >= t[-1] - 60.0]
    slope = float(np.polyfit(t / 60.0, r, 1)[0]) if np.ptp(t) > 0 else 0.0
    return {
        "rss_after_warmup_mb": float(r[0]),
        "rss_end_mb": float(r[-1]),
        "rss_max_mb": float(r.max()),
        "growth_mb": float(np.median(last) - np.median(first)),
        "slope_mb_per_min": slope,
    }


def run_soak(cfg: SoakConfig, out_dir: Path, *, log: Callable[[str], None] = print, progress: bool = True) -> dict[str, Any]:
    """Run the soak (module docstring); returns the figures (also in ``out_dir/soak.json``)."""
    from tqdm import tqdm

    from lab.process_group import ProcessGroup
    from lab.topology import Loopback, start_station

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    topo = Loopback.allocate()
    run_s = cfg.minutes * 60.0
    robot_json, op_json = out_dir / "robot.json", out_dir / "operator.json"
    robot_args = [*topo.robot_args(), "--stats-json", str(robot_json)] + ([] if cfg.cameras else ["--no-cameras"])
    robot_args += ["--realtime-priority", "off" if cfg.realtime_priority is None else str(cfg.realtime_priority)]
    series: dict[str, list[tuple[float, float]]] = {"robot": [], "netem": [], "operator": []}

    with ProcessGroup(out_dir / "logs") as group:
        procs = {"robot": start_station(group, "robot", "robot_station", robot_args, timeout_s=90.0)}
        procs["netem"] = start_station(group, "netem", "netem", [*topo.netem_args(cfg.profile), "--stats-period-s", "0"],
                                       timeout_s=90.0)  # fmt: skip
        procs["operator"] = start_station(group, "operator", "operator_station",
                                          [*topo.operator_args(), "--stats-json", str(op_json)], timeout_s=90.0)  # fmt: skip
        log(f"soak: running {cfg.minutes:g} min ({'with' if cfg.cameras else 'without'} cameras)")
        t0 = time.monotonic()
        bar = tqdm(total=round(run_s), unit="s", desc="soak", disable=not progress, file=sys.stderr, mininterval=2.0)
        try:
            while (el := time.monotonic() - t0) < run_s:
                dead = group.check_alive()
                if dead:
                    raise PrescientError(f"{dead} exited during the soak:\n" + "\n".join(procs[n].tail() for n in dead))
                for name, p in procs.items():
                    series[name].append((el, rss_tree_bytes(p.popen.pid) / 1e6))
                time.sleep(cfg.sample_s)
                bar.n = min(bar.total, round(time.monotonic() - t0))
                bar.refresh()
        finally:
            bar.close()
            codes = group.stop_all()
    warmup_s = min(120.0, cfg.warmup_fraction * run_s)
    mem = {n: memory_figures(np.array([a for a, _ in s]), np.array([b for _, b in s]), warmup_s) for n, s in series.items()}
    robot = json.loads(robot_json.read_text()) if robot_json.exists() else {}
    total_growth = float(sum(m["growth_mb"] for m in mem.values()))
    late = robot.get("late_ticks")
    ticks = robot.get("ticks")
    fig = {
        "config": asdict(cfg),
        "memory": mem,
        "total_growth_mb": total_growth,
        "total_slope_mb_per_min": float(sum(m["slope_mb_per_min"] for m in mem.values())),
        "memory_flat": total_growth < cfg.max_growth_mb,
        "robot_ticks": ticks,
        "robot_late_ticks": late,
        "robot_late_fraction": None if not ticks or late is None else late / ticks,
        "robot_pacing": {k: v for k, v in robot.items() if k not in ("counters", "cameras", "link")},
        "loop_on_time": bool(ticks) and late is not None and late / ticks < 0.01,
        "exit_codes": codes,
        "samples": {n: [[round(a, 2), round(b, 3)] for a, b in s] for n, s in series.items()},
    }
    (out_dir / "soak.json").write_text(json.dumps(fig, indent=2, default=str) + "\n")
    return fig


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="teleop bench soak",
        description="Run robot station, emulator and operator station on loopback for MINUTES and show that memory "
        "stays flat (RSS of each process and its children sampled every SAMPLE seconds [s]; growth [MB] after the "
        "warm-up, slope [MB/min]; flat = total growth under 20 MB) and the robot loop stays on time (late ticks, "
        "lateness percentiles [ms]).",
    )
    p.add_argument("--minutes", type=float, default=30.0, help="run length [min] (default 30)")
    p.add_argument("--sample-s", type=float, default=5.0, help="RSS sampling period [s] (default 5)")
    p.add_argument("--no-cameras", action="store_true", help="run the robot without rendering video")
    p.add_argument("--profile", default="paper", help="emulator profile (default paper)")
    p.add_argument("--realtime-priority", type=int, default=None, metavar="N",
                   help="run the robot's control loop with SCHED_FIFO priority N (1-99; root or CAP_SYS_NICE; default off)")
    p.add_argument("--json", metavar="PATH", default=None, help="write the figures here (JSON)")
    p.add_argument("--work-dir", default="soak", metavar="DIR", help="process logs and statistics (default ./soak)")
    add_floor_arguments(p)
    a = p.parse_args(argv)
    try:
        cfg = SoakConfig(minutes=a.minutes, sample_s=a.sample_s, cameras=not a.no_cameras, profile=a.profile,
                         realtime_priority=a.realtime_priority)
        floor_cfg = floor_config_from_args(a)
        with FloorRun(floor_cfg, log=lambda s: print(s, file=sys.stderr)) as floor:
            fig = run_soak(cfg, Path(a.work_dir), log=lambda s: print(s, file=sys.stderr))
    except PrescientError as e:
        print(f"teleop bench soak: {e}", file=sys.stderr)
        return 1
    fig.update(machine_floor=floor.figures, load_processes=floor_cfg.load_processes)
    (Path(a.work_dir) / "soak.json").write_text(json.dumps(fig, indent=2, default=str) + "\n")
    print("\n".join(floor_lines(floor.figures)))
    if a.json:
        Path(a.json).write_text(json.dumps(fig, indent=2, default=str) + "\n")
    print(json.dumps({k: fig[k] for k in ("total_growth_mb", "total_slope_mb_per_min", "memory_flat", "robot_ticks",
                                          "robot_late_ticks", "loop_on_time")}))  # fmt: skip
    for n, m in fig["memory"].items():
        print(f"{n:>9}: {m['rss_after_warmup_mb']:.1f} -> {m['rss_end_mb']:.1f} MB, growth {m['growth_mb']:+.2f} MB, "
              f"slope {m['slope_mb_per_min']:+.3f} MB/min")  # fmt: skip
    return 0 if fig["memory_flat"] and fig["loop_on_time"] else 1


if __name__ == "__main__":
    sys.exit(main())
