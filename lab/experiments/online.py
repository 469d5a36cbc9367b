"""Online mode of the compensation experiment: the real processes, Zenoh and the delay emulator.

The robot station (``python -m robot_station``, MuJoCo + PlaCo, the policy under test) and the emulator
(``python -m netem``, the paper's or a Fig. 7 profile) run as separate processes on loopback; the operator
station runs in this process, replaying a :class:`~lab.experiments.session.Session` through
:class:`SessionSource`, with its clock offset by ``theta_true`` from the robot's and a fixed playout latency L
announced to the robot. The robot estimates theta itself (clock pings through the emulator) and compensates only
once its estimate has converged and L is announced, so the session starts with a long rest.

What is scored is the robot's own session recording (``--record-session``: every control tick with the robot
time, the executed reference and the policy's info; the operator-side telemetry, which crosses the emulator's
backward path, is the fallback when the recording is unreadable). It becomes a
:class:`~lab.experiments.simulated_link.SimulatedRun` and is scored exactly like the fast mode. The
recording also holds every command as the robot received it (sequence, operator stamp, arrival time on the robot
clock): :class:`ReceivedCommands`, from which :meth:`ReceivedCommands.forward_delays_s` gives the forward delays the
emulator actually applied, so the fast mode can be replayed on exactly the online run's inputs
(:func:`lab.experiments.simulated_link.simulate_policy`). The sync error here is computed from the
executed references and L like in the fast mode (not from rendered frames: the cameras are off to keep the two
cores for the control loop).
"""

from __future__ import annotations

import threading
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lab.experiments.session import Session
from lab.experiments.simulated_link import SimulatedRun
from operator_station.inputs.base import InputSource
from shared.errors import PrescientError, TransportError

__all__ = ["SessionSource", "ReceivedCommands", "OnlineRun", "read_robot_recording", "run_online", "write_session_plan"]


class SessionSource(InputSource):
    """An operator input source that replays a session on the operator's clock.

    Args:
        session: what to play; session time 0 is the operator time given to :meth:`start`.
    """

    def __init__(self, session: Session) -> None:
        self.session = session
        self.channels = tuple(session.channels)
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
class ReceivedCommands:
    """The commands as the robot station received them, one per sequence number, in sequence order.

    Attributes:
        seq: operator sequence numbers, shape (n,), increasing.
        t_operator_ns: operator stamps (operator clock), shape (n,) [ns].
        t_arrival_ns: arrival times (robot clock), shape (n,) [ns].
        values: the commands, shape (n, C).
    """

    seq: np.ndarray
    t_operator_ns: np.ndarray
    t_arrival_ns: np.ndarray
    values: np.ndarray

    def forward_delays_s(self, theta_true_ns: int) -> np.ndarray:
        """The one-way delay each command had, shape (n,) [s]: arrival (robot clock) + theta_true - stamp
        (operator clock = robot clock + theta_true). It includes the emulator's release error, the two Zenoh hops
        and the robot's receive path (polled once a tick), i.e. everything the fast mode's drawn delay stands for."""
        return (self.t_arrival_ns + int(theta_true_ns) - self.t_operator_ns) * 1e-9


def read_robot_recording(path: Path) -> tuple[list[tuple[int, np.ndarray, dict[str, Any]]], ReceivedCommands | None]:
    """The ticks (robot time [ns], executed reference (C,), info) and the received commands of a robot station
    recording (:mod:`robot_station.recorder`); duplicates (same sequence number) keep their first arrival."""
    from shared.session_recorder import read_session

    rec = read_session(path, with_frames=False)
    ticks = [(int(m["t_robot_ns"]), np.asarray(m["reference"], dtype=float), dict(m.get("info") or {}))
             for m in rec.topic("/telemetry")]  # fmt: skip
    first: dict[int, dict[str, Any]] = {}
    for m in rec.topic("/command"):
        q = int(m["seq"])
        if q not in first or int(m["t_arrival_ns"]) < int(first[q]["t_arrival_ns"]):
            first[q] = m
    if not first:
        return ticks, None
    seqs = sorted(first)
    cmds = ReceivedCommands(
        seq=np.array(seqs, dtype=np.int64),
        t_operator_ns=np.array([int(first[q]["t_operator_ns"]) for q in seqs], dtype=np.int64),
        t_arrival_ns=np.array([int(first[q]["t_arrival_ns"]) for q in seqs], dtype=np.int64),
        values=np.array([first[q]["values"] for q in seqs], dtype=float),
    )
    return ticks, cmds


