"""Online mode of the compensation experiment: the real processes, Zenoh and the delay emulator.

The robot station (``python -m robot_station``, MuJoCo + PlaCo, the policy under test) and the emulator
(``python -m netem``, the paper's or a Fig. 7 profile) run as separate processes on loopback; the operator
station runs in this process, replaying a :class:`~robot_station.experiments.session.Session` through
:class:`SessionSource`, with its clock offset by ``theta_true`` from the robot's and a fixed playout latency L
announced to the robot. The robot estimates theta itself (clock pings through the emulator) and compensates only
once its estimate has converged and L is announced, so the session starts with a long rest.

What is recorded is the robot's telemetry (received by the operator through the emulator's backward path): per
tick the robot time, the executed reference and the policy's info. It becomes a
:class:`~robot_station.experiments.simulated_link.SimulatedRun` and is scored exactly like the fast mode. The
sync error here is computed from the executed references and L like in the fast mode (not from rendered frames:
the cameras are off to keep the two cores for the control loop).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robot_station.experiments.session import Session
from robot_station.experiments.simulated_link import SimulatedRun
from shared.errors import PrescientError, TransportError

__all__ = ["SessionSource", "OnlineRun", "run_online"]


class SessionSource:
    """An operator input source that replays a session on the operator's clock (``InputSource`` interface).

    Args:
        session: what to play; session time 0 is the operator time given to :meth:`start`.
    """

    channels = None  # set in __init__

    def __init__(self, session: Session) -> None:
        self.session = session
        self.channels = session.channels
        self.t0_ns: int | None = None
        self._done = False

    def start(self, t0_ns: int) -> None:
        self.t0_ns = int(t0_ns)

    def sample(self, t_ns: int) -> np.ndarray | None:
        if self.t0_ns is None:
            return None
        s = (int(t_ns) - self.t0_ns) * 1e-9
        if s > float(self.session.t_s[-1]):
            self._done = True
            return None
        v = self.session.at(np.array([max(s, 0.0)]))[0]
        v.setflags(write=False)
        return v

    @property
    def finished(self) -> bool:
        return self._done

    def close(self) -> None:
        pass


@dataclass(frozen=True)
class OnlineRun:
    """One online run.

    Attributes:
        run: the robot's ticks as received in telemetry, in the fast mode's format.
        n_telemetry: telemetry messages received.
        operator_stats: the operator station's final statistics.
        theta_est_ns: the robot's offset estimate during compensated ticks (median; None if never compensated).
        logs: the processes' log files.
    """

    run: SimulatedRun
    n_telemetry: int
    operator_stats: dict[str, Any]
    theta_est_ns: int | None
    logs: dict[str, str]


def _wait_for_text(path: Path, text: str, timeout_s: float, proc: Any) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        if not proc.running:
            raise TransportError(f"{path.stem} exited before printing {text!r}:\n{proc.tail()}")
        time.sleep(0.1)
    raise TransportError(f"{path.stem} did not print {text!r} within {timeout_s:g} s:\n{proc.tail()}")


def run_online(
    session: Session,
    out_dir: Path,
    *,
    policy: str,
    library_path: Path | None,
    profile: str,
    seed: int,
    theta_true_s: float,
    playout_latency_ms: float,
    robot_id: str = "cmpexp",
    tail_s: float = 4.0,
) -> OnlineRun:
    """Run robot + emulator processes and the operator in this process over ``session``.

    Args:
        session: the operator's stream (starts with a rest long enough for the clock estimate to converge).
        out_dir: where the process logs and statistics go.
        policy: the robot's reference policy (``"prescient"`` or ``"delayed"``).
        library_path: the task library for ``"prescient"``.
        profile: emulator profile name (e.g. ``"paper"``, ``"fig7_rtt_1500ms"``).
        seed: emulator seed.
        theta_true_s: operator clock - robot clock [s] (the operator station's artificial offset).
        playout_latency_ms: L announced by the operator [ms].
        robot_id: the key namespace of this run.
        tail_s: time after the session ends to collect the last telemetry [s].
    """
    from operator_station.station import OperatorStationConfig, run as run_operator
    from shared.process_group import ProcessGroup
    from shared.transport import TransportConfig, free_tcp_port

    out_dir.mkdir(parents=True, exist_ok=True)
    e_op = f"tcp/127.0.0.1:{free_tcp_port()}"
    e_robot = f"tcp/127.0.0.1:{free_tcp_port()}"
    duration_s = float(session.t_s[-1]) + tail_s
    robot_args = ["--listen", e_robot, "--robot-id", robot_id, "--duration-s", f"{duration_s + 15:.1f}", "--no-cameras",
                  "--policy", policy, "--stats-json", str(out_dir / f"robot_{policy}.json")]  # fmt: skip
    if library_path is not None:
        robot_args += ["--library", str(library_path)]
    telemetry: list[tuple[int, np.ndarray, dict[str, Any]]] = []
    lock = threading.Lock()

    def on_telemetry(tel: Any, t_arrival_ns: int) -> None:
        with lock:
            telemetry.append((int(tel.t_robot_ns), np.asarray(tel.reference, dtype=float).copy(), dict(tel.info)))

    with ProcessGroup(out_dir / "logs") as group:
        robot = group.start(f"robot_{policy}", "robot_station", robot_args)
        _wait_for_text(robot.log_path, "running", 90.0, robot)
        em = group.start(f"netem_{policy}", "netem", ["--operator-listen", e_op, "--robot-connect", e_robot, "--robot-id", robot_id,
                                                      "--profile", profile, "--seed", str(seed),
                                                      "--duration-s", f"{duration_s + 15:.1f}"])  # fmt: skip
        _wait_for_text(em.log_path, "netem: ready", 60.0, em)
        source = SessionSource(session)
        cfg = OperatorStationConfig(
            transport=TransportConfig(mode="peer", connect=(e_op,)), robot_id=robot_id, playout_latency_ms=playout_latency_ms,
            clock_offset_s=theta_true_s, warmup_s=1.0,
        )
        try:
            stats = run_operator(cfg, source, duration_s=duration_s, on_telemetry=on_telemetry)
        except PrescientError:
            raise
        logs = {p.name: str(p.log_path) for p in group.processes}
    if source.t0_ns is None:
        raise TransportError("the operator station never started its source")
    with lock:
        items = sorted({t: (t, r, i) for t, r, i in telemetry}.values(), key=lambda x: x[0])
    if not items:
        raise TransportError(f"no telemetry received from the robot; see the logs in {out_dir / 'logs'}")
    t = np.array([x[0] for x in items], dtype=np.int64)
    ex = np.stack([x[1] for x in items])
    info = [x[2] for x in items]
    beta = np.array([float(i.get("blend_weight", 0.0)) for i in info])
    theta_true_ns = int(round(theta_true_s * 1e9))
    lat_ns = int(round(playout_latency_ms * 1e6))
    est = [int(i["t_target_operator_ns"]) - tt - lat_ns for tt, i in zip(t, info)
           if int(i.get("compensated", 0)) and "t_target_operator_ns" in i]  # fmt: skip
    theta_est = int(np.median(est)) if est else None
    run = SimulatedRun(
        t_robot_ns=t, executed=ex, blend_weight=beta, info=info, theta_true_ns=theta_true_ns,
        theta_est_ns=theta_true_ns if theta_est is None else theta_est,
        playout_latency_ns=lat_ns if policy == "prescient" else None, t0_operator_ns=source.t0_ns,
    )
    return OnlineRun(run=run, n_telemetry=len(items), operator_stats=stats, theta_est_ns=theta_est, logs=logs)
