"""The operator station process: commands out at 100 Hz, clock pings answered, robot's streams in.

:func:`run` is a plain function (the CLI only parses): it opens the Zenoh session, builds an
:class:`operator_station.command_link.OperatorLink`, and on an absolute-deadline schedule of the operator's
clock samples the input source and sends each command (seq and operator timestamp inside). The link answers
the robot's clock pings in its own callback. About once a second the station announces itself with its fixed
video playout latency L (the robot's tau_b_hat).

Video frames go to ``frame_sink`` (the jitter buffer and viewer plug in there: they receive every
:class:`~operator_station.command_link.ReceivedFrame` with its arrival time on the operator clock and the
robot's clock estimate inside); without a sink they are only counted. Telemetry is drained and counted.

The robot's state is shown (logged on every change, kept in the statistics as ``robot_seen``): its mode and
emergency-stop state from telemetry, and its presence (:mod:`shared.presence`: liveliness token and
announcements). An emergency stop (``estop_at_s`` in the config, or :meth:`queue.SimpleQueue.put` of True/False on
``estop_requests`` -- the CLI maps signals and typed keys there) is sent at once and repeated every
``estop_resend_s`` until the robot acknowledges it (its telemetry's ``estop_ack_run`` names this run and its
``estop_ack_seq`` reaches the message's seq),
so a lost message does not leave the robot running; the acknowledgement time is in ``estops``.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from operator_station.command_link import OperatorLink, OperatorLinkConfig, ReceivedFrame
from operator_station.inputs.base import InputSource
from shared.clock import MonotonicClock
from shared.errors import ConfigError, PrescientError
from shared.keys import Keys
from shared.messages import Command, Telemetry
from shared.transport import TransportConfig, open_session

__all__ = ["OperatorStationConfig", "ClockStep", "run"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ClockStep:
    """Step the operator's clock by ``delta_s`` at ``at_s`` seconds after start (what an NTP step looks like)."""

    at_s: float
    delta_s: float


@dataclass(frozen=True)
class OperatorStationConfig:
    """Settings of the operator station.

    Attributes:
        transport: how to join the Zenoh network (connect to the robot's or the emulator's endpoint).
        robot_id: the robot to drive.
        command_rate_hz: command rate [Hz] (the paper: 100 Hz).
        playout_latency_ms: the fixed video playout latency L announced to the robot (its tau_b_hat) [ms];
            None until chosen.
        announce_period_s: announcement period [s].
        clock_offset_s: artificial offset of this station's clock [s] (to act like an unsynchronised host).
        clock_drift_ppm: artificial rate error of this station's clock [ppm].
        clock_steps: artificial steps of this station's clock while running.
        warmup_s: wait after opening the session before the first command (Zenoh declarations propagate) [s].
        robot_wait_s: then wait at most this long for the robot to take this run as its current one (it
            announces so; commands sent before would be refused), re-announcing meanwhile [s]; then start anyway.
        link: the link's settings.
        estop_at_s: send an emergency stop this long after the start [s] (tests; None: never).
        estop_reset_at_s: send its explicit reset this long after the start [s] (None: never).
        estop_resend_s: repeat an unacknowledged stop or reset this often [s].
    """

    transport: TransportConfig
    robot_id: str = "icub"
    command_rate_hz: float = 100.0
    playout_latency_ms: float | None = None
    announce_period_s: float = 1.0
    clock_offset_s: float = 0.0
    clock_drift_ppm: float = 0.0
    clock_steps: tuple[ClockStep, ...] = ()
    warmup_s: float = 0.5
    robot_wait_s: float = 10.0
    link: OperatorLinkConfig = field(default_factory=OperatorLinkConfig)
    estop_at_s: float | None = None
    estop_reset_at_s: float | None = None
    estop_resend_s: float = 0.2

    def __post_init__(self) -> None:
        for name in ("estop_at_s", "estop_reset_at_s"):
            v = getattr(self, name)
            if v is not None and not v >= 0:
                raise ConfigError(f"{name} = {v!r} must be >= 0 s")
        if not 0.01 <= self.estop_resend_s <= 10.0:
            raise ConfigError(f"estop_resend_s = {self.estop_resend_s!r} must be in [0.01, 10] s")
        if not 1.0 <= self.command_rate_hz <= 1000.0:
            raise ConfigError(f"command_rate_hz = {self.command_rate_hz!r} must be in [1, 1000] Hz")
        if self.playout_latency_ms is not None and not 0.0 <= self.playout_latency_ms <= 60_000.0:
            raise ConfigError(f"playout_latency_ms = {self.playout_latency_ms!r} must be in [0, 60000] ms")
        if not self.announce_period_s > 0:
            raise ConfigError(f"announce_period_s = {self.announce_period_s!r} must be > 0 s")
        if abs(self.clock_drift_ppm) > 1e4:
            raise ConfigError(f"clock_drift_ppm = {self.clock_drift_ppm!r} must be within +-1e4 ppm")
        if self.warmup_s < 0 or self.robot_wait_s < 0:
            raise ConfigError(f"warmup_s = {self.warmup_s!r} and robot_wait_s = {self.robot_wait_s!r} must be >= 0 s")


