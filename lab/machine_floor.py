"""The machine's timing floor, measured by every bench in the same run, and a reproducible background load.

A bench's timing figures (the emulator's release error, the robot's late ticks, the clock offset error...) can
never be better than what the machine gives a process that only sleeps: on a virtual machine whose host steals
CPU time, a plain ``time.sleep(0.005)`` can wake 3 ms late at p99 and 10 ms at worst. So every bench measures
that floor before its own workload starts and reports it beside its figures as a ``machine_floor`` block:

- ``sleep_jitter_ms_p50`` / ``_p99`` / ``_max``: ``time.sleep(period)`` wake-up lateness (elapsed - period) [ms];
- ``condition_wait_ms_p50`` / ``_p99`` / ``_max``: the same for ``threading.Condition.wait(period)`` timing out
  (how the emulator's release thread and the stations' pacers wait) [ms];
- ``steal_fraction``: share of all CPU time the host stole over the bench's whole run (``steal`` in
  ``/proc/stat``, read before the floor and after the workload; ``None`` where there is no ``/proc/stat``);
- ``load_average``: 1, 5 and 15 min load average at the floor's measurement; ``cpu_model``; ``cpus``;
- ``load_processes``: busy background processes the bench ran (``--load N``), ``floor_s``: the floor's time [s].

A timing target is then judged against ``max(fixed bound, floor + margin)`` (:func:`bound_ms`), and both the
bound used and the figure are reported.

``--load N`` (:class:`BackgroundLoad`) starts N busy processes (a seeded, deterministic integer loop; each
exits when the bench stops it, when its parent is gone or after ``max_s``) to reproduce a noisy machine on a
quiet one. They run from before the floor to the end of the bench, so the floor is measured under the load too.

The pure parts (:func:`jitter_figures`, :func:`parse_proc_stat`, :func:`steal_fraction`, :func:`parse_cpu_model`,
:func:`bound_ms`) take their inputs; the measuring loops take the clock and the sleep as arguments.
"""

from __future__ import annotations

import argparse
import os
import platform
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from shared.errors import ConfigError

__all__ = [
    "MAX_FLOOR_S",
    "SHORT_FLOOR_S",
    "FloorConfig",
    "CpuTimes",
    "jitter_figures",
    "parse_proc_stat",
    "steal_fraction",
    "parse_cpu_model",
    "bound_ms",
    "floor_p99_ms",
    "delay_bound_ms",
    "QUIET_FLOOR_P99_MS",
    "sleep_errors_ms",
    "condition_wait_errors_ms",
    "measure_floor",
    "BackgroundLoad",
    "FloorRun",
    "add_floor_arguments",
    "floor_config_from_args",
    "floor_lines",
    "main",
]

#: the most time the floor may take [s], and its default
MAX_FLOOR_S = 10.0
#: the floor of the benches' short CI forms (``--short``, ``--ci``) [s]
SHORT_FLOOR_S = 2.0


@dataclass(frozen=True)
class FloorConfig:
    """How the floor is measured and what load runs beside the bench.

    Attributes:
        duration_s: total time of the floor's two loops [s], half each, 0 to 10 (0: not measured, the
            figures are ``None``; the fixed bounds then apply alone). Default 10.
        period_s: the requested sleep / wait [s] (default 0.005, 5 ms, the order of the emulator's waits).
        max_samples: at most this many sleeps and as many waits (default 2000).
        load_processes: busy background processes (``--load N``), 0 to 64.
        load_seed: seed of the first busy loop (the i-th uses ``load_seed + i``).
        load_max_s: a busy process exits by itself after this [s] even if nobody stops it.
    """

    duration_s: float = MAX_FLOOR_S
    period_s: float = 0.005
    max_samples: int = 2000
    load_processes: int = 0
    load_seed: int = 0
    load_max_s: float = 6 * 3600.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.duration_s <= MAX_FLOOR_S:
            raise ConfigError(f"the floor's duration must be in [0, {MAX_FLOOR_S:g}] s (--floor-s), got {self.duration_s!r}")
        if not 1e-4 <= self.period_s <= 0.1:
            raise ConfigError(f"the floor's period must be in [0.0001, 0.1] s, got {self.period_s!r}")
        if self.max_samples < 1:
            raise ConfigError(f"max_samples must be at least 1, got {self.max_samples!r}")
        if not 0 <= self.load_processes <= 64:
            raise ConfigError(f"--load must be in [0, 64] busy processes, got {self.load_processes!r}")
        if self.load_max_s <= 0:
            raise ConfigError(f"load_max_s must be > 0 s, got {self.load_max_s!r}")


