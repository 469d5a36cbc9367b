"""``teleop bench input --json PATH``: input-to-command latency of the live operator inputs.

For each input kind, the operator station (:func:`operator_station.station.run`, its real 100 Hz loop and a real
Zenoh session on loopback; no robot is needed to publish) runs with a live source fed as in use: ``mvn`` a
simulated suit in its own process sending MXTP02 datagrams over UDP at 60 Hz (:mod:`lab.mvn_send`), ``bvh`` a
BVH file played at
60 Hz. The latency of a sample is the time from its arrival at the station (the datagram returned by the
socket, the frame handed over by the player; :class:`operator_station.inputs.live.SampleUse`) to the
publication of the first command built from it (``on_command``, right after the link's ``put``); it includes
the wait for the next command tick (up to 10 ms at 100 Hz), the mapping and the retargeting.

Figures per kind: ``input_to_command_ms_p50`` / ``_p99`` / ``_max`` [ms], samples measured, accepted and
rejected, and whether the p99 meets the target (20 ms; on a slow machine ``max(20, floor p99 + 10)``, see
:func:`lab.machine_floor.bound_ms`); a ``machine_floor`` block as in every bench.

**Adding a kind** (the browser console's WebSocket input): register one function returning a context manager
that yields a fed :class:`~operator_station.inputs.live.LiveSource`::

    @register_input_bench("browser")
    @contextmanager
    def _browser(duration_s: float) -> Iterator[LiveSource]: ...
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, ContextManager, Iterator

import numpy as np

from lab.machine_floor import FloorRun, add_floor_arguments, bound_ms, floor_config_from_args, floor_lines, floor_p99_ms
from operator_station.inputs.live import LiveSource
from shared.errors import ConfigError

__all__ = ["INPUT_BENCH_KINDS", "TARGET_P99_MS", "register_input_bench", "latency_figures", "bench_kind", "main"]

#: the issue's target for the p99 input-to-command latency [ms]
TARGET_P99_MS = 20.0
#: kind -> function(duration_s) -> context manager yielding a fed live source
INPUT_BENCH_KINDS: dict[str, Callable[[float], ContextManager[LiveSource]]] = {}


def register_input_bench(name: str) -> Callable[[Callable[[float], ContextManager[LiveSource]]], Callable[[float], ContextManager[LiveSource]]]:
    """Decorator registering how to feed the input kind ``name`` for this bench."""

    def deco(fn: Callable[[float], ContextManager[LiveSource]]) -> Callable[[float], ContextManager[LiveSource]]:
        if name in INPUT_BENCH_KINDS:
            raise ConfigError(f"input bench kind {name!r} is already registered")
        INPUT_BENCH_KINDS[name] = fn
        return fn

    return deco


@register_input_bench("mvn")
@contextmanager
def _mvn(duration_s: float) -> Iterator[LiveSource]:
    """An MVN source on a free loopback port, fed at 60 Hz by the simulated suit in its own process (a suit's
    sender is another program: it must not share this process's interpreter)."""
    from operator_station.humans import generate_dataset
    from operator_station.inputs.mvn import MvnSource
    from shared.dataset import save_dataset

    with tempfile.TemporaryDirectory() as d:
        save_dataset(generate_dataset("multiple-tasks", 0, tasks=("BottleTable",)), d)
        src = MvnSource(0)
        sender = subprocess.Popen([sys.executable, "-m", "lab.cli", "tools", "mvn-send", d, "--port", str(src.port),
                                   "--split", "test", "--limit", "1", "--loop", "--duration-s", f"{duration_s + 60:g}"],
                                  stdout=subprocess.DEVNULL)  # fmt: skip
        try:
            src.start(0)
            t_end = time.monotonic() + 60.0
            while src.stats()["accepted"] == 0 and sender.poll() is None and time.monotonic() < t_end:
                time.sleep(0.05)
            if src.stats()["accepted"] == 0:
                raise ConfigError("the simulated MVN sender sent nothing within 60 s (see `teleop tools mvn-send --help`)")
            yield src
        finally:
            sender.terminate()
            sender.wait(5.0)
            src.close()


def _bvh_text(n_frames: int, frame_time_s: float) -> str:
    """A BVH file in MVN export names (cm, Y up, facing +Z, arms hanging at rest): both elbows flexing at 0.5 Hz."""
    arm = lambda side, x: (f"JOINT {side}Shoulder {{ OFFSET {x} 0 0 CHANNELS 3 Zrotation Xrotation Yrotation "  # noqa: E731
                           f"JOINT {side}Elbow {{ OFFSET 0 -30 0 CHANNELS 3 Zrotation Xrotation Yrotation "
                           f"JOINT {side}Wrist {{ OFFSET 0 -25 0 CHANNELS 3 Zrotation Xrotation Yrotation "
                           "End Site { OFFSET 0 -10 0 } } } }")  # fmt: skip
    leg = lambda side, x: (f"JOINT {side}Hip {{ OFFSET {x} 0 0 CHANNELS 3 Zrotation Xrotation Yrotation "  # noqa: E731
                           f"JOINT {side}Knee {{ OFFSET 0 -45 0 CHANNELS 3 Zrotation Xrotation Yrotation "
                           f"JOINT {side}Ankle {{ OFFSET 0 -45 0 CHANNELS 3 Zrotation Xrotation Yrotation "
                           "End Site { OFFSET 0 -8 0 } } } }")  # fmt: skip
    head = ("JOINT Neck { OFFSET 0 10 0 CHANNELS 3 Zrotation Xrotation Yrotation JOINT Head { OFFSET 0 10 0 "
            "CHANNELS 3 Zrotation Xrotation Yrotation End Site { OFFSET 0 15 0 } } }")  # fmt: skip
    hier = (f"HIERARCHY\nROOT Hips {{ OFFSET 0 0 0 CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
            f"Yrotation JOINT Chest4 {{ OFFSET 0 50 0 CHANNELS 3 Zrotation Xrotation Yrotation {head} "
            f"{arm('Left', 20)} {arm('Right', -20)} }} {leg('Left', 10)} {leg('Right', -10)} }}\n")  # fmt: skip
    rows = []
    for k in range(n_frames):
        flex = -20.0 - 40.0 * (1 - np.cos(2 * np.pi * 0.5 * k * frame_time_s))  # elbow flexion [deg], forward
        vals = [0.0, 98.0, 0.0] + [0.0] * 3 + [0.0] * 9 + [0.0] * 3 + [0.0, flex, 0.0] + [0.0] * 3
        vals += [0.0] * 3 + [0.0, flex, 0.0] + [0.0] * 3 + [0.0] * 18
        rows.append(" ".join(f"{x:.4f}" for x in vals))
    return hier + f"MOTION\nFrames: {n_frames}\nFrame Time: {frame_time_s:.6f}\n" + "\n".join(rows) + "\n"


@register_input_bench("bvh")
@contextmanager
def _bvh(duration_s: float) -> Iterator[LiveSource]:
    """A BVH file of 10 s at 60 Hz, played in a loop."""
    from operator_station.inputs.bvh_source import BvhSource

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "bench.bvh"
        path.write_text(_bvh_text(600, 1.0 / 60.0))
        src = BvhSource(path, loop=True)
        try:
            yield src
        finally:
            src.close()


def latency_figures(latencies_ms: np.ndarray) -> dict[str, float | int | None]:
    """p50, p99, max [ms] and count of the input-to-command latencies (None without samples)."""
    a = np.asarray(latencies_ms, dtype=np.float64)
    if a.size == 0:
        return {"input_to_command_ms_p50": None, "input_to_command_ms_p99": None, "input_to_command_ms_max": None,
                "n_samples": 0}  # fmt: skip
    return {"input_to_command_ms_p50": round(float(np.median(a)), 3),
            "input_to_command_ms_p99": round(float(np.percentile(a, 99)), 3),
            "input_to_command_ms_max": round(float(a.max()), 3), "n_samples": int(a.size)}  # fmt: skip


def _browser_kind(duration_s: float) -> dict[str, Any]:
    from lab.bench_input_browser import measure_browser_input

    r = measure_browser_input(duration_s=duration_s)
    fig = {k: round(float(r[k]), 3) for k in ("input_to_command_ms_p50", "input_to_command_ms_p99", "input_to_command_ms_max")}
    fig.update(n_samples=r["samples"], samples_accepted=r["samples"] + r["superseded"],
               samples_rejected=sum(r["refused"].values()), commands_sent=r["commands_sent"],
               tick_lateness_ms_p99=round(float((r["tick_lateness_ms"] or {}).get("p99", float("nan"))), 3))  # fmt: skip
    return fig


#: input kinds measured end to end by a function of their own (duration [s] -> figures) instead of a registered
#: source: the browser's input is turned into commands in its WebSocket thread, so its bench drives a real
#: client over loopback (lab.bench_input_browser)
WHOLE_BENCH_KINDS: dict[str, Callable[[float], dict[str, Any]]] = {"browser": _browser_kind}


def all_kinds() -> tuple[str, ...]:
    return (*INPUT_BENCH_KINDS, *WHOLE_BENCH_KINDS)


def bench_kind(kind: str, duration_s: float) -> dict[str, Any]:
    """Run the station for ``duration_s`` [s] on the input ``kind``; its figures (without the target verdict)."""
    from operator_station.station import OperatorStationConfig, run
    from shared.transport import TransportConfig

    if kind in WHOLE_BENCH_KINDS:
        return WHOLE_BENCH_KINDS[kind](duration_s)
    if kind not in INPUT_BENCH_KINDS:
        raise ConfigError(f"unknown input kind {kind!r}; valid: {', '.join(all_kinds())}")
    lat_ms: list[float] = []
    cfg = OperatorStationConfig(transport=TransportConfig(mode="peer"), robot_id="benchinput", robot_wait_s=0.0,
                                warmup_s=0.2)  # fmt: skip
    with INPUT_BENCH_KINDS[kind](duration_s) as src:

        def on_command(_cmd: Any) -> None:
            t_pub = time.monotonic_ns()
            use = src.last_use()
            if use is not None and use.first_use:
                lat_ms.append((t_pub - use.t_arrival_ns) * 1e-6)

        stats = run(cfg, src, duration_s=duration_s, on_command=on_command)
        counts = src.stats()
    fig = latency_figures(np.asarray(lat_ms))
    fig.update(samples_accepted=counts["accepted"], samples_rejected=counts["rejected"],
               commands_sent=stats["commands_sent"], tick_lateness_ms_p99=round(stats["tick_lateness_ms"]["p99"], 3))  # fmt: skip
    return fig


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="teleop bench input",
        description="Input-to-command latency [ms] of the live operator inputs: from a sample's arrival at the "
        "operator station (MVN datagram, BVH frame, console WebSocket message) to the publication of the first command built from it, per "
        f"input kind, with the machine's floor; target p99 < {TARGET_P99_MS:g} ms.",
    )
    ap.add_argument("--json", required=True, metavar="PATH", help="write the figures here")
    ap.add_argument("--kinds", default=",".join(all_kinds()),
                    help=f"comma-separated input kinds (default {','.join(all_kinds())})")
    ap.add_argument("--duration-s", type=float, default=20.0, help="station run per kind [s] (default 20)")
    add_floor_arguments(ap)
    args = ap.parse_args(argv)
    kinds = [k for k in args.kinds.split(",") if k]
    unknown = [k for k in kinds if k not in all_kinds()]
    if unknown or not 1.0 <= args.duration_s <= 3600.0:
        print(f"teleop bench input: unknown kinds {unknown} (valid: {', '.join(all_kinds())}) or --duration-s "
              "outside [1, 3600] s", file=sys.stderr)  # fmt: skip
        return 2
    sys.setswitchinterval(2e-4)  # as teleop operator sets it (pongs and receivers beside the command loop)
    out: dict[str, Any] = {"kinds": {}, "input_to_command_ms_p99": {}, "target_ms": TARGET_P99_MS,
                           "duration_s": args.duration_s}  # fmt: skip
    with FloorRun(floor_config_from_args(args)) as floor:
        for kind in kinds:
            out["kinds"][kind] = bench_kind(kind, args.duration_s)
    bound = bound_ms(TARGET_P99_MS, floor_p99_ms(floor.figures), 10.0)
    for kind, fig in out["kinds"].items():
        p99 = fig["input_to_command_ms_p99"]
        fig.update(bound_ms=bound, met=p99 is not None and p99 < bound)
        out["input_to_command_ms_p99"][kind] = p99
        print(f"{kind}: input_to_command_ms_p99 {p99} (p50 {fig['input_to_command_ms_p50']}, max "
              f"{fig['input_to_command_ms_max']}, n {fig['n_samples']}) bound {bound:g} ms: "
              f"{'met' if fig['met'] else 'MISSED'}")  # fmt: skip
    out.update(machine_floor=floor.figures, load_processes=floor.cfg.load_processes)
    print("\n".join(floor_lines(floor.figures)))
    Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    return 0 if all(f["met"] for f in out["kinds"].values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
