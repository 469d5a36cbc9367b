"""Input-to-command latency of the browser input: a console WebSocket message's arrival at the operator station to
the first command built from it being published.

:func:`measure_browser_input` runs the real pieces on loopback: the operator station's loop
(:func:`operator_station.station.run`, its own Zenoh session listening on a free loopback port; no robot is needed
to publish), the ``browser`` source and the console's server (:class:`operator_station.console.server.ConsoleServer`:
token, Origin, WebSocket), and a WebSocket client in its own process (as a browser is; :func:`client_main`) that
sends pointer input like the console page (a hand target moving on a circle) at ``message_rate_hz``. The arrival time is stamped by the server when it receives a message
(the source keeps it with the command built from it); the publication time is taken when the station's
``on_command`` hook runs, i.e. after ``send_command`` returned from the Zenoh put. Each input sample counts once,
at the first command built from it (:func:`first_use_latencies_ms`); samples replaced by a newer one before any
tick used them (two messages within one 10 ms period) are counted as ``superseded``.

Figure: ``input_to_command_ms_p99`` (target < 20 ms: at most one 10 ms command period of waiting plus the
station's work), with p50, max and the counts. Both times come from the same monotonic clock.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
import time
from typing import Any, Iterable

import numpy as np

__all__ = ["TARGET_P99_MS", "first_use_latencies_ms", "measure_browser_input"]

#: the issue's target for ``input_to_command_ms_p99`` [ms]
TARGET_P99_MS = 20.0


def first_use_latencies_ms(uses: Iterable[tuple[int, int, int]]) -> np.ndarray:
    """Latency of each input sample at its first use.

    Args:
        uses: one ``(seq, t_arrival_ns, t_published_ns)`` per command published, in publication order: the
            input sample (by sequence number) the command was built from, when that sample arrived, when the
            command was published [ns, one monotonic clock].

    Returns:
        ``t_published - t_arrival`` [ms] of the first command of each sample, in order of first use, shape (n,).
    """
    seen: set[int] = set()
    out = []
    for seq, t_arrival_ns, t_published_ns in uses:
        if seq not in seen:
            seen.add(seq)
            out.append((t_published_ns - t_arrival_ns) * 1e-6)
    return np.asarray(out, dtype=np.float64)


def client_main(url: str, origin: str, rate_hz: float, duration_s: float) -> int:
    """The page's stand-in, in its own process as a browser is: pointer input (a right-hand target on a 3 cm
    circle) at ``rate_hz`` for ``duration_s``; prints the number of messages sent."""
    from websockets.sync.client import connect
    from websockets.typing import Origin

    from operator_station.inputs.browser_pose import BrowserPoseMapper

    m = BrowserPoseMapper()
    period_s, seq = 1.0 / rate_hz, 0
    with connect(url, origin=Origin(origin), proxy=None, open_timeout=10, compression=None) as ws:
        json.loads(ws.recv(timeout=10))  # hello
        t_next = t_start = time.monotonic()
        while time.monotonic() - t_start < duration_s:
            seq += 1
            a = 2 * math.pi * 0.5 * seq * period_s
            r = (m.rest_r_hand + 0.03 * np.array([math.cos(a), math.sin(a), 0.0])).round(5).tolist()
            ws.send(json.dumps({"type": "input", "seq": seq, "source": "pointer", "l_hand": m.rest_l_hand.tolist(),
                                "r_hand": r, "waist_dz_m": 0.0, "torso_pitch_rad": 0.0}))  # fmt: skip
            t_next += period_s
            time.sleep(max(0.0, t_next - time.monotonic()))
    print(seq, flush=True)
    return 0


def measure_browser_input(*, duration_s: float = 10.0, message_rate_hz: float = 60.0,
                          command_rate_hz: float = 100.0, realtime: bool = False) -> dict[str, Any]:  # fmt: skip
    """Measure the browser input's input-to-command latency (module docstring) for ``duration_s`` [s].

    Args:
        duration_s: how long input is sent [s].
        message_rate_hz: the client's message rate [Hz] (60: its phase sweeps the 100 Hz ticks).
        command_rate_hz: the station's command rate [Hz].
        realtime: run the station's threads (loop, WebSocket server, Zenoh) with SCHED_FIFO where permitted, as
            ``teleop operator --realtime`` does (``realtime`` in the result says whether it was granted).

    Returns:
        ``input_kind`` ("browser"), ``input_to_command_ms_p50`` / ``_p99`` / ``_max`` [ms], ``samples`` (input
        samples used), ``superseded``, ``messages_sent``, ``commands_sent``, ``target_p99_ms``, ``met``, the
        station loop's ``tick_lateness_ms`` (p50, p99, max) and ``ticks_missed`` (what a loaded machine adds),
        ``realtime``, and the load average when it ran (``load_avg_1min``).
    """
    from operator_station.console.security import ConsoleSecurity
    from operator_station.console.server import ConsoleServer
    from operator_station.console.state import ConsoleState
    from operator_station.inputs.browser import BrowserInput
    from operator_station.station import OperatorStationConfig, run
    from shared.messages import Command
    from shared.realtime import try_realtime
    from shared.transport import TransportConfig, free_tcp_port

    source = BrowserInput()
    uses: list[tuple[int, int, int]] = []

    def on_command(_cmd: Command) -> None:
        t = time.monotonic_ns()
        held = source.last_sampled()
        if held is not None:
            uses.append((held.seq, held.t_arrival_ns, t))

    cfg = OperatorStationConfig(transport=TransportConfig(listen=(f"tcp/127.0.0.1:{free_tcp_port()}",)),
                                robot_id="bench_input", command_rate_hz=command_rate_hz, warmup_s=0.2,
                                robot_wait_s=0.0)  # fmt: skip
    stop = threading.Event()
    saved_switch = sys.getswitchinterval()
    sys.setswitchinterval(2e-4)  # as `teleop operator` runs (operator_station.cli)
    granted = try_realtime(10) if realtime else False  # threads started from here on inherit it
    try:
        with ConsoleServer(ConsoleSecurity(), status=ConsoleState(source=source).status, on_estop=lambda e: None,
                           source=source) as server:  # fmt: skip
            station_stats: dict[str, Any] = {}
            station = threading.Thread(target=lambda: station_stats.update(run(cfg, source, stop=stop, on_command=on_command)),
                                       daemon=True)  # fmt: skip
            station.start()
            client = subprocess.run(
                [sys.executable, "-m", "lab.bench_input_browser", f"ws://127.0.0.1:{server.port}/ws?token={server.security.token}",
                 f"http://127.0.0.1:{server.port}", str(message_rate_hz), str(duration_s)],
                capture_output=True, text=True, timeout=duration_s + 60)  # fmt: skip
            stop.set()
            station.join(timeout=20)
    finally:
        sys.setswitchinterval(saved_switch)
        if granted:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    if client.returncode != 0:
        raise RuntimeError(f"the input client failed: {client.stderr[-2000:]}")
    sent = [int(client.stdout.split()[-1])]
    lat = first_use_latencies_ms(uses)
    if lat.size == 0:
        raise RuntimeError("no command was built from browser input: is the loopback WebSocket blocked?")
    p99 = float(np.percentile(lat, 99))
    return {
        "input_kind": "browser",
        "input_to_command_ms_p50": float(np.median(lat)),
        "input_to_command_ms_p99": p99,
        "input_to_command_ms_max": float(lat.max()),
        "samples": int(lat.size),
        "superseded": int(source.stats().get("accepted", 0) - lat.size),
        "messages_sent": int(sent[0]),
        "commands_sent": int(station_stats.get("commands_sent", len(uses))),
        "refused": {k: v for k, v in source.stats().items() if k.startswith("refused_")},
        "tick_lateness_ms": station_stats.get("tick_lateness_ms"),
        "ticks_missed": station_stats.get("ticks_missed"),
        "realtime": granted,
        "target_p99_ms": TARGET_P99_MS,
        "met": p99 < TARGET_P99_MS,
        "load_avg_1min": os.getloadavg()[0],
    }


if __name__ == "__main__":
    # the client process: URL ORIGIN RATE_HZ DURATION_S (started by measure_browser_input)
    raise SystemExit(client_main(sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])))
