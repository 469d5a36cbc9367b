"""The robot station's session recording (MCAP through :class:`shared.session_recorder.SessionRecorder`).

What is recorded (the robot clock as ``log_time`` [ns]), on the shared recorder's topics:

- ``/session``: metadata (``station: "robot"``, policy, scene, versions, library path, command line);
- ``/command``: every command received (``seq``, ``t_operator_ns``, ``values``) with its ``t_arrival_ns`` and
  ``out_of_order`` flag (arrival - send is the measured one-way delay plus the clock offset, in ``/clock``);
- ``/telemetry``: every control tick as executed: ``t_robot_ns``, ``reference`` (20,), hands, CoM, ``q`` (32
  joints, :data:`robot_station.model.JOINT_NAMES` order) and ``info`` (mode, blend weight, predictions' facts
  such as ``tau_f_s``/``horizon_s``, deadman and e-stop states); ``t_arrival_ns`` = ``t_robot_ns``;
- ``/clock``: the clock offset estimate whenever it changes;
- ``/hands`` and ``/tf``: every tick's measured hands and the hand references executed, by name for Foxglove's
  Plot panel and as frames for its 3D panel (:mod:`shared.foxglove_messages`);
- ``/video/<camera>``: every rendered frame's JPEG bytes as they were sent, as ``foxglove.CompressedImage``;
- ``/stats``: the final loop and link statistics (absent if the process was killed);
- ``/link_stats``: the link's counters (commands received, duplicates, rejected by reason, ...) every
  ``period_s`` once :meth:`RobotRecorder.watch_link` is called, so a killed station's recording still has them
  up to about its last second.

Writing happens in a thread of its own behind a bounded queue (``max_pending`` items, 20 000 by default:
about 1.5 s of ticks, commands and frames at full rate); when the disk cannot keep up the newest items are
dropped and counted (``dropped``) rather than delaying the control loop. The recorder flushes at least every
second, so a killed station loses at most about the last second; a stopped one (SIGINT, SIGTERM: the station
returns and closes it) loses nothing. With a :class:`shared.foxglove_live.FoxgloveLive` every message is also
served live to the Foxglove app (then the file is optional).
"""

from __future__ import annotations

import logging
import queue
import threading
from typing import TYPE_CHECKING, Any, Callable, Mapping

from shared.channels import LEFT_HAND, RIGHT_HAND, channel_indices
from shared.errors import ConfigError

if TYPE_CHECKING:
    from shared.foxglove_live import FoxgloveLive

__all__ = ["RobotRecorder"]

log = logging.getLogger(__name__)

_L_REF, _R_REF = channel_indices(LEFT_HAND), channel_indices(RIGHT_HAND)