# ------------------------------------------------------------------------------------------ pure statistics
def jitter_figures(errors_ms: Sequence[float] | np.ndarray, prefix: str) -> dict[str, float | None]:
    """``{prefix}_p50``, ``_p99``, ``_max`` of lateness samples [ms] (linear-interpolated percentiles; ``None``
    for no samples)."""
    e = np.asarray(errors_ms, dtype=np.float64)
    if e.size == 0:
        return {f"{prefix}_p50": None, f"{prefix}_p99": None, f"{prefix}_max": None}
    return {
        f"{prefix}_p50": float(np.percentile(e, 50)),
        f"{prefix}_p99": float(np.percentile(e, 99)),
        f"{prefix}_max": float(e.max()),
    }


@dataclass(frozen=True)
class CpuTimes:
    """The aggregate ``cpu`` line of ``/proc/stat`` [clock ticks]: all time and the time stolen by the host."""

    total: int
    steal: int


def parse_proc_stat(text: str) -> CpuTimes:
    """The aggregate CPU times of a ``/proc/stat`` text: total = user + nice + system + idle + iowait + irq +
    softirq + steal (guest time is already counted in user), steal the 8th field (0 on kernels without it)."""
    for line in text.splitlines():
        fields = line.split()
        if fields and fields[0] == "cpu":
            values = [int(x) for x in fields[1:9]]
            values += [0] * (8 - len(values))
            return CpuTimes(total=sum(values), steal=values[7])
    raise ConfigError("no aggregate 'cpu' line in /proc/stat; run the bench on Linux or without the steal figure")


def steal_fraction(before: CpuTimes, after: CpuTimes) -> float | None:
    """Share of the CPU time between two readings that the host stole (0 to 1; ``None`` if no time passed)."""
    dt = after.total - before.total
    return None if dt <= 0 else max(0.0, (after.steal - before.steal) / dt)


def parse_cpu_model(cpuinfo_text: str) -> str | None:
    """The first ``model name`` of a ``/proc/cpuinfo`` text (``None`` if there is none)."""
    for line in cpuinfo_text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "model name" and value.strip():
            return value.strip()
    return None


def bound_ms(fixed_ms: float, floor_ms: float | None, margin_ms: float) -> float:
    """A timing bound that holds on a slower machine: ``max(fixed_ms, floor_ms + margin_ms)`` [ms]
    (``fixed_ms`` alone when the floor was not measured)."""
    return float(fixed_ms) if floor_ms is None else float(max(fixed_ms, floor_ms + margin_ms))


#: the floor's p99 of the quiet machine the fixed margins of delivered delays were set on [ms]
QUIET_FLOOR_P99_MS = 1.0


def floor_p99_ms(floor: dict[str, Any]) -> float | None:
    """The worse of the floor's two p99 (sleep, condition wait) [ms]; ``None`` if the floor was not measured."""
    vals = [v for v in (floor.get("sleep_jitter_ms_p99"), floor.get("condition_wait_ms_p99")) if v is not None]
    return max(vals) if vals else None


def delay_bound_ms(nominal_ms: float, fixed_margin_ms: float, floor: dict[str, Any], *, wakeups: int = 2) -> float:
    """Upper bound of a delivered delay's median [ms]: the profile's ``nominal_ms`` plus ``fixed_margin_ms`` (the
    hops and the stations' own latency on a quiet machine, whose floor p99 was at most
    :data:`QUIET_FLOOR_P99_MS`), plus, for each of the ``wakeups`` on the path (the emulator's release, the
    receiver's), this machine's floor p99 beyond the quiet one's."""
    p99 = floor_p99_ms(floor)
    excess = 0.0 if p99 is None else max(0.0, p99 - QUIET_FLOOR_P99_MS)
    return float(nominal_ms + fixed_margin_ms + wakeups * excess)


