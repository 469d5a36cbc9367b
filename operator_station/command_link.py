"""The operator's end of the teleoperation link: commands out; video, telemetry and the clock estimate in.

:class:`OperatorLink` wraps one Zenoh session. It

- sends commands (:meth:`OperatorLink.send_command` assigns the sequence number and stamps the operator clock),
  at high priority and with express delivery;
- answers the robot's clock pings immediately inside the subscriber callback (t2 taken on receipt, t3 just
  before the put), so the exchange measures the network and not this station's loop;
- receives video frames and telemetry into bounded latest-first queues (or hands them to a callback), robot
  announcements, and the robot's clock estimate (carried in every video frame and robot announcement;
  theta = operator clock - robot clock), so both sides convert times with the same number;
- announces the operator station with its fixed playout latency L (the robot's tau_b_hat), and re-announces
  by itself at least every ``auto_announce_s`` while it sends (the robot executes commands of the run whose
  announcement arrived last: a link that only sends commands must still be announced).

Every operator process start is a new **run** (:attr:`OperatorLink.run_id`, random, inside the signed part of
every command, stop, pong and announcement); the robot acknowledges stops by (run tag, seq), so a restarted
operator never takes the previous run's acknowledgement for its own (:meth:`OperatorLink.estop_acknowledged`).

Every rejected payload is counted by reason and logged at a limited rate; nothing a peer sends can raise
into the caller.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import zenoh

from shared.channels import validate_command_vector
from shared.clock import Clock
from shared.errors import ConfigError, DecodeError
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
    check_payload_size,
    decode_as,
    new_run_id,
    run_tag,
)

__all__ = ["OperatorLinkConfig", "OperatorLink", "ReceivedFrame"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class ReceivedFrame:
    """A video frame as it arrived.

    Attributes:
        frame: the decoded frame (its ``clock`` is the robot's estimate when it was sent).
        t_arrival_ns: operator clock at arrival [ns].
    """

    frame: VideoFrame
    t_arrival_ns: int


@dataclass(frozen=True)
class OperatorLinkConfig:
    """Settings of :class:`OperatorLink`.

    Attributes:
        frame_queue_len: most frames held between two polls (the oldest are dropped and counted beyond).
        telemetry_queue_len: most telemetry messages held between two polls.
        log_period_s: shortest interval between two log lines of one rejection reason [s].
        auto_announce_s: the link re-publishes its last announcement when it sends a command or a pong and
            has not announced for this long [s].
        startup_announce_s: the same interval during the link's first ``startup_s`` (an announcement sent
            before the routes to the robot exist is lost, and the robot refuses the run's commands until one
            arrives) [s].
        startup_s: see ``startup_announce_s`` [s].
    """

    frame_queue_len: int = 64
    telemetry_queue_len: int = 512
    log_period_s: float = 5.0
    auto_announce_s: float = 1.0
    startup_announce_s: float = 0.2
    startup_s: float = 5.0

    def __post_init__(self) -> None:
        if self.frame_queue_len < 1 or self.telemetry_queue_len < 1:
            raise ConfigError("frame_queue_len and telemetry_queue_len must be >= 1")
        if not self.auto_announce_s > 0 or not self.startup_announce_s > 0 or self.startup_s < 0:
            raise ConfigError("auto_announce_s and startup_announce_s must be > 0 s, startup_s >= 0 s")


class OperatorLink:
    """The operator's side of the link (see the module docstring). Use as a context manager.

    Args:
        session: an open Zenoh session (the caller owns it).
        keys: the key expressions of the robot being driven.
        clock: the operator's clock.
        config: settings.
        on_frame: optional callback run in the Zenoh thread for each valid frame (keep it short); when given,
            frames are not queued.
        sign: optional function returning (key_id, signature) for a command, stop, pong or announcement
            about to be sent (:class:`shared.command_auth.CommandSigner`).
        run_id: this run's id (default: a fresh random one, :func:`shared.messages.new_run_id`).
    """

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        clock: Clock,
        *,
        config: OperatorLinkConfig | None = None,
        on_frame: Callable[[ReceivedFrame], object] | None = None,
        sign: Callable[[Any], tuple[str, bytes]] | None = None,
        run_id: str | None = None,
    ) -> None:
        self.config = config or OperatorLinkConfig()
        self.keys = keys
        self.clock = clock
        self._session = session
        self._on_frame = on_frame
        self._sign = sign
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._closed = False
        self.run_id = run_id or new_run_id()
        #: the public tag of this run, as the robot names it in acknowledgements
        self.run_tag = run_tag(self.run_id)
        self._last_announce: dict[str, Any] = {"playout_latency_ns": None, "playout_effective_seq": None,
                                               "status": "starting", "info": {}}  # fmt: skip
        self._t_announced_mono_ns: int | None = None
        self._t_start_mono_ns = time.monotonic_ns()
        self._robot_run = ""

        self._seq = 0
        self._estop_seq = 0
        self._announce_seq = 0
        self._n_sent = 0
        self._n_pongs = 0
        self._n_frames = 0
        self._n_frames_dropped = 0
        self._n_telemetry = 0
        self._n_telemetry_dropped = 0
        self._n_publish_errors = 0
        self._frames: deque[ReceivedFrame] = deque()
        self._telemetry: deque[tuple[Telemetry, int]] = deque()
        self._robot_announcement: tuple[Announcement, int] | None = None
        self._robot_clock: ClockState | None = None
        self._rejected = RejectionCounter(log, "message", log_period_s=self.config.log_period_s)
        self._frame_age_ms = WindowStats(2048)

        rt = zenoh.Priority.REAL_TIME
        self._pub_command = session.declare_publisher(
            keys.command, priority=rt, express=True, congestion_control=zenoh.CongestionControl.DROP
        )
        self._pub_estop = session.declare_publisher(
            keys.estop, priority=rt, express=True, congestion_control=zenoh.CongestionControl.BLOCK
        )
        self._pub_pong = session.declare_publisher(
            keys.clock_pong,
            priority=zenoh.Priority.INTERACTIVE_HIGH,
            express=True,
            congestion_control=zenoh.CongestionControl.DROP,
        )
        self._pub_announce = session.declare_publisher(
            keys.announce_operator, priority=zenoh.Priority.DATA, congestion_control=zenoh.CongestionControl.DROP
        )
        self._subs = [
            session.declare_subscriber(keys.clock_ping, self._on_ping),
            session.declare_subscriber(keys.video_all, self._on_video),
            session.declare_subscriber(keys.telemetry, self._on_telemetry),
            session.declare_subscriber(keys.announce_robot, self._on_announcement),
        ]

    def __enter__(self) -> "OperatorLink":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Undeclare everything (the session stays open)."""
        if self._closed:
            return
        self._closed = True
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:
                pass
        for p in (self._pub_command, self._pub_estop, self._pub_pong, self._pub_announce):
            try:
                p.undeclare()
            except Exception:
                pass

    # ------------------------------------------------------------------ outgoing
    def _signed(self, msg: Any) -> Any:
        if self._sign is None:
            return msg
        key_id, sig = self._sign(msg)
        return dataclasses.replace(msg, key_id=key_id, signature=sig)

    def _keep_announced(self, *, now: bool = False) -> None:
        t, t_mono = self._t_announced_mono_ns, time.monotonic_ns()
        starting = t_mono - self._t_start_mono_ns < self.config.startup_s * 1e9
        period_s = self.config.startup_announce_s if starting else self.config.auto_announce_s
        if now or t is None or t_mono - t >= period_s * 1e9:
            self.announce(**self._last_announce)

    def send_command(self, values: np.ndarray, *, t_operator_ns: int | None = None) -> Command:
        """Validate and send one command; returns what was sent.

        Args:
            values: shape (N_CHANNELS,), :data:`shared.channels.CHANNEL_NAMES` order, SI units, robot frame.
            t_operator_ns: operator clock when the command's values were sampled [ns] (default: now).

        Raises:
            shared.errors.ValidationError: the values would be refused by the robot (shape, NaN, range).
        """
        v = validate_command_vector(values)
        self._keep_announced()
        with self._send_lock:
            seq = self._seq
            self._seq += 1
            t = self.clock.now_ns() if t_operator_ns is None else int(t_operator_ns)
            cmd = self._signed(Command(seq=seq, t_operator_ns=t, values=v, run_id=self.run_id))
            try:
                self._pub_command.put(cmd.encode())
                self._n_sent += 1
            except Exception as e:
                self._n_publish_errors += 1
                log.warning("command %d not sent: %r", seq, e)
        return cmd

    def send_estop(self, engage: bool = True) -> EmergencyStop:
        """Send an emergency stop (``engage=True``) or its explicit reset (``engage=False``).

        The robot acknowledges it by (run tag, seq): see :meth:`estop_acknowledged`.
        """
        with self._send_lock:
            seq = self._estop_seq
            self._estop_seq += 1
            msg = self._signed(EmergencyStop(seq=seq, t_operator_ns=self.clock.now_ns(), engage=engage, run_id=self.run_id))
            self._pub_estop.put(msg.encode())
        return msg

    def robot_took_run(self) -> bool:
        """Whether the robot's newest announcement names this run as its current one (it executes our commands)."""
        with self._lock:
            ra = self._robot_announcement
        return ra is not None and ra[0].info.get("operator_run") == self.run_tag

    def estop_acknowledged(self, ack_run: Any, ack_seq: Any, seq: int) -> bool:
        """Whether the robot's acknowledgement (``estop_ack_run``, ``estop_ack_seq`` of its telemetry) covers
        this run's stop or reset ``seq``: it must name this run and a seq at least as new."""
        return ack_run == self.run_tag and isinstance(ack_seq, int) and ack_seq >= seq

    def announce(
        self,
        playout_latency_ns: int | None = None,
        *,
        playout_effective_seq: int | None = None,
        status: str = "running",
        info: dict[str, float | int | str] | None = None,
    ) -> Announcement:
        """Publish the operator's announcement (its playout latency L [ns] is the robot's tau_b_hat).

        The first announcement of a run makes it the robot's current run.
        """
        with self._send_lock:
            seq = self._announce_seq
            self._announce_seq += 1
            self._last_announce = {"playout_latency_ns": playout_latency_ns, "playout_effective_seq": playout_effective_seq,
                                   "status": status, "info": dict(info or {})}  # fmt: skip
            self._t_announced_mono_ns = time.monotonic_ns()
        msg = self._signed(Announcement(
            station="operator",
            seq=seq,
            t_ns=self.clock.now_ns(),
            run_id=self.run_id,
            robot_run_id=self._robot_run,
            playout_latency_ns=None if playout_latency_ns is None else int(playout_latency_ns),
            playout_effective_seq=playout_effective_seq,
            status=status,
            info=dict(info or {}),
        ))
        try:
            self._pub_announce.put(msg.encode())
        except Exception as e:
            self._n_publish_errors += 1
            log.debug("announcement put failed: %r", e)
        return msg

    # ------------------------------------------------------------------ incoming
    def _on_ping(self, sample: zenoh.Sample) -> None:
        t2_ns = self.clock.now_ns()
        try:
            check_payload_size("clock_ping", len(sample.payload))
            ping = decode_as(ClockPing, sample.payload.to_bytes())
        except DecodeError as e:
            self._rejected.reject(f"ping_{e.reason}", str(e))
            return
        self._keep_announced()
        # t3 as late as possible before the put; it is signed, so the signature (about 50 us in secure mode)
        # passes between t3 and the put, which biases the offset estimate by half of that (about 25 us)
        t3_ns = self.clock.now_ns()
        pong = self._signed(ClockPong(seq=ping.seq, t1_ns=ping.t1_ns, t2_ns=t2_ns, t3_ns=max(t3_ns, t2_ns), run_id=self.run_id))
        try:
            self._pub_pong.put(pong.encode())
            with self._lock:
                self._n_pongs += 1
        except Exception as e:
            self._n_publish_errors += 1
            log.debug("pong put failed: %r", e)

    def _on_video(self, sample: zenoh.Sample) -> None:
        t_ns = self.clock.now_ns()
        try:
            check_payload_size("video_frame", len(sample.payload))
            frame = decode_as(VideoFrame, sample.payload.to_bytes())
        except DecodeError as e:
            self._rejected.reject(f"video_{e.reason}", str(e))
            return
        rf = ReceivedFrame(frame, t_ns)
        with self._lock:
            self._n_frames += 1
            if frame.clock.converged:
                self._robot_clock = frame.clock
            if self._on_frame is None:
                if len(self._frames) >= self.config.frame_queue_len:
                    self._frames.popleft()
                    self._n_frames_dropped += 1
                self._frames.append(rf)
        if frame.clock.converged:
            # capture -> arrival, both on the operator clock through the robot's estimate
            self._frame_age_ms.add((t_ns - (frame.t_capture_ns + frame.clock.theta_ns)) * 1e-6)
        if self._on_frame is not None:
            try:
                self._on_frame(rf)
            except Exception as e:
                log.error("frame callback failed: %r", e)

    def _on_telemetry(self, sample: zenoh.Sample) -> None:
        t_ns = self.clock.now_ns()
        try:
            check_payload_size("telemetry", len(sample.payload))
            msg = decode_as(Telemetry, sample.payload.to_bytes())
        except DecodeError as e:
            self._rejected.reject(f"telemetry_{e.reason}", str(e))
            return
        with self._lock:
            self._n_telemetry += 1
            if len(self._telemetry) >= self.config.telemetry_queue_len:
                self._telemetry.popleft()
                self._n_telemetry_dropped += 1
            self._telemetry.append((msg, t_ns))

    def _on_announcement(self, sample: zenoh.Sample) -> None:
        t_ns = self.clock.now_ns()
        try:
            check_payload_size("announcement", len(sample.payload))
            msg = decode_as(Announcement, sample.payload.to_bytes())
            if msg.station != "robot":
                raise DecodeError("not a robot announcement on the robot's key", reason="wrong_type")
        except DecodeError as e:
            self._rejected.reject(f"announcement_{e.reason}", str(e))
            return
        with self._lock:
            self._robot_announcement = (msg, t_ns)
            robot_restarted, self._robot_run = msg.run_id != self._robot_run, msg.run_id
            info = msg.info
            if int(info.get("clock_converged", 0)) and "clock_theta_ns" in info:
                self._robot_clock = ClockState(
                    theta_ns=int(info["clock_theta_ns"]),
                    theta_std_ns=int(info.get("clock_theta_std_ns", 0)),
                    converged=True,
                    t_robot_ns=msg.t_ns,
                )
        if robot_restarted:
            # a robot process we have not announced ourselves to (started or restarted): it executes our
            # commands only once an announcement naming its run has reached it, so announce now
            self._keep_announced(now=True)

    def poll_frames(self) -> list[ReceivedFrame]:
        """Frames received since the last poll, in arrival order (empty when an ``on_frame`` callback is set)."""
        with self._lock:
            items = list(self._frames)
            self._frames.clear()
        return items

    def poll_telemetry(self) -> list[tuple[Telemetry, int]]:
        """Telemetry received since the last poll with its arrival time on the operator clock [ns]."""
        with self._lock:
            items = list(self._telemetry)
            self._telemetry.clear()
        return items

    def robot_announcement(self) -> tuple[Announcement, int] | None:
        """The newest robot announcement and its arrival time (operator clock) [ns]."""
        with self._lock:
            return self._robot_announcement

    def clock_state(self) -> ClockState | None:
        """The robot's newest converged offset estimate (theta = operator - robot), None until one arrived."""
        with self._lock:
            return self._robot_clock

    def robot_to_operator_ns(self, t_robot_ns: int) -> int | None:
        """A robot clock time on the operator clock, with the robot's estimate (None until converged)."""
        c = self.clock_state()
        return None if c is None else int(t_robot_ns + c.theta_ns)

    def stats(self) -> dict[str, Any]:
        """Counters (JSON-serialisable)."""
        with self._lock:
            c = self._robot_clock
            out: dict[str, Any] = {
                "commands_sent": self._n_sent,
                "run": self.run_tag,
                "next_seq": self._seq,
                "pongs_sent": self._n_pongs,
                "frames_received": self._n_frames,
                "frames_dropped_queue": self._n_frames_dropped,
                "telemetry_received": self._n_telemetry,
                "telemetry_dropped_queue": self._n_telemetry_dropped,
                "robot_announced": self._robot_announcement is not None,
                "rejected": self._rejected.counts(),
                "publish_errors": self._n_publish_errors,
                "clock": None if c is None else {"theta_ns": c.theta_ns, "theta_std_ns": c.theta_std_ns},
            }
        out["frame_age_ms"] = self._frame_age_ms.summary()
        return out