class RobotRecorder:
    """Records the robot station's session (module docstring). Thread-safe producers; use as a context manager.

    Args:
        path: the .mcap file, or None for none (``live`` only).
        meta: the ``/session`` message (policy, scene, profile, versions, ...).
        max_pending: bound of the queue in front of the writer thread [items].
        live: a Foxglove live server that gets every message too (stopped by :meth:`close`).
    """

    def __init__(self, path: str | None, meta: Mapping[str, Any], *, max_pending: int = 20_000,
                 live: "FoxgloveLive | None" = None) -> None:  # fmt: skip
        from shared.session_recorder import SessionRecorder

        if max_pending < 100:
            raise ConfigError(f"max_pending must be >= 100, got {max_pending!r}")
        self._rec = SessionRecorder(path, live=live)
        self._q: queue.Queue = queue.Queue(maxsize=max_pending)
        self.dropped = 0
        self._last_clock: tuple | None = None
        self._closing = threading.Event()
        self._watchers: list[threading.Thread] = []
        self._thread = threading.Thread(target=self._run, name="robot-recorder", daemon=True)
        self._thread.start()
        self._put(("json", "/session", 0, {"station": "robot", **dict(meta)}))

    def _put(self, item: tuple) -> None:
        try:
            self._q.put_nowait(item)
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        while True:
            item = self._q.get()
            if item is None:
                return
            try:
                if item[0] == "json":
                    self._rec.write(item[1], item[2], item[3])
                elif item[0] == "hands":
                    _, t, ref, l_hand, r_hand = item
                    self._rec.write_hands(t, t, l_hand=l_hand, r_hand=r_hand, l_hand_ref=ref[_L_REF], r_hand_ref=ref[_R_REF])
                else:
                    _, camera, t, jpeg, t_capture, seq = item
                    self._rec.write_jpeg(camera, t, jpeg, t_capture_ns=t_capture, seq=seq)
            except Exception as e:  # a full disk must not stop the robot
                self.dropped += 1
                log.warning("recording: %r", e)

    # -- producers -------------------------------------------------------------------------------------------
    def on_commands(self, commands: list) -> None:
        """Commands as received from the link (``ReceivedCommand``)."""
        for c in commands:
            self._put(("json", "/command", int(c.t_arrival_ns), {
                "seq": int(c.seq), "t_operator_ns": int(c.t_operator_ns), "values": c.values.tolist(),
                "t_arrival_ns": int(c.t_arrival_ns), "out_of_order": bool(getattr(c, "out_of_order", False))}))

    def on_tick(self, res: Any) -> None:
        """One :class:`robot_station.station.TickResult`."""
        self._put(("json", "/telemetry", int(res.t_robot_ns), {
            "seq": int(res.reference_seq), "t_robot_ns": int(res.t_robot_ns), "t_arrival_ns": int(res.t_robot_ns),
            "reference": res.reference.tolist(), "l_hand": res.l_hand.tolist(), "r_hand": res.r_hand.tolist(),
            "com": res.com.tolist(), "q": res.q.tolist(), "reference_source": res.source, "info": dict(res.info)}))
        self._put(("hands", int(res.t_robot_ns), res.reference.copy(), res.l_hand.copy(), res.r_hand.copy()))

    def on_clock(self, t_robot_ns: int, theta_ns: int | None, theta_std_ns: int | None, converged: bool) -> None:
        key = (theta_ns, theta_std_ns, bool(converged))
        if key != self._last_clock:
            self._last_clock = key
            self._put(("json", "/clock", int(t_robot_ns), {"theta_ns": theta_ns, "theta_std_ns": theta_std_ns,
                                                          "converged": bool(converged), "t_robot_ns": int(t_robot_ns)}))  # fmt: skip

    def on_frame(self, frame: Any) -> None:
        """One rendered :class:`robot_station.cameras.Frame` (its JPEG bytes as they are)."""
        self._put(("jpeg", frame.camera, int(frame.t_capture_ns), bytes(frame.jpeg), int(frame.t_capture_ns), int(frame.seq)))

    def watch_link(self, stats: Callable[[], Mapping[str, Any]], now_ns: Callable[[], int], *,
                   period_s: float = 1.0) -> None:
        """Record ``stats()`` (e.g. :meth:`robot_station.command_link.RobotLink.stats`) on ``/link_stats`` every
        ``period_s`` [s] from a thread of the recorder's own (never the control loop), stamped ``now_ns()``
        [ns, robot clock], until :meth:`close`.
        """
        if not 0.05 <= period_s <= 60.0:
            raise ConfigError(f"period_s = {period_s!r} must be in [0.05, 60] s")

        def run() -> None:
            while not self._closing.wait(period_s):
                try:
                    self._put(("json", "/link_stats", int(now_ns()), dict(stats())))
                except Exception as e:  # a failing statistics call must not stop the recording
                    log.warning("recording link statistics: %r", e)

        t = threading.Thread(target=run, name="robot-recorder-link", daemon=True)
        t.start()
        self._watchers.append(t)

    def on_stats(self, t_robot_ns: int, stats: Mapping[str, Any]) -> None:
        self._put(("json", "/stats", int(t_robot_ns), {**dict(stats), "recording_dropped": self.dropped}))

    def close(self) -> None:
        """Write what is queued, then the file's summary."""
        self._closing.set()
        for t in self._watchers:
            t.join(timeout=5.0)
        try:
            self._q.put(None, timeout=5.0)
        except queue.Full:
            pass
        self._thread.join(timeout=30.0)
        self._rec.close()

    def __enter__(self) -> "RobotRecorder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