# ------------------------------------------------------------------------------------------ measuring loops
def sleep_errors_ms(
    budget_s: float, period_s: float, max_samples: int, *,
    sleep: Callable[[float], None] = time.sleep, clock: Callable[[], float] = time.perf_counter,
) -> np.ndarray:
    """Lateness of ``sleep(period_s)`` [ms], as many as fit in ``budget_s`` [s] (at most ``max_samples``)."""
    out: list[float] = []
    deadline = clock() + budget_s
    while len(out) < max_samples and clock() < deadline:
        t0 = clock()
        sleep(period_s)
        out.append((clock() - t0 - period_s) * 1e3)
    return np.asarray(out, dtype=np.float64)


def condition_wait_errors_ms(
    budget_s: float, period_s: float, max_samples: int, *,
    condition: threading.Condition | None = None, clock: Callable[[], float] = time.perf_counter,
) -> np.ndarray:
    """Lateness of ``Condition.wait(period_s)`` timing out (nobody notifies) [ms], within ``budget_s`` [s]."""
    cond = condition if condition is not None else threading.Condition()
    out: list[float] = []
    deadline = clock() + budget_s
    with cond:
        while len(out) < max_samples and clock() < deadline:
            t0 = clock()
            cond.wait(period_s)
            out.append((clock() - t0 - period_s) * 1e3)
    return np.asarray(out, dtype=np.float64)


def _read(path: str) -> str | None:
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            return f.read()
    except OSError:
        return None


def _cpu_times() -> CpuTimes | None:
    text = _read("/proc/stat")
    try:
        return parse_proc_stat(text) if text is not None else None
    except (ConfigError, ValueError):
        return None


def measure_floor(cfg: FloorConfig) -> dict[str, Any]:
    """Run the two loops (``cfg.duration_s`` in total) and return the floor's figures (no steal yet)."""
    half = cfg.duration_s / 2.0
    if cfg.duration_s > 0:
        sleeps = sleep_errors_ms(half, cfg.period_s, cfg.max_samples)
        waits = condition_wait_errors_ms(half, cfg.period_s, cfg.max_samples)
    else:
        sleeps = waits = np.empty(0)
    cpuinfo = _read("/proc/cpuinfo")
    model = parse_cpu_model(cpuinfo) if cpuinfo else None
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {
        **jitter_figures(sleeps, "sleep_jitter_ms"),
        **jitter_figures(waits, "condition_wait_ms"),
        "steal_fraction": None,
        "load_average": load,
        "cpu_model": model or platform.processor() or None,
        "cpus": os.cpu_count(),
        "period_ms": cfg.period_s * 1e3,
        "sleeps": int(sleeps.size),
        "condition_waits": int(waits.size),
        "floor_s": cfg.duration_s,
        "load_processes": cfg.load_processes,
    }


def floor_lines(floor: dict[str, Any]) -> list[str]:
    """The two p99 lines every bench prints."""

    def f(x: Any) -> str:
        return "n/a" if x is None else f"{x:.3f}"

    load = f" (--load {floor['load_processes']})" if floor.get("load_processes") else ""
    return [
        f"machine floor: sleep_jitter_ms_p99 {f(floor.get('sleep_jitter_ms_p99'))}  "
        f"(p50 {f(floor.get('sleep_jitter_ms_p50'))}, max {f(floor.get('sleep_jitter_ms_max'))}){load}",
        f"machine floor: condition_wait_ms_p99 {f(floor.get('condition_wait_ms_p99'))}  "
        f"(p50 {f(floor.get('condition_wait_ms_p50'))}, max {f(floor.get('condition_wait_ms_max'))})",
    ]


# ------------------------------------------------------------------------------------------ background load
def _busy(seed: int, max_s: float) -> int:
    """A deterministic busy loop (64-bit xorshift from ``seed``) until stopped, orphaned or ``max_s`` passed."""
    parent = os.getppid()
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    x = (seed * 0x9E3779B97F4A7C15 + 1) & 0xFFFFFFFFFFFFFFFF
    mask = 0xFFFFFFFFFFFFFFFF
    deadline = time.monotonic() + max_s
    while not stop.is_set() and time.monotonic() < deadline and os.getppid() == parent:
        for _ in range(20_000):
            x ^= (x << 13) & mask
            x ^= x >> 7
            x ^= (x << 17) & mask
    return 0


