"""The robot's end of the teleoperation link: commands in, video and telemetry out, and the clock estimate.

:class:`RobotLink` wraps one Zenoh session. It

- receives operator commands and executes only those of the **current operator run**: the run whose fresh
  announcement arrived last on the robot's clock (each operator process start has a new run id, inside the
  signed part of every message; a run once superseded never becomes current again, and no operator timestamp
  decides it). Every incoming payload is checked cheapest first, so that neither a large message nor a flood
  reaches the control loop: its key's size limit on the raw payload length (before it is copied), a limited
  unpacker (:func:`shared.messages.open_envelope`), the run id, a bound on timestamps ahead of the operator's clock
  (once the clock estimate has converged), then the optional ``verify`` hook (signature, replay window and a
  verification budget: :class:`shared.command_auth.CommandVerifier`); duplicates are dropped by sequence
  number, the arrival is stamped on the robot clock and valid commands queued for :meth:`RobotLink.poll`
  (bounded; the oldest are dropped and counted if nobody polls);
- runs the clock-synchronisation pinger (robot -> operator pings, at most 20 Hz) and owns the offset
  estimate (:mod:`shared.clock_sync`; theta = operator clock - robot clock; every valid command also serves
  as a one-way forward sample), which it shares with the operator
  in every video frame and robot announcement so both sides convert times with the same number;
- receives the operator's announcements (its fixed playout latency L, which the robot uses as tau_b_hat:
  accepted only within ``[0, max_playout_latency_s]``, and changed within a run only at a later announced frame
  boundary ``playout_effective_seq``), clock pongs (verified like commands and of the current run, or they never
  touch the estimate) and emergency stops: an engaging stop of any run that is not a replay stops the robot
  (stop always wins); a reset counts only from the current run;
- publishes video frames without ever blocking the control loop (a latest-only mailbox per camera drained by
  a sender thread, Zenoh DROP congestion control, lower priority than commands), telemetry and its own
  announcements.

Every rejected payload is counted by reason and logged at a limited rate; nothing a peer sends can raise
into the caller.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from collections import OrderedDict, deque
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import zenoh

from shared.channels import validate_command_vector
from shared.clock import Clock
from shared.clock_sync import ClockFit, ClockSample, ClockSyncConfig, OffsetEstimator, sample_from_timestamps
from shared.errors import ClockError, ConfigError, DecodeError, ValidationError
from shared.keys import Keys
from shared.link_stats import RejectionCounter, WindowStats
from shared.messages import (
    Announcement,
    ClockPing,
    ClockPong,
    ClockState,
    Command,
    EmergencyStop,
    Telemetry,
    VideoFrame,
    Envelope,
    check_payload_size,
    new_run_id,
    open_envelope,
    run_tag,
)

__all__ = ["ReceivedCommand", "ReceivedEStop", "RobotLinkConfig", "RobotLink"]

log = logging.getLogger(__name__)

#: most pings per second the link may send (the clock bench's budget)
MAX_PING_RATE_HZ = 20.0


@dataclass(frozen=True, eq=False)
class ReceivedCommand:
    """One valid command as it arrived at the robot.

    Attributes:
        seq: the operator's sequence number.
        t_operator_ns: operator clock when the values were sampled [ns].
        values: shape (N_CHANNELS,), :data:`shared.channels.CHANNEL_NAMES` order, SI units, robot frame
            (read-only).
        t_arrival_ns: robot clock at arrival [ns].
        out_of_order: a command with a higher seq had already arrived.
        run: the public tag of the operator run that sent it (:func:`shared.messages.run_tag`).
    """

    seq: int
    t_operator_ns: int
    values: np.ndarray
    t_arrival_ns: int
    out_of_order: bool
    run: str = ""


@dataclass(frozen=True, eq=False)
class ReceivedEStop:
    """One emergency stop message as it arrived (each (run, seq) once).

    Attributes:
        msg: the decoded (and, in secure mode, verified) message.
        t_arrival_ns: robot clock at arrival [ns].
        run: public tag of its run (what the acknowledgement names).
        from_current_run: it came from the current operator run (a reset counts only then).
    """

    msg: EmergencyStop
    t_arrival_ns: int
    run: str
    from_current_run: bool


@dataclass(frozen=True)
class RobotLinkConfig:
    """Settings of :class:`RobotLink`.

    Attributes:
        ping_rate_hz: clock pings per second (at most 20 Hz); 0 disables the background pinger (call
            :meth:`RobotLink.tick` yourself).
        ping_timeout_s: a ping unanswered this long is forgotten (counted as lost) [s].
        announce_period_s: the robot announcement is re-published this often [s] (0: only on request).
        startup_announce_s: the same interval during the link's first ``startup_s`` (the first announcements
            of a new process leave before the routes to the operator exist and are lost; an operator executes
            nothing on a restarted robot until it has heard of it: every period waited is a second of a robot
            holding still) [s].
        startup_s: see ``startup_announce_s`` [s].
        queue_len: most commands held between two polls (the oldest are dropped beyond).
        dedup_window: sequence numbers remembered for duplicate detection.
        log_period_s: shortest interval between two log lines of one rejection reason [s].
        clock_sync: the offset estimator's settings.
        max_playout_latency_s: largest operator playout latency L accepted [s] (the robot executes L ahead).
        future_margin_s: once the clock estimate has converged, a command stamped more than this ahead of the
            robot's estimate of the operator's clock is refused (``future_timestamp``) [s].
        max_runs_remembered: superseded operator runs remembered (their messages are refused as stale).
    """

    ping_rate_hz: float = 20.0
    ping_timeout_s: float = 10.0
    announce_period_s: float = 1.0
    startup_announce_s: float = 0.2
    startup_s: float = 5.0
    queue_len: int = 4096
    dedup_window: int = 8192
    log_period_s: float = 5.0
    clock_sync: ClockSyncConfig = dataclasses.field(default_factory=ClockSyncConfig)
    max_playout_latency_s: float = 5.0
    future_margin_s: float = 2.0
    max_runs_remembered: int = 1024

    def __post_init__(self) -> None:
        if not 0.0 <= self.max_playout_latency_s <= 60.0:
            raise ConfigError(f"max_playout_latency_s = {self.max_playout_latency_s!r} must be in [0, 60] s")
        if not self.future_margin_s > 0:
            raise ConfigError(f"future_margin_s = {self.future_margin_s!r} must be > 0 s")
        if self.max_runs_remembered < 1:
            raise ConfigError("max_runs_remembered must be >= 1")
        if not 0.0 <= self.ping_rate_hz <= MAX_PING_RATE_HZ:
            raise ConfigError(f"ping_rate_hz = {self.ping_rate_hz!r} must be in [0, {MAX_PING_RATE_HZ}] Hz")
        if not self.ping_timeout_s > 0:
            raise ConfigError(f"ping_timeout_s = {self.ping_timeout_s!r} must be > 0 s")
        if self.announce_period_s < 0:
            raise ConfigError(f"announce_period_s = {self.announce_period_s!r} must be >= 0 s")
        if not self.startup_announce_s > 0 or self.startup_s < 0:
            raise ConfigError("startup_announce_s must be > 0 s and startup_s >= 0 s")
        if self.queue_len < 1 or self.dedup_window < 16:
            raise ConfigError("queue_len must be >= 1 and dedup_window >= 16")


class _LatestMailbox:
    """Latest-only slots (one per key) drained by one sender thread: put() never blocks the producer."""

    def __init__(self) -> None:
        self._slots: dict[str, Any] = {}
        self._cv = threading.Condition()
        self.superseded = 0

    def put(self, key: str, item: Any) -> None:
        with self._cv:
            if key in self._slots:
                self.superseded += 1
            self._slots[key] = item
            self._cv.notify()

    def take(self, timeout_s: float) -> list[Any]:
        with self._cv:
            if not self._slots:
                self._cv.wait(timeout_s)
            items = list(self._slots.values())
            self._slots.clear()
            return items


class RobotLink:
    """The robot's side of the link (see the module docstring). Use as a context manager.

    Args:
        session: an open Zenoh session (the caller owns it and closes it after this link).
        keys: the key expressions of this robot.
        clock: the robot's clock (all robot-side timestamps come from it).
        config: settings.
        verify: optional check of every decoded operator message that is signed in secure mode (commands,
            clock pongs, operator announcements; e.g. :class:`shared.command_auth.CommandVerifier`): raise
            :class:`shared.errors.ValidationError` to reject it (``reason`` is counted); it is called with
            ``lane="current"`` for a message of the current operator run, ``"other"`` otherwise (separate
            verification budgets). It runs after the cheap checks (size, unpacking, run id, timestamp bound), so
            a flood costs little.
        on_estop: optional callback run in the Zenoh thread for every new emergency stop message (keep it
            short); stops are also queued for :meth:`poll_estops`.
        verify_estop: the same check for emergency stops (default: ``verify``); rejections are counted as
            ``estop_<reason>``.
        on_clock_sample: optional callback run for every completed clock exchange with whether it completed
            a detected step (for recordings and benchmarks).
    """

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        clock: Clock,
        *,
        config: RobotLinkConfig | None = None,
        verify: Callable[[Command], None] | None = None,
        on_estop: Callable[[EmergencyStop, int], None] | None = None,
        verify_estop: Callable[[EmergencyStop], None] | None = None,
        on_clock_sample: Callable[[ClockSample, bool], None] | None = None,
    ) -> None:
        self.config = config or RobotLinkConfig()
        self.keys = keys
        self.clock = clock
        self._session = session
        self._verify = verify
        self._verify_estop = verify_estop if verify_estop is not None else verify
        self._on_estop = on_estop
        self._on_clock_sample = on_clock_sample
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self.run_id = new_run_id()  # this robot process's own run (in its announcements)

        # the current operator run: the one whose fresh announcement arrived last (robot clock)
        self._run_id: str | None = None
        self._run_tag = ""
        self._superseded: OrderedDict[str, None] = OrderedDict()
        self._announce_seq_of_run = -1
        self._t_run_taken_ns: int | None = None
        self._t_introduced_ns: int | None = None

        # commands (dedup state of the current run)
        self._queue: deque[ReceivedCommand] = deque()
        self._seen: set[int] = set()
        self._seen_order: deque[int] = deque()
        self._newest_seq = -1
        self._n_received = 0
        self._n_duplicates = 0
        self._n_out_of_order = 0
        self._n_queue_overflow = 0
        self._n_operator_restarts = 0
        self._rejected = RejectionCounter(log, "command", log_period_s=self.config.log_period_s)
        self._rejected_other = RejectionCounter(log, "message", log_period_s=self.config.log_period_s)
        self._tau_f_ms = WindowStats(4096)

        # clock sync
        self._estimator = OffsetEstimator(self.config.clock_sync)
        # the estimator is refitted under its own lock (about 1 ms with a full window); readers use the
        # immutable snapshot, so neither the command callback nor the control loop ever waits for a refit
        self._clock_lock = threading.Lock()
        self._clock_fit: ClockFit | None = None
        self._ping_seq = 0
        self._pending_pings: dict[int, int] = {}
        self._n_pings = 0
        self._n_pongs = 0
        self._n_pongs_unmatched = 0
        self._n_clock_steps = 0
        self._clock_step_times_ns: deque[int] = deque(maxlen=64)  # robot clock of the newest detected steps
        self._rtt_ms = WindowStats(1024)

        # operator announcements and stops
        self._operator_announcement: Announcement | None = None
        self._t_operator_announcement_ns: int | None = None
        self._playout_latency_ns: int | None = None
        self._playout_effective_seq: int | None = None
        self._estops: deque[ReceivedEStop] = deque(maxlen=256)
        self._estop_seen: OrderedDict[tuple[str, int], None] = OrderedDict()

        # outgoing
        self._announce_seq = 0
        self._announce_status = "starting"
        self._announce_info: dict[str, float | int | str] = {}
        self._n_frames_sent = 0
        self._n_telemetry_sent = 0
        self._n_publish_errors = 0
        self._mailbox = _LatestMailbox()

        hi = zenoh.Priority.INTERACTIVE_HIGH
        self._pub_ping = session.declare_publisher(
            keys.clock_ping, priority=hi, express=True, congestion_control=zenoh.CongestionControl.DROP
        )
        self._pub_telemetry = session.declare_publisher(
            keys.telemetry, priority=zenoh.Priority.DATA, congestion_control=zenoh.CongestionControl.DROP
        )
        self._pub_announce = session.declare_publisher(
            keys.announce_robot, priority=zenoh.Priority.DATA, congestion_control=zenoh.CongestionControl.DROP
        )
        self._pub_video: dict[str, zenoh.Publisher] = {}
        self._subs = [
            session.declare_subscriber(keys.command, self._on_command),
            session.declare_subscriber(keys.clock_pong, self._on_pong),
            session.declare_subscriber(keys.announce_operator, self._on_announcement),
            session.declare_subscriber(keys.estop, self._on_estop_sample),
        ]
        self._threads = [threading.Thread(target=self._video_sender, name="robot-link-video", daemon=True)]
        if self.config.ping_rate_hz > 0 or self.config.announce_period_s > 0:
            self._threads.append(threading.Thread(target=self._background, name="robot-link-clock", daemon=True))
        for t in self._threads:
            t.start()

    # ------------------------------------------------------------------ context manager
    def __enter__(self) -> "RobotLink":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the background threads and undeclare everything (the session stays open)."""
        if self._closed.is_set():
            return
        self._closed.set()
        with self._mailbox._cv:
            self._mailbox._cv.notify_all()
        for t in self._threads:
            t.join(timeout=2.0)
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:  # session may already be closed
                pass
        for p in [self._pub_ping, self._pub_telemetry, self._pub_announce, *self._pub_video.values()]:
            try:
                p.undeclare()
            except Exception:
                pass

    # ------------------------------------------------------------------ commands
    def _on_command(self, sample: zenoh.Sample) -> None:
        t_arrival_ns = self.clock.now_ns()
        try:
            check_payload_size("command", len(sample.payload))  # before the payload is copied
            env = open_envelope(Command, sample.payload.to_bytes())  # unpacked, fields not yet validated
            with self._lock:
                run_id = self._run_id
            if env.run_id != run_id:
                raise ValidationError(
                    "command of a run that is not the current operator run" if run_id is not None else
                    "command before any operator announcement (no current run yet)",
                    reason="not_current_run" if run_id is not None else "unannounced_run",
                )  # fmt: skip
            then = self._admit(env)
            msg = env.message()
            self._check_timestamp(msg.t_operator_ns, t_arrival_ns)
            values = validate_command_vector(msg.values)
            if then is not None:
                then(msg)
        except (DecodeError, ValidationError) as e:
            self._rejected.reject(e.reason, str(e))
            return
        except Exception as e:  # a verify hook or a bug must never take the link down
            self._rejected.reject("error", repr(e))
            return
        values = np.array(values, dtype=np.float64)
        values.setflags(write=False)
        with self._lock:
            if msg.run_id != self._run_id:  # the run changed while this one was being verified
                self._rejected.reject("not_current_run", "run changed during verification")
                return
            seq = msg.seq
            if seq in self._seen:
                self._n_duplicates += 1
                return
            if self._newest_seq >= 0 and seq < self._newest_seq - self.config.dedup_window:
                self._rejected.reject("too_old", f"seq {seq} far behind newest {self._newest_seq}")
                return
            self._seen.add(seq)
            self._seen_order.append(seq)
            while len(self._seen_order) > self.config.dedup_window:
                self._seen.discard(self._seen_order.popleft())
            out_of_order = seq < self._newest_seq
            if out_of_order:
                self._n_out_of_order += 1
            else:
                self._newest_seq = seq
            self._n_received += 1
            if len(self._queue) >= self.config.queue_len:
                self._queue.popleft()
                self._n_queue_overflow += 1
            self._queue.append(ReceivedCommand(seq, msg.t_operator_ns, values, t_arrival_ns, out_of_order, self._run_tag))
        # every command is also a one-way forward sample for the clock estimate (f - theta)
        self._estimator.add_forward_one_way(t_arrival_ns, t_arrival_ns - msg.t_operator_ns)
        fit = self._clock_fit
        theta = fit.at(t_arrival_ns).theta_ns if fit is not None else None
        if theta is not None:
            # tau_f = arrival (robot clock) - send time converted to the robot clock
            self._tau_f_ms.add((t_arrival_ns - (msg.t_operator_ns - theta)) * 1e-6)

    def _admit(self, env: Envelope, lane: str = "current", *, estop: bool = False) -> Callable[[Any], None] | None:
        """Run the verify hook's checks on raw fields before the full decode, when it has them (a
        :class:`shared.command_auth.CommandVerifier`: unsigned, unknown key, replayed, the verification budget);
        returns what must check the decoded message afterwards (None: nothing)."""
        hook: Any = self._verify_estop if estop else self._verify
        if hook is None:
            return None
        admit = getattr(hook, "admit", None)
        if admit is None:
            return lambda msg: hook(msg, lane=lane)
        admit(env.cls.TYPE, env.run_id, env.key_id, env.signed, env.seq, lane=lane)
        return hook.verify_admitted

    def _check_timestamp(self, t_operator_ns: int, t_arrival_ns: int) -> None:
        """Refuse an operator time further ahead of the robot's estimate of the operator's clock than the margin.

        Only while the estimate has converged (it restarts after a detected clock step and after an operator
        restart, and the bound applies again once it has converged again).
        """
        fit = self._clock_fit
        if fit is None:
            return
        e = fit.at(t_arrival_ns)
        if not e.converged:
            return
        ahead_ns = t_operator_ns - (t_arrival_ns + e.theta_ns)
        if ahead_ns > self.config.future_margin_s * 1e9:
            raise ValidationError(
                f"operator timestamp {ahead_ns * 1e-9:.3f} s ahead of the robot's estimate of the operator clock "
                f"(margin {self.config.future_margin_s} s)",
                reason="future_timestamp",
            )

    def _switch_run(self, run_id: str) -> None:
        """Make ``run_id`` the current operator run (caller holds ``self._lock``)."""
        old = self._run_id
        if old is not None:
            self._superseded[old] = None
            while len(self._superseded) > self.config.max_runs_remembered:
                self._superseded.popitem(last=False)
            self._n_operator_restarts += 1
        self._run_id, self._run_tag = run_id, run_tag(run_id)
        self._announce_seq_of_run = -1
        self._t_run_taken_ns = None
        self._seen.clear()
        self._seen_order.clear()
        self._newest_seq = -1
        self._playout_latency_ns = self._playout_effective_seq = None

    def poll(self) -> list[ReceivedCommand]:
        """Every new valid command since the last poll, in arrival order (older seqs flagged out_of_order)."""
        with self._lock:
            items = list(self._queue)
            self._queue.clear()
        return items

    # ------------------------------------------------------------------ clock sync
    def tick(self, now_ns: int | None = None) -> None:
        """Send one clock ping now (robot clock ``now_ns`` if given); also expires unanswered pings.

        The background pinger calls this at ``ping_rate_hz``; with ``ping_rate_hz = 0`` call it yourself at
        most 20 times a second.
        """
        with self._lock:
            seq = self._ping_seq
            self._ping_seq += 1
            horizon = self.clock.now_ns() - int(self.config.ping_timeout_s * 1e9)
            for s in [s for s, t1 in self._pending_pings.items() if t1 < horizon]:
                del self._pending_pings[s]
            if len(self._pending_pings) > 1024:
                self._pending_pings.pop(next(iter(self._pending_pings)))
        t1_ns = self.clock.now_ns() if now_ns is None else int(now_ns)
        with self._lock:
            self._pending_pings[seq] = t1_ns
            self._n_pings += 1
        try:
            self._pub_ping.put(ClockPing(seq=seq, t1_ns=t1_ns).encode())
        except Exception as e:
            self._n_publish_errors += 1
            log.debug("ping put failed: %r", e)

    def _on_pong(self, sample: zenoh.Sample) -> None:
        t4_ns = self.clock.now_ns()
        try:
            check_payload_size("clock_pong", len(sample.payload))
            env = open_envelope(ClockPong, sample.payload.to_bytes())
            with self._lock:
                current, t1 = self._run_id, self._pending_pings.get(env.seq)
            if env.run_id != current:
                raise ValidationError("clock pong not of the current operator run", reason="not_current_run")
            if t1 is None:
                raise ValidationError("clock pong answers no pending ping", reason="unmatched")
            then = self._admit(env)
            msg = env.message()
            if t1 != msg.t1_ns:
                raise ValidationError("clock pong answers no pending ping", reason="unmatched")
            if then is not None:
                then(msg)
        except (DecodeError, ValidationError) as e:
            if e.reason == "unmatched":
                with self._lock:
                    self._n_pongs_unmatched += 1
            self._rejected_other.reject(f"pong_{e.reason}", str(e))
            return
        except Exception as e:
            self._rejected_other.reject("pong_error", repr(e))
            return
        with self._lock:
            if self._pending_pings.pop(msg.seq, None) is None:
                self._n_pongs_unmatched += 1
                return
            self._n_pongs += 1
        try:
            s = sample_from_timestamps(msg.t1_ns, msg.t2_ns, msg.t3_ns, t4_ns)
        except ClockError as e:
            self._rejected_other.reject("pong_inconsistent", str(e))
            return
        with self._clock_lock:
            stepped = self._estimator.add(s)
            self._clock_fit = self._estimator.snapshot()
        if stepped:
            with self._lock:
                self._n_clock_steps += 1
                self._clock_step_times_ns.append(t4_ns)
            log.warning("clock step detected: the offset estimate restarted (%s)", self._estimator.last_step)
        if self._on_clock_sample is not None:
            try:
                self._on_clock_sample(s, stepped)
            except Exception as e:
                log.error("clock sample callback failed: %r", e)
        self._rtt_ms.add(s.round_trip_ns * 1e-6)

    def clock_estimate(self) -> ClockState:
        """The current offset estimate (theta_ns: operator clock = robot clock + theta), at the robot's now.

        Before the first exchanges complete: ``ClockState(converged=False)`` with theta 0.
        """
        now = self.clock.now_ns()
        fit = self._clock_fit
        if fit is None:
            return ClockState(theta_ns=0, theta_std_ns=0, converged=False, t_robot_ns=now, drift_ppm=0.0)
        e = fit.at(now)
        std = e.theta_std_ns if math.isfinite(e.theta_std_ns) else 9e18
        return ClockState(
            theta_ns=int(round(e.theta_ns)),
            theta_std_ns=int(min(round(std), 9e18)),
            converged=bool(e.converged),
            t_robot_ns=now,
            drift_ppm=float(np.clip(e.drift_ppm, -1e5, 1e5)),
        )

    def robot_to_operator_ns(self, t_robot_ns: int) -> int:
        """Convert a robot clock time to the operator clock with the current estimate."""
        return int(t_robot_ns + self.clock_estimate().theta_ns)

    def operator_to_robot_ns(self, t_operator_ns: int) -> int:
        """Convert an operator clock time to the robot clock with the current estimate."""
        return int(t_operator_ns - self.clock_estimate().theta_ns)

    # ------------------------------------------------------------------ operator announcements and stops
    def _on_announcement(self, sample: zenoh.Sample) -> None:
        t_ns = self.clock.now_ns()
        try:
            check_payload_size("announcement", len(sample.payload))
            env = open_envelope(Announcement, sample.payload.to_bytes())
            msg = env.message()
            if msg.station != "operator":
                raise DecodeError("not an operator announcement on the operator's key", reason="wrong_type")
            if msg.robot_run_id != self.run_id:
                raise ValidationError(
                    "announcement not addressed to this robot process (the operator has not seen its announcement "
                    "yet, or it is a replay from before a robot restart)", reason="other_robot_run")  # fmt: skip
            with self._lock:
                stale = msg.run_id in self._superseded
                old_seq = self._announce_seq_of_run if msg.run_id == self._run_id else -1
            if stale:
                raise ValidationError("announcement of a superseded operator run", reason="stale_run")
            if msg.seq <= old_seq:
                raise ValidationError(f"announcement seq {msg.seq} not after {old_seq}", reason="old_seq")
            self._check_playout_latency(msg)
            then = self._admit(env, "current" if msg.run_id == self._run_id else "other")
            if then is not None:
                then(msg)
        except (DecodeError, ValidationError) as e:
            self._rejected_other.reject(f"announcement_{e.reason}", str(e))
            if e.reason == "other_robot_run":
                self._introduce(t_ns)
            return
        except Exception as e:
            self._rejected_other.reject("announcement_error", repr(e))
            return
        switched = False
        with self._lock:
            if msg.run_id in self._superseded:  # superseded while being verified
                return
            if msg.run_id != self._run_id:
                switched = self._run_id is not None
                self._switch_run(msg.run_id)
            if msg.seq <= self._announce_seq_of_run:
                return
            self._announce_seq_of_run = msg.seq
            if msg.playout_latency_ns is not None and msg.playout_latency_ns != self._playout_latency_ns:
                self._playout_latency_ns = msg.playout_latency_ns
                self._playout_effective_seq = msg.playout_effective_seq
            self._operator_announcement = msg
            self._t_operator_announcement_ns = t_ns
            taken_now = self._t_run_taken_ns is None
            if taken_now:
                self._t_run_taken_ns = t_ns
        if taken_now:
            self.publish_announcement()  # tell the operator at once that its run is the current one
        if switched:
            # a new operator process may run on another host or after a clock step: its offset is learnt
            # afresh (about 2 s, uncompensated meanwhile) instead of the previous run's being used for it
            with self._clock_lock:
                self._estimator.reset()
                self._clock_fit = None
            log.warning("operator restarted (new run %s): only its commands are executed from now on; the clock "
                        "offset estimate restarts", self._run_tag)  # fmt: skip

    def _introduce(self, t_ns: int) -> None:
        """An operator that does not know this robot process yet: announce it now (at most every 0.2 s), so
        that its next announcement can name this robot's run."""
        if self._t_introduced_ns is None or t_ns - self._t_introduced_ns >= 200_000_000:
            self._t_introduced_ns = t_ns
            self.publish_announcement()

    def _check_playout_latency(self, msg: Announcement) -> None:
        """The announced L must lie in [0, max_playout_latency_s] and, within a run, change only at a later
        announced frame boundary (``playout_effective_seq``)."""
        lat = msg.playout_latency_ns
        if lat is None:
            return
        if lat > self.config.max_playout_latency_s * 1e9:
            raise ValidationError(
                f"playout latency {lat * 1e-9:.3f} s above the robot's limit of {self.config.max_playout_latency_s} s "
                "(raise it with the robot's --max-playout-latency-s if the round trip really needs it)",
                reason="playout_latency_range",
            )
        with self._lock:
            same_run = msg.run_id == self._run_id
            cur, cur_eff = self._playout_latency_ns, self._playout_effective_seq
        if same_run and cur is not None and lat != cur:
            if msg.playout_effective_seq is None or (cur_eff is not None and msg.playout_effective_seq <= cur_eff):
                raise ValidationError(
                    f"playout latency change {cur * 1e-9:.3f} -> {lat * 1e-9:.3f} s without a later frame boundary "
                    f"(playout_effective_seq {msg.playout_effective_seq}, current {cur_eff})",
                    reason="playout_latency_change",
                )

    def playout_latency_ns(self) -> int | None:
        """The current run's announced fixed playout latency L [ns] (the robot's tau_b_hat), None until known."""
        with self._lock:
            return self._playout_latency_ns

    def current_run(self) -> str:
        """The public tag of the current operator run ("" before the first announcement)."""
        with self._lock:
            return self._run_tag

    def operator_announcement(self) -> tuple[Announcement, int] | None:
        """The newest operator announcement and its arrival time (robot clock) [ns], None until one came."""
        with self._lock:
            if self._operator_announcement is None or self._t_operator_announcement_ns is None:
                return None
            return self._operator_announcement, self._t_operator_announcement_ns

    def _on_estop_sample(self, sample: zenoh.Sample) -> None:
        t_ns = self.clock.now_ns()
        try:
            check_payload_size("estop", len(sample.payload))
            env = open_envelope(EmergencyStop, sample.payload.to_bytes())
            with self._lock:
                seen = (env.run_id, env.seq) in self._estop_seen
                lane = "current" if env.run_id == self._run_id else "other"
            if seen:
                return  # a resend of a stop already acted upon
            then = self._admit(env, lane, estop=True)
            msg = env.message()
            if then is not None:
                then(msg)
        except (DecodeError, ValidationError) as e:
            self._rejected_other.reject(f"estop_{e.reason}", str(e))
            return
        except Exception as e:
            self._rejected_other.reject("estop_error", repr(e))
            return
        with self._lock:
            if (msg.run_id, msg.seq) in self._estop_seen:
                return
            self._estop_seen[(msg.run_id, msg.seq)] = None
            while len(self._estop_seen) > 4096:
                self._estop_seen.popitem(last=False)
            item = ReceivedEStop(msg, t_ns, run_tag(msg.run_id), msg.run_id == self._run_id)
            self._estops.append(item)
        if self._on_estop is not None:
            try:
                self._on_estop(msg, t_ns)
            except Exception as e:
                log.error("emergency stop callback failed: %r", e)

    def poll_estops(self) -> list[ReceivedEStop]:
        """New emergency stop messages (each (run, seq) once, with its arrival time on the robot clock)."""
        with self._lock:
            items = list(self._estops)
            self._estops.clear()
        return items

    # ------------------------------------------------------------------ outgoing
    def publish_frame(self, frame: VideoFrame) -> None:
        """Queue a video frame for sending; never blocks. Its ``clock`` field is set to the current estimate.

        Latest-only per camera: if the previous frame of that camera has not left yet, it is replaced
        (counted as ``frames_superseded``).
        """
        self._mailbox.put(frame.camera, frame)

    def _video_sender(self) -> None:
        while not self._closed.is_set():
            for frame in self._mailbox.take(timeout_s=0.2):
                try:
                    pub = self._pub_video.get(frame.camera)
                    if pub is None:
                        pub = self._session.declare_publisher(
                            self.keys.video(frame.camera),
                            priority=zenoh.Priority.DATA_LOW,
                            congestion_control=zenoh.CongestionControl.DROP,
                        )
                        self._pub_video[frame.camera] = pub
                    pub.put(dataclasses.replace(frame, clock=self.clock_estimate()).encode())
                    self._n_frames_sent += 1
                except Exception as e:
                    self._n_publish_errors += 1
                    log.warning("video frame not sent: %r", e)

    def publish_telemetry(self, telemetry: Telemetry) -> None:
        """Publish telemetry now (small; DROP congestion control, so it does not block on a slow link)."""
        try:
            self._pub_telemetry.put(telemetry.encode())
            self._n_telemetry_sent += 1
        except Exception as e:
            self._n_publish_errors += 1
            log.debug("telemetry put failed: %r", e)

    def publish_announcement(
        self, status: str | None = None, info: dict[str, float | int | str] | None = None
    ) -> Announcement:
        """Publish the robot's announcement now (and remember status/info for the periodic ones).

        The current clock estimate is added to ``info`` (clock_theta_ns, clock_theta_std_ns, clock_converged).
        """
        with self._lock:
            if status is not None:
                self._announce_status = status
            if info is not None:
                self._announce_info = dict(info)
            seq = self._announce_seq
            self._announce_seq += 1
            status_now, info_now = self._announce_status, dict(self._announce_info)
        c = self.clock_estimate()
        info_now.update(clock_theta_ns=c.theta_ns, clock_theta_std_ns=c.theta_std_ns, clock_converged=int(c.converged),
                        operator_run=self.current_run())  # fmt: skip
        msg = Announcement(station="robot", seq=seq, t_ns=self.clock.now_ns(), run_id=self.run_id, status=status_now,
                           info=info_now)  # fmt: skip
        try:
            self._pub_announce.put(msg.encode())
        except Exception as e:
            self._n_publish_errors += 1
            log.debug("announcement put failed: %r", e)
        return msg

    def _background(self) -> None:
        """Pings at ping_rate_hz and periodic announcements, paced on the monotonic clock."""
        cfg = self.config
        ping_period_ns = int(1e9 / cfg.ping_rate_hz) if cfg.ping_rate_hz > 0 else None
        ann_period_ns = int(cfg.announce_period_s * 1e9) if cfg.announce_period_s > 0 else None
        now = time.monotonic_ns()
        t_startup_end = now + int(cfg.startup_s * 1e9)
        next_ping = now
        next_ann = now
        while not self._closed.is_set():
            now = time.monotonic_ns()
            if ping_period_ns is not None and now >= next_ping:
                self.tick()
                next_ping += ping_period_ns
                if next_ping < now:  # fell behind (machine busy): do not burst
                    next_ping = now + ping_period_ns
            if ann_period_ns is not None and now >= next_ann:
                self.publish_announcement()
                next_ann = now + (ann_period_ns if now >= t_startup_end else min(ann_period_ns, int(cfg.startup_announce_s * 1e9)))
            wake = min(
                next_ping if ping_period_ns is not None else now + 10**9,
                next_ann if ann_period_ns is not None else now + 10**9,
            )
            self._closed.wait(max(0.0, (wake - time.monotonic_ns()) * 1e-9))

    # ------------------------------------------------------------------ stats
    def rejected_total(self) -> int:
        """Every payload refused so far, on all keys (cheap: the control loop reads it every tick)."""
        return self._rejected.total + self._rejected_other.total

    def stats(self) -> dict[str, Any]:
        """Counters and delay statistics (JSON-serialisable)."""
        c = self.clock_estimate()
        with self._lock:
            out: dict[str, Any] = {
                "commands_received": self._n_received,
                "commands_rejected": self._rejected.counts(),
                "commands_rejected_total": self._rejected.total,
                "commands_duplicates": self._n_duplicates,
                "commands_out_of_order": self._n_out_of_order,
                "commands_queue_overflow": self._n_queue_overflow,
                "operator_restarts": self._n_operator_restarts,
                "operator_run": self._run_tag,
                "newest_seq": self._newest_seq,
                "other_rejected": self._rejected_other.counts(),
                "pings_sent": self._n_pings,
                "pongs_received": self._n_pongs,
                "pongs_unmatched": self._n_pongs_unmatched,
                "clock_steps_detected": self._n_clock_steps,
                "clock_step_times_ns": list(self._clock_step_times_ns),
                "clock_samples": 0 if self._clock_fit is None else self._clock_fit.n_samples,
                "playout_latency_ns": self._playout_latency_ns,
                "frames_sent": self._n_frames_sent,
                "frames_superseded": self._mailbox.superseded,
                "telemetry_sent": self._n_telemetry_sent,
                "publish_errors": self._n_publish_errors,
            }
        out["clock"] = {
            "theta_ns": c.theta_ns,
            "theta_std_ns": c.theta_std_ns,
            "converged": c.converged,
            "drift_ppm": c.drift_ppm,
        }
        out["tau_f_ms"] = self._tau_f_ms.summary()
        out["round_trip_ms"] = self._rtt_ms.summary()
        return out

