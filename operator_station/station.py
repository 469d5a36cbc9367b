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
from dataclasses import dataclass, field
from typing import Any, Callable


from operator_station.command_link import OperatorLink, OperatorLinkConfig, ReceivedFrame
from operator_station.inputs.base import InputSource
from operator_station.robot_view import EStopSender, RobotView
from shared.clock import MonotonicClock
from shared.errors import ConfigError, PrescientError
from shared.keys import Keys
from shared.messages import Command, Telemetry
from shared.pacer import Pacer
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


@dataclass(frozen=True)
class StationHooks:
    """What plugs into the station (the video pipeline, the session recorder, the console; see :func:`run`)."""

    frame_sink: Callable[[ReceivedFrame], None] | None = None
    on_command: Callable[[Command], None] | None = None
    on_telemetry: Callable[[Telemetry, int], None] | None = None
    playout_latency: Callable[[], tuple[int | None, int | None]] | None = None
    estop_requests: "queue.SimpleQueue[bool] | None" = None
    on_event: Callable[[str, dict[str, Any]], None] | None = None


def _open_session(cfg: OperatorStationConfig, secure_dir: str | None) -> tuple[Any, Any, Callable[[float], str] | None]:
    """(session context manager, command signer or None, what to say if the robot stays silent or None)."""
    if secure_dir is None:
        return open_session(cfg.transport), None, None
    from shared.secure_transport import SecureDeployment, open_secure_session, secure_transport, silence_help

    dep = SecureDeployment.load(secure_dir)
    if dep.robot_id != cfg.robot_id:
        raise ConfigError(f"the secure deployment in {secure_dir} is for robot id {dep.robot_id!r}, not "
                          f"{cfg.robot_id!r}: pass --robot-id {dep.robot_id}")  # fmt: skip
    cm = open_secure_session(dep, secure_transport(dep, cfg.transport, side="operator"))
    return cm, dep.signer(), lambda waited_s: silence_help(dep, waited_s)


