"""The robot's end of the teleoperation link: commands in, video and telemetry out, and the clock estimate.

:class:`RobotLink` wraps one Zenoh session. It

- receives operator commands, decodes them strictly, validates them
  (:func:`shared.channels.validate_command_vector`, plus an optional ``verify`` hook, e.g. a signature
  check), drops duplicates by sequence number, stamps the arrival on the robot clock and queues them for
  :meth:`RobotLink.poll` (bounded; the oldest are dropped and counted if nobody polls);
- runs the clock-synchronisation pinger (robot -> operator pings, at most 20 Hz) and owns the offset
  estimate (:mod:`shared.clock_sync`; theta = operator clock - robot clock; every valid command also serves
  as a one-way forward sample), which it shares with the operator
  in every video frame and robot announcement so both sides convert times with the same number;
- receives the operator's announcements (its fixed playout latency L, which the robot uses as tau_b_hat)
  and emergency stops;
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
from collections import deque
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
    decode,
    decode_as,
)

__all__ = ["ReceivedCommand", "RobotLinkConfig", "RobotLink"]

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
    """

    seq: int
    t_operator_ns: int
    values: np.ndarray
    t_arrival_ns: int
    out_of_order: bool


@dataclass(frozen=True)
class RobotLinkConfig:
    """Settings of :class:`RobotLink`.

    Attributes:
        ping_rate_hz: clock pings per second (at most 20 Hz); 0 disables the background pinger (call
            :meth:`RobotLink.tick` yourself).
        ping_timeout_s: a ping unanswered this long is forgotten (counted as lost) [s].
        announce_period_s: the robot announcement is re-published this often [s] (0: only on request).
        queue_len: most commands held between two polls (the oldest are dropped beyond).
        dedup_window: sequence numbers remembered for duplicate detection.
        log_period_s: shortest interval between two log lines of one rejection reason [s].
        clock_sync: the offset estimator's settings.
    """

    ping_rate_hz: float = 20.0
    ping_timeout_s: float = 10.0
    announce_period_s: float = 1.0
    queue_len: int = 4096
    dedup_window: int = 8192
    log_period_s: float = 5.0
    clock_sync: ClockSyncConfig = dataclasses.field(default_factory=ClockSyncConfig)

    def __post_init__(self) -> None:
        if not 0.0 <= self.ping_rate_hz <= MAX_PING_RATE_HZ:
            raise ConfigError(f"ping_rate_hz = {self.ping_rate_hz!r} must be in [0, {MAX_PING_RATE_HZ}] Hz")
        if not self.ping_timeout_s > 0:
            raise ConfigError(f"ping_timeout_s = {self.ping_timeout_s!r} must be > 0 s")
        if self.announce_period_s < 0:
            raise ConfigError(f"announce_period_s = {self.announce_period_s!r} must be >= 0 s")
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
        verify: optional extra check of a decoded command (e.g. its signature); raise
            :class:`shared.errors.ValidationError` to reject it (``reason`` is counted).
        on_estop: optional callback run in the Zenoh thread for every new emergency stop message (keep it
            short); stops are also queued for :meth:`poll_estops`.
        verify_estop: optional check of a decoded emergency stop (e.g. its signature, so that a relay cannot
            forge a reset); raise :class:`shared.errors.ValidationError` to reject it (counted as
            ``estop_<reason>``).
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
        self._verify_estop = verify_estop
        self._on_estop = on_estop
        self._on_clock_sample = on_clock_sample
        self._lock = threading.Lock()
        self._closed = threading.Event()

        # commands
        self._queue: deque[ReceivedCommand] = deque()
        self._seen: set[int] = set()
        self._seen_order: deque[int] = deque()
        self._newest_seq = -1
        self._newest_t_operator_ns: int | None = None
        self._max_t_operator_ns: int | None = None  # latest send time accepted in this operator run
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
        self._rtt_ms = WindowStats(1024)

        # operator announcements and stops
        self._operator_announcement: Announcement | None = None
        self._t_operator_announcement_ns: int | None = None
        self._estops: deque[tuple[EmergencyStop, int]] = deque(maxlen=256)
        self._estop_seen: set[int] = set()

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
            msg = decode_as(Command, sample.payload.to_bytes())
            values = validate_command_vector(msg.values)
            if self._verify is not None:
                self._verify(msg)
        except (DecodeError, ValidationError) as e:
            self._rejected.reject(e.reason, str(e))
            return
        except Exception as e:  # a verify hook or a bug must never take the link down
            self._rejected.reject("error", repr(e))
            return
        values = np.array(values, dtype=np.float64)
        values.setflags(write=False)
        operator_restarted = False
        with self._lock:
            seq = msg.seq
            if 0 <= seq <= self._newest_seq and self._max_t_operator_ns is not None and msg.t_operator_ns > self._max_t_operator_ns:
                # an old sequence number sent later than every accepted command: within one run the operator's
                # send times grow with seq, so this is a restarted operator counting from 0 again (without this,
                # its first commands would be dropped as duplicates of the previous run)
                self._n_operator_restarts += 1
                operator_restarted = True
                self._seen.clear()
                self._seen_order.clear()
                self._newest_seq = -1
                self._max_t_operator_ns = None
            if seq in self._seen:
                self._n_duplicates += 1
                return
            if self._newest_seq >= 0 and seq < self._newest_seq - self.config.dedup_window:
                # far older than anything remembered: either an operator restart (its clock moved on) or a
                # replay we can no longer check
                if self._newest_t_operator_ns is not None and msg.t_operator_ns > self._newest_t_operator_ns:
                    self._n_operator_restarts += 1
                    operator_restarted = True
                    self._seen.clear()
                    self._seen_order.clear()
                    self._newest_seq = -1
                    self._max_t_operator_ns = None
                else:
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
                self._newest_t_operator_ns = msg.t_operator_ns
            if self._max_t_operator_ns is None or msg.t_operator_ns > self._max_t_operator_ns:
                self._max_t_operator_ns = msg.t_operator_ns
            self._n_received += 1
            if len(self._queue) >= self.config.queue_len:
                self._queue.popleft()
                self._n_queue_overflow += 1
            self._queue.append(ReceivedCommand(seq, msg.t_operator_ns, values, t_arrival_ns, out_of_order))
        if operator_restarted:
            # a new operator process may run on another host or after a clock step: its offset is learnt
            # afresh (about 2 s, uncompensated meanwhile) instead of the previous run's being used for it
            with self._clock_lock:
                self._estimator.reset()
                self._clock_fit = None
            log.warning("operator restarted: the clock offset estimate restarts")
        # every command is also a one-way forward sample for the clock estimate (f - theta)
        self._estimator.add_forward_one_way(t_arrival_ns, t_arrival_ns - msg.t_operator_ns)
        fit = self._clock_fit
        theta = fit.at(t_arrival_ns).theta_ns if fit is not None else None
        if theta is not None:
            # tau_f = arrival (robot clock) - send time converted to the robot clock
            self._tau_f_ms.add((t_arrival_ns - (msg.t_operator_ns - theta)) * 1e-6)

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
            msg = decode_as(ClockPong, sample.payload.to_bytes())
        except DecodeError as e:
            self._rejected_other.reject(f"pong_{e.reason}", str(e))
            return
        with self._lock:
            t1 = self._pending_pings.pop(msg.seq, None)
            if t1 is None or t1 != msg.t1_ns:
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
            log.warning("clock step detected: the offset estimate restarted")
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
            msg = decode(sample.payload.to_bytes())
            if not isinstance(msg, Announcement) or msg.station != "operator":
                raise DecodeError("not an operator announcement on the operator's key", reason="wrong_type")
        except DecodeError as e:
            self._rejected_other.reject(f"announcement_{e.reason}", str(e))
            return
        with self._lock:
            self._operator_announcement = msg
            self._t_operator_announcement_ns = t_ns

    def playout_latency_ns(self) -> int | None:
        """The operator's announced fixed playout latency L [ns] (the robot's tau_b_hat), None until known."""
        with self._lock:
            a = self._operator_announcement
        return None if a is None else a.playout_latency_ns

    def operator_announcement(self) -> tuple[Announcement, int] | None:
        """The newest operator announcement and its arrival time (robot clock) [ns], None until one came."""
        with self._lock:
            if self._operator_announcement is None or self._t_operator_announcement_ns is None:
                return None
            return self._operator_announcement, self._t_operator_announcement_ns

    def _on_estop_sample(self, sample: zenoh.Sample) -> None:
        t_ns = self.clock.now_ns()
        try:
            msg = decode_as(EmergencyStop, sample.payload.to_bytes())
            if self._verify_estop is not None:
                self._verify_estop(msg)
        except (DecodeError, ValidationError) as e:
            self._rejected_other.reject(f"estop_{e.reason}", str(e))
            return
        with self._lock:
            if msg.seq in self._estop_seen:
                return
            self._estop_seen.add(msg.seq)
            if len(self._estop_seen) > 4096:
                self._estop_seen = set(sorted(self._estop_seen)[-2048:])
            self._estops.append((msg, t_ns))
        if self._on_estop is not None:
            try:
                self._on_estop(msg, t_ns)
            except Exception as e:
                log.error("emergency stop callback failed: %r", e)

    def poll_estops(self) -> list[tuple[EmergencyStop, int]]:
        """New emergency stop messages (each once, with its arrival time on the robot clock [ns])."""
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
        info_now.update(clock_theta_ns=c.theta_ns, clock_theta_std_ns=c.theta_std_ns, clock_converged=int(c.converged))
        msg = Announcement(station="robot", seq=seq, t_ns=self.clock.now_ns(), status=status_now, info=info_now)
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
                next_ann = now + ann_period_ns
            wake = min(
                next_ping if ping_period_ns is not None else now + 10**9,
                next_ann if ann_period_ns is not None else now + 10**9,
            )
            self._closed.wait(max(0.0, (wake - time.monotonic_ns()) * 1e-9))

    # ------------------------------------------------------------------ stats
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
                "newest_seq": self._newest_seq,
                "other_rejected": self._rejected_other.counts(),
                "pings_sent": self._n_pings,
                "pongs_received": self._n_pongs,
                "pongs_unmatched": self._n_pongs_unmatched,
                "clock_steps_detected": self._n_clock_steps,
                "clock_samples": 0 if self._clock_fit is None else self._clock_fit.n_samples,
                "playout_latency_ns": (
                    None if self._operator_announcement is None else self._operator_announcement.playout_latency_ns
                ),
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