@dataclass(frozen=True)
class OnlineRun:
    """One online run.

    Attributes:
        run: the robot's ticks (from its recording; telemetry as received if the recording is unreadable), in
            the fast mode's format.
        n_telemetry: telemetry messages the operator received.
        operator_stats: the operator station's final statistics.
        theta_est_ns: the robot's offset estimate during compensated ticks (median; None if never compensated).
        logs: the processes' log files (names relative to the run's directory).
        commands: the commands as the robot received them (None without a readable recording).
        robot_stats: the robot station's loop statistics (late ticks, tick times), {} if missing.
        ticks_source: ``"recording"`` or ``"telemetry"``: where ``run`` came from.
    """

    run: SimulatedRun
    n_telemetry: int
    operator_stats: dict[str, Any]
    theta_est_ns: int | None
    logs: dict[str, str]
    commands: ReceivedCommands | None = None
    robot_stats: dict[str, Any] = field(default_factory=dict)
    ticks_source: str = "telemetry"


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
    record: bool = True,
    session_plan: Path | None = None,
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
        record: record the robot's session (every tick and every received command) and score from it.
        session_plan: the robot's session plan file (:func:`write_session_plan`): its scene follows the session.
    """
    from operator_station.station import OperatorStationConfig, run as run_operator
    from lab.process_group import ProcessGroup
    from lab.topology import Loopback, start_station
    from shared.transport import TransportConfig

    out_dir.mkdir(parents=True, exist_ok=True)
    topo = Loopback.allocate()
    duration_s = float(session.t_s[-1]) + tail_s
    # the robot and the emulator are stopped when the operator is done; their own duration is only a backstop,
    # generous because a loaded host can take a minute to start the robot station (a short one cut the session)
    backstop_s = duration_s + 300.0
    robot_args = [*topo.robot_args(), "--robot-id", robot_id, "--duration-s", f"{backstop_s:.1f}", "--no-cameras",
                  "--policy", policy, "--stats-json", str(out_dir / f"robot_{policy}.json")]  # fmt: skip
    rec_path = out_dir / f"robot_{policy}.mcap"
    if record:
        robot_args += ["--record-session", str(rec_path)]
    if library_path is not None:
        robot_args += ["--library", str(library_path)]
    if session_plan is not None:
        robot_args += ["--session-plan", str(session_plan)]
    telemetry: list[tuple[int, np.ndarray, dict[str, Any]]] = []
    lock = threading.Lock()

    def on_telemetry(tel: Any, t_arrival_ns: int) -> None:
        with lock:
            telemetry.append((int(tel.t_robot_ns), np.asarray(tel.reference, dtype=float).copy(), dict(tel.info)))

    with ProcessGroup(out_dir / "logs") as group:
        start_station(group, f"robot_{policy}", "robot_station", robot_args, timeout_s=90.0)
        start_station(group, f"netem_{policy}", "netem", [*topo.netem_args(profile), "--robot-id", robot_id, "--seed", str(seed),
                                                          "--duration-s", f"{backstop_s:.1f}"], timeout_s=60.0)  # fmt: skip
        source = SessionSource(session)
        cfg = OperatorStationConfig(
            transport=TransportConfig(mode="peer", connect=(topo.operator_ep,)), robot_id=robot_id, playout_latency_ms=playout_latency_ms,
            clock_offset_s=theta_true_s, warmup_s=1.0,
        )
        try:
            stats = run_operator(cfg, source, duration_s=duration_s, on_telemetry=on_telemetry)
        except PrescientError:
            raise
        logs = {p.name: str(Path(p.log_path).relative_to(out_dir)) if Path(p.log_path).is_relative_to(out_dir)
                else Path(p.log_path).name for p in group.processes}  # fmt: skip
    if source.t0_ns is None:
        raise TransportError("the operator station never started its source")
    with lock:
        n_tel = len({t for t, _, _ in telemetry})
        items = sorted({t: (t, r, i) for t, r, i in telemetry}.values(), key=lambda x: x[0])
    commands: ReceivedCommands | None = None
    ticks_source = "telemetry"
    if record and rec_path.is_file():
        try:
            rec_ticks, commands = read_robot_recording(rec_path)
        except PrescientError:
            rec_ticks = []
        if rec_ticks:
            items = sorted({t: (t, r, i) for t, r, i in rec_ticks}.values(), key=lambda x: x[0])
            ticks_source = "recording"
    stats_path = out_dir / f"robot_{policy}.json"
    robot_stats = json.loads(stats_path.read_text()) if stats_path.is_file() else {}
    if not items:
        raise TransportError(f"no telemetry received from the robot; see the logs in {out_dir / 'logs'}")
    t = np.array([x[0] for x in items], dtype=np.int64)
    ex = np.stack([x[1] for x in items])
    info = [x[2] for x in items]
    beta = np.array([float(i.get("blend_weight", 0.0)) for i in info])
    theta_true_ns = int(round(theta_true_s * 1e9))
    lat_ns = int(round(playout_latency_ms * 1e6))
    est = [int(i["t_target_operator_ns"]) - tt - lat_ns for tt, i in zip(t, info)
           if int(i.get("compensated", 0) or 0) and isinstance(i.get("t_target_operator_ns"), (int, float))]  # fmt: skip
    theta_est = int(np.median(est)) if est else None
    run = SimulatedRun(
        t_robot_ns=t, executed=ex, blend_weight=beta, info=info, theta_true_ns=theta_true_ns,
        theta_est_ns=theta_true_ns if theta_est is None else theta_est,
        playout_latency_ns=lat_ns if policy == "prescient" else None, t0_operator_ns=source.t0_ns,
    )
    return OnlineRun(run=run, n_telemetry=n_tel, operator_stats=stats, theta_est_ns=theta_est, logs=logs,
                     commands=commands, robot_stats=robot_stats, ticks_source=ticks_source)


def write_session_plan(session: Session, goals: dict[str, Any], path: Path) -> Path:
    """Write the robot's session plan (:mod:`robot_station.session_plan`) of ``session`` to ``path``: its
    segments' times and each motion's goal by name (a trajectory's ``meta["goal_m"]``; None: the task's nominal
    one)."""
    from robot_station.session_plan import plan_from_segments

    path.parent.mkdir(parents=True, exist_ok=True)
    plan_from_segments(session.segments, goals).write(path)
    return path