class _Loop:
    """The station's 100 Hz loop over an open link (one method a concern; :func:`run` composes them)."""

    def __init__(self, cfg: OperatorStationConfig, source: InputSource, link: OperatorLink, presence: Any,
                 clock: MonotonicClock, hooks: StationHooks, silence_hint: Callable[[float], str] | None) -> None:  # fmt: skip
        self.cfg, self.source, self.link, self.presence, self.clock, self.hooks = cfg, source, link, presence, clock, hooks
        self.silence_hint = silence_hint
        event = hooks.on_event or (lambda kind, facts: None)
        self.view = RobotView(event)
        schedule = [(t, True) for t in (cfg.estop_at_s,) if t is not None] + \
            [(t, False) for t in (cfg.estop_reset_at_s,) if t is not None]  # fmt: skip
        self.estops = EStopSender(link, cfg.estop_resend_s, schedule, event)
        self.pacer = Pacer.at_rate(cfg.command_rate_hz, now_ns=clock.now_ns)
        self.playout_ns = None if cfg.playout_latency_ms is None else int(round(cfg.playout_latency_ms * 1e6))
        self.pending_steps = sorted(cfg.clock_steps, key=lambda st: st.at_s)
        self.steps_done: list[dict[str, float]] = []
        self.n_no_sample = 0
        self.t_start_mono = self.next_announce = 0

    def announce(self, status: str) -> None:
        if self.hooks.playout_latency is None:
            self.link.announce(self.playout_ns, status=status)
        else:
            lat_ns, eff_seq = self.hooks.playout_latency()
            self.link.announce(lat_ns, playout_effective_seq=eff_seq, status=status)

    def start(self, stop: threading.Event) -> None:
        """Announce, let the declarations propagate, wait for the robot to take this run, start the source."""
        self.announce("starting")
        stop.wait(self.cfg.warmup_s)
        _wait_for_robot(self.link, self.cfg.robot_wait_s, stop, lambda: self.announce("starting"))
        self.t_start_mono = self.next_announce = time.monotonic_ns()
        t0 = self.clock.now_ns()
        self.source.start(t0)
        self.pacer.start(t0)
        print("operator: running", flush=True)

    def step_clock(self, now_mono: int) -> None:
        """The configured artificial steps of this station's clock that are due."""
        while self.pending_steps and now_mono - self.t_start_mono >= self.pending_steps[0].at_s * 1e9:
            st = self.pending_steps.pop(0)
            self.clock.step(int(round(st.delta_s * 1e9)))
            self.steps_done.append({"mono_ns": float(time.monotonic_ns()), "delta_ns": st.delta_s * 1e9})
            log.info("operator clock stepped by %+.3f s", st.delta_s)

    def send(self) -> bool:
        """The command of this tick, stamped now; False once the source has finished."""
        now = self.clock.now_ns()
        values = self.source.sample(now)
        if values is None:
            self.n_no_sample += 1
            return not self.source.finished
        try:
            sent = self.link.send_command(values, t_operator_ns=now)
            if self.hooks.on_command is not None:
                self.hooks.on_command(sent)
        except PrescientError as e:
            log.warning("command not sent: %s", e)
        return True

    def announce_if_due(self, now_mono: int) -> None:
        if time.monotonic_ns() < self.next_announce:
            return
        self.announce("running")
        self.next_announce += int(self.cfg.announce_period_s * 1e9)
        waited_s = (now_mono - self.t_start_mono) * 1e-9
        if self.silence_hint is not None and waited_s > 5 and self.link.robot_announcement() is None:
            log.warning("%s", self.silence_hint(waited_s))
            self.silence_hint = None

    def drain(self) -> None:
        """Frames (when nothing sinks them), telemetry, the robot's announcement and presence."""
        if self.hooks.frame_sink is None:
            self.link.poll_frames()
        for tel, t_arrival_ns in self.link.poll_telemetry():
            if self.hooks.on_telemetry is not None:
                self.hooks.on_telemetry(tel, t_arrival_ns)
            self.view.on_telemetry(tel, t_arrival_ns)
            self.estops.on_telemetry(tel, t_arrival_ns)
        ra = self.link.robot_announcement()
        if ra is not None and self.view.on_announcement(ra[1]):
            self.presence.on_announcement(ra[0].status)  # (a step of the station clock must not age it)
        if self.pacer.stats.ticks % 10 == 0:
            self.view.on_presence(self.presence.poll(), self.clock.now_ns())

    def run(self, stop: threading.Event, duration_s: float | None) -> None:
        end_mono = None if duration_s is None else self.t_start_mono + int(duration_s * 1e9)
        while not stop.is_set():
            now_mono = time.monotonic_ns()
            if end_mono is not None and now_mono >= end_mono:
                break
            self.step_clock(now_mono)
            if self.pacer.wait(stop) is None:
                break
            if not self.send():
                break
            self.announce_if_due(now_mono)
            self.estops.poll((now_mono - self.t_start_mono) * 1e-9, time.monotonic_ns(), self.hooks.estop_requests)
            self.drain()
            self.pacer.done()

    def figures(self) -> dict[str, Any]:
        """The loop's own statistics (added to the link's)."""
        summary = self.pacer.stats.summary()
        lat = self.pacer.stats.start_lateness_ms
        return {
            "robot_seen": list(self.view.history), "estops": list(self.estops.acknowledged),
            "estop_unacknowledged": self.estops.unacknowledged(),
            "ticks": self.pacer.stats.ticks, "ticks_missed": self.pacer.stats.skipped,
            "ticks_without_sample": self.n_no_sample,
            "tick_lateness_ms": {"p50": summary["start_lateness_ms_p50"], "p99": summary["start_lateness_ms_p99"],
                                 "max": float(lat.peak) if len(lat) else 0.0},
        }  # fmt: skip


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

    Commands go out on absolute deadlines of the operator's clock (:class:`shared.pacer.Pacer`: missed ticks
    skipped and counted, a backward step of the clock restarts the grid).

    Returns the final statistics (the link's counters, the loop's lateness, the clock's parameters so a
    benchmark can compute the true offset: ``operator_clock.mono_ref_ns`` / ``.op_ref_ns`` are one reading of the
    machine's monotonic clock and of this station's clock at the same instant).
    """
    from shared.presence import Presence

    stop = stop or threading.Event()
    clock = clock or MonotonicClock(offset_ns=int(round(cfg.clock_offset_s * 1e9)), drift_ppm=cfg.clock_drift_ppm)
    hooks = StationHooks(frame_sink, on_command, on_telemetry, playout_latency, estop_requests, on_event)
    mono_ref, op_ref = time.monotonic_ns(), clock.now_ns()
    keys = Keys(cfg.robot_id)
    session_cm, sign, silence_hint = _open_session(cfg, secure_dir)
    with session_cm as session, OperatorLink(session, keys, clock, config=cfg.link, on_frame=frame_sink, sign=sign) as link, \
            Presence(session, keys, "operator", time.monotonic_ns) as presence:  # ages: not the station clock  # fmt: skip
        loop = _Loop(cfg, source, link, presence, clock, hooks, silence_hint)
        loop.start(stop)
        loop.run(stop, duration_s)
        loop.announce("stopping")
        stats = link.stats()
        stats.update(loop.figures())
    stats["operator_clock"] = {"offset_s": cfg.clock_offset_s, "drift_ppm": cfg.clock_drift_ppm, "mono_ref_ns": mono_ref,
                               "op_ref_ns": op_ref, "steps": loop.steps_done}  # fmt: skip
    return stats