class BackgroundLoad:
    """``n`` busy processes (``python -m lab.machine_floor --busy``), stopped by :meth:`stop` (also on
    Ctrl-C, through the context manager)."""

    def __init__(self, n: int, *, seed: int = 0, max_s: float = 6 * 3600.0) -> None:
        self.n, self.seed, self.max_s = n, seed, max_s
        self.procs: list[subprocess.Popen[bytes]] = []

    def start(self) -> "BackgroundLoad":
        for i in range(self.n):
            self.procs.append(subprocess.Popen(
                [sys.executable, "-m", "lab.machine_floor", "--busy", "--seed", str(self.seed + i),
                 "--max-s", f"{self.max_s:g}"],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            ))  # fmt: skip
        return self

    def stop(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        self.procs.clear()

    def __enter__(self) -> "BackgroundLoad":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


class FloorRun:
    """The floor around a bench's run: start the load, read ``/proc/stat``, measure the floor (printing its two
    p99 lines through ``log``), then the bench runs inside the ``with``; on leaving, stop the load and take the
    steal over the whole run. :attr:`figures` is the ``machine_floor`` block."""

    def __init__(self, cfg: FloorConfig | None = None, *, log: Callable[[str], None] | None = None) -> None:
        self.cfg = cfg if cfg is not None else FloorConfig()
        self.log = log if log is not None else (lambda s: print(s, file=sys.stderr, flush=True))
        self.figures: dict[str, Any] = {}
        self._load = BackgroundLoad(self.cfg.load_processes, seed=self.cfg.load_seed, max_s=self.cfg.load_max_s)
        self._before: CpuTimes | None = None

    def __enter__(self) -> "FloorRun":
        self._load.start()
        try:
            self._before = _cpu_times()
            self.figures = measure_floor(self.cfg)
            for line in floor_lines(self.figures):
                self.log(line)
        except BaseException:
            self._load.stop()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self._load.stop()
        after = _cpu_times()
        if self._before is not None and after is not None:
            self.figures["steal_fraction"] = steal_fraction(self._before, after)


# ------------------------------------------------------------------------------------------ command line
def add_floor_arguments(p: argparse.ArgumentParser, *, load: bool = True, short_flag: str | None = None) -> None:
    """``--floor-s`` (and ``--load N`` when ``load``) on a bench's parser. With ``short_flag`` (e.g. ``--short``)
    the option defaults to None: resolve it with :func:`resolve_floor_s`."""
    default = f"{MAX_FLOOR_S:g}" + (f", {SHORT_FLOOR_S:g} with {short_flag}" if short_flag else "")
    p.add_argument("--floor-s", type=float, default=None if short_flag else MAX_FLOOR_S, metavar="S",
                   help=f"time [s] spent measuring the machine's floor before the bench (sleep and condition-wait "
                   f"lateness of 5 ms waits, half each; 0 to {MAX_FLOOR_S:g}, default {default}; "
                   f"0 skips it and the fixed bounds apply alone)")  # fmt: skip
    if load:
        p.add_argument("--load", type=int, default=0, metavar="N",
                       help="run N busy background processes (seeded, deterministic, stopped at the end) from "
                       "before the floor to the end of the bench, to reproduce a noisy machine (default 0)")


def floor_config_from_args(a: argparse.Namespace, *, short: bool = False) -> FloorConfig:
    """The :class:`FloorConfig` of parsed ``--floor-s`` / ``--load`` options (``--floor-s`` left unset:
    :data:`SHORT_FLOOR_S` for a bench's short form, else :data:`MAX_FLOOR_S`)."""
    floor_s = a.floor_s if a.floor_s is not None else (SHORT_FLOOR_S if short else MAX_FLOOR_S)
    return FloorConfig(duration_s=floor_s, load_processes=getattr(a, "load", 0))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m lab.machine_floor",
        description="Measure the machine's timing floor (sleep and Condition.wait lateness of 5 ms waits [ms], "
        "steal fraction, load average) and print it as JSON; --busy is one background load process.",
    )
    p.add_argument("--busy", action="store_true", help="be one busy background process (used by --load)")
    p.add_argument("--seed", type=int, default=0, help="seed of the busy loop")
    p.add_argument("--max-s", type=float, default=6 * 3600.0, help="a busy process exits after this [s]")
    add_floor_arguments(p)
    a = p.parse_args(argv)
    if a.busy:
        return _busy(a.seed, a.max_s)
    import json

    with FloorRun(floor_config_from_args(a)) as run:
        pass
    print(json.dumps(run.figures, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