def _wait_for_robot(link: OperatorLink, timeout_s: float, stop: threading.Event, announce: Callable[[], None]) -> None:
    """Until the robot announces this run as its current one (the round trip of the announcement), at most
    ``timeout_s`` [s]; re-announces every 0.2 s meanwhile (an announcement must name the robot's process, which the
    link learns from the robot's announcement)."""
    t_end = time.monotonic() + timeout_s
    while not link.robot_took_run() and not stop.is_set() and time.monotonic() < t_end:
        announce()
        stop.wait(0.2)
    if link.robot_took_run():
        log.info("the robot executes this run (%s)", link.run_tag)
    elif timeout_s > 0 and not stop.is_set():
        log.warning("the robot has not taken this run as its current one within %.0f s: commanding anyway (they are "
                    "refused until it does; is the robot running, and the emulator between?)", timeout_s)  # fmt: skip


def run(
    cfg: OperatorStationConfig,
    source: InputSource,
    *,
    duration_s: float | None = None,
    stop: threading.Event | None = None,
    frame_sink: Callable[[ReceivedFrame], None] | None = None,
    clock: MonotonicClock | None = None,
    on_command: Callable[[Command], None] | None = None,
    on_telemetry: Callable[[Telemetry, int], None] | None = None,
    playout_latency: Callable[[], tuple[int | None, int | None]] | None = None,
    secure_dir: str | None = None,
    estop_requests: "queue.SimpleQueue[bool] | None" = None,
    on_event: Callable[[str, dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run the operator station until ``duration_s`` elapses, ``stop`` is set or the source finishes.

    Optional hooks (the video pipeline and the session recorder plug in there): ``on_command`` receives every
    command sent (seq and operator timestamp inside); ``on_telemetry`` every telemetry message drained, with its
    arrival time on the operator clock [ns]; ``playout_latency`` returns the (L [ns], effective seq) to announce
    (e.g. the L chosen by the video pipeline), replacing the fixed ``cfg.playout_latency_ms``.

    ``on_event(kind, facts)`` hears what the station learns and does: ``"robot"`` (the robot's mode, e-stop state
    and presence changed: ``mode``, ``estop``, ``presence``), ``"estop_sent"`` (``engage``, ``seq``, ``sent``) and
    ``"estop_ack"`` (``engage``, ``ack_ms``, ``robot_estop``); the operator console shows them.

    ``secure_dir``: the operator's folder of a secure deployment (``teleop certs``): the session uses TLS with
    mutual authentication (endpoints ``tls/HOST:PORT``), and every command and stop is signed with the
    operator's key (docs/security.md). None: plain transport, unsigned commands.

    Returns the final statistics (the link's counters, the loop's lateness, the clock's parameters so a
    benchmark can compute the true offset: ``operator_clock.mono_ref_ns`` / ``.op_ref_ns`` are one reading of the
    machine's monotonic clock and of this station's clock at the same instant).
    """
    stop = stop or threading.Event()
    event = on_event or (lambda kind, facts: None)
    clock = clock or MonotonicClock(
        offset_ns=int(round(cfg.clock_offset_s * 1e9)), drift_ppm=cfg.clock_drift_ppm
    )
    mono_ref = time.monotonic_ns()
    op_ref = clock.now_ns()
    keys = Keys(cfg.robot_id)
    period_ns = int(round(1e9 / cfg.command_rate_hz))
    lateness_ms: list[float] = []
    n_ticks = n_missed = n_no_sample = 0
    steps_done: list[dict[str, float]] = []
    playout_ns = None if cfg.playout_latency_ms is None else int(round(cfg.playout_latency_ms * 1e6))
    def announce(status: str) -> None:
        if playout_latency is None:
            link.announce(playout_ns, status=status)
        else:
            lat_ns, eff_seq = playout_latency()
            link.announce(lat_ns, playout_effective_seq=eff_seq, status=status)

    sign = None
    silence_hint: Callable[[float], str] | None = None  # secure mode: say what to check if the robot stays silent
    if secure_dir is not None:
        from shared.secure_transport import SecureDeployment, open_secure_session, secure_transport, silence_help

        dep = SecureDeployment.load(secure_dir)
        if dep.robot_id != cfg.robot_id:
            raise ConfigError(f"the secure deployment in {secure_dir} is for robot id {dep.robot_id!r}, not "
                              f"{cfg.robot_id!r}: pass --robot-id {dep.robot_id}")  # fmt: skip
        sign = dep.signer()
        silence_hint = lambda waited_s: silence_help(dep, waited_s)  # noqa: E731
        session_cm = open_secure_session(dep, secure_transport(dep, cfg.transport, side="operator"))
    else:
        session_cm = open_session(cfg.transport)
    from shared.presence import Presence

    robot_seen: deque[dict[str, Any]] = deque(maxlen=256)  # bounded: the last 256 changes of the robot's state
    estops: deque[dict[str, Any]] = deque(maxlen=64)
    seen = {"mode": None, "estop": None, "ack_seq": -1, "presence": None, "announce_t": None, "t_robot_ns": None}
    pending: dict[str, Any] | None = None  # the stop or reset not yet acknowledged
    schedule = sorted([(t, True) for t in (cfg.estop_at_s,) if t is not None]
                      + [(t, False) for t in (cfg.estop_reset_at_s,) if t is not None])  # fmt: skip

    def send_estop(engage: bool, pend: dict[str, Any] | None) -> dict[str, Any]:
        m = link.send_estop(engage)
        if pend is None or pend["engage"] != engage:
            pend = {"engage": engage, "t_sent_ns": m.t_operator_ns, "sent": 0}
            log.warning("emergency stop %s sent (seq %d)", "ENGAGE" if engage else "RESET", m.seq)
        pend.update(seq=m.seq, sent=pend["sent"] + 1, next_mono=time.monotonic_ns() + int(cfg.estop_resend_s * 1e9))
        event("estop_sent", {"engage": engage, "seq": m.seq, "sent": pend["sent"]})
        return pend

    def on_robot_state(now_op_ns: int, **changes: Any) -> None:
        seen.update(changes)
        robot_seen.append({"t_operator_ns": now_op_ns, "mode": seen["mode"], "estop": seen["estop"],
                           "presence": seen["presence"]})  # fmt: skip
        log.info("robot: mode %s, e-stop %s, presence %s", seen["mode"], seen["estop"], seen["presence"])
        event("robot", {"mode": seen["mode"], "estop": seen["estop"], "presence": seen["presence"]})

    with session_cm as session, OperatorLink(
        session, keys, clock, config=cfg.link, on_frame=frame_sink, sign=sign
    ) as link, Presence(session, keys, "operator", time.monotonic_ns) as presence:  # ages: not the station clock
        announce("starting")
        stop.wait(cfg.warmup_s)
        _wait_for_robot(link, cfg.robot_wait_s, stop, lambda: announce("starting"))
        t_start_mono = time.monotonic_ns()
        t0 = clock.now_ns()
        source.start(t0)
        end_mono = None if duration_s is None else t_start_mono + int(duration_s * 1e9)
        next_announce = t_start_mono
        pending_steps = sorted(cfg.clock_steps, key=lambda s: s.at_s)
        k = 0
        print("operator: running", flush=True)
        while not stop.is_set():
            now_mono = time.monotonic_ns()
            if end_mono is not None and now_mono >= end_mono:
                break
            while pending_steps and now_mono - t_start_mono >= pending_steps[0].at_s * 1e9:
                st = pending_steps.pop(0)
                clock.step(int(round(st.delta_s * 1e9)))
                steps_done.append({"mono_ns": float(time.monotonic_ns()), "delta_ns": st.delta_s * 1e9})
                log.info("operator clock stepped by %+.3f s", st.delta_s)
            # absolute deadlines on the operator clock, slept on the monotonic clock
            deadline = t0 + k * period_ns
            wait_s = (clock.to_monotonic_ns(deadline) - time.monotonic_ns()) * 1e-9
            if wait_s > 0:
                if stop.wait(wait_s):
                    break
            now = clock.now_ns()
            late_ns = now - deadline
            if late_ns > period_ns:  # skip missed ticks instead of bursting stale commands
                skip = late_ns // period_ns
                n_missed += int(skip)
                k += int(skip)
                deadline = t0 + k * period_ns
                late_ns = now - deadline
            if late_ns < -period_ns:  # the clock stepped backwards: restart the schedule from now
                t0, k, deadline, late_ns = now, 0, now, 0
            values = source.sample(now)
            if values is None:
                n_no_sample += 1
                if source.finished:
                    break
            else:
                try:
                    sent = link.send_command(values, t_operator_ns=now)
                    if on_command is not None:
                        on_command(sent)
                except PrescientError as e:
                    log.warning("command not sent: %s", e)
            lateness_ms.append(late_ns * 1e-6)
            n_ticks += 1
            k += 1
            if time.monotonic_ns() >= next_announce:
                announce("running")
                next_announce += int(cfg.announce_period_s * 1e9)
                if silence_hint is not None and now_mono - t_start_mono > 5e9 and link.robot_announcement() is None:
                    log.warning("%s", silence_hint((now_mono - t_start_mono) * 1e-9))
                    silence_hint = None
            # emergency stop: scheduled or requested; repeated until acknowledged
            while schedule and now_mono - t_start_mono >= schedule[0][0] * 1e9:
                pending = send_estop(schedule.pop(0)[1], None)
            while estop_requests is not None:
                try:
                    pending = send_estop(bool(estop_requests.get_nowait()), None)
                except queue.Empty:
                    break
            if pending is not None and time.monotonic_ns() >= pending["next_mono"]:
                pending = send_estop(pending["engage"], pending)
            if frame_sink is None:
                link.poll_frames()
            for tel, t_arrival_ns in link.poll_telemetry():
                if on_telemetry is not None:
                    on_telemetry(tel, t_arrival_ns)
                mode, est = tel.info.get("mode"), tel.info.get("estop")
                ack_run, ack = tel.info.get("estop_ack_run"), tel.info.get("estop_ack_seq")
                # the state shown is the newest one: telemetry that arrives after a newer tick's (reordered by
                # the link) is not shown, or the display would flicker between old and new states
                newest = seen["t_robot_ns"] is None or tel.t_robot_ns >= seen["t_robot_ns"] or (
                    tel.t_robot_ns < seen["t_robot_ns"] - 60 * 10**9)  # a restarted robot with an earlier clock
                if newest:
                    seen["t_robot_ns"] = tel.t_robot_ns
                if newest and (mode != seen["mode"] or est != seen["estop"]):
                    on_robot_state(t_arrival_ns, mode=mode, estop=est)
                # only an acknowledgement naming this run counts (a restarted operator's seqs start at 0 again)
                if pending is not None and link.estop_acknowledged(ack_run, ack, pending["seq"]):
                    estops.append({"engage": pending["engage"], "t_sent_operator_ns": pending["t_sent_ns"],
                                   "t_ack_operator_ns": t_arrival_ns, "ack_ms": (t_arrival_ns - pending["t_sent_ns"]) * 1e-6,
                                   "messages_sent": pending["sent"], "robot_estop": est})  # fmt: skip
                    log.warning("robot acknowledged the emergency %s after %.0f ms: e-stop %s",
                                "stop" if pending["engage"] else "reset", estops[-1]["ack_ms"], est)  # fmt: skip
                    event("estop_ack", {"engage": pending["engage"], "ack_ms": estops[-1]["ack_ms"], "robot_estop": est})
                    pending = None
            ra = link.robot_announcement()
            if ra is not None and ra[1] != seen["announce_t"]:
                seen["announce_t"] = ra[1]
                presence.on_announcement(ra[0].status)  # (a step of the station clock must not age it)
            if n_ticks % 10 == 0:
                p = presence.poll()
                if p != seen["presence"]:
                    on_robot_state(now, presence=p)
            if len(lateness_ms) > 100_000:
                del lateness_ms[:50_000]
        announce("stopping")
        stats = link.stats()
        stats.update(robot_seen=list(robot_seen), estops=list(estops),
                     estop_unacknowledged=None if pending is None else {"engage": pending["engage"], "sent": pending["sent"]})  # fmt: skip
    lat = np.asarray(lateness_ms) if lateness_ms else np.zeros(1)
    stats.update(
        ticks=n_ticks,
        ticks_missed=n_missed,
        ticks_without_sample=n_no_sample,
        tick_lateness_ms={"p50": float(np.median(lat)), "p99": float(np.percentile(lat, 99)), "max": float(lat.max())},
        operator_clock={
            "offset_s": cfg.clock_offset_s,
            "drift_ppm": cfg.clock_drift_ppm,
            "mono_ref_ns": mono_ref,
            "op_ref_ns": op_ref,
            "steps": steps_done,
        },
    )
    return stats
