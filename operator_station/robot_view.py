"""What the operator station knows of the robot, and its emergency stops until the robot acknowledges them.

* :class:`RobotView`: the robot's mode and e-stop state from its telemetry (only the newest telemetry counts:
  one reordered by the link is not shown, or the display would flicker between old and new states) and its
  presence (:mod:`shared.presence`); every change is logged, kept (the last 256) and told to ``on_event``
  (``"robot"``: ``mode``, ``estop``, ``presence``).
* :class:`EStopSender`: a stop or reset is sent at once and repeated every ``resend_s`` until the robot's
  telemetry acknowledges it (``estop_ack_run`` names this run and ``estop_ack_seq`` reaches the message's
  seq), so a lost message does not leave the robot running; the acknowledgement times are kept (the last 64)
  and told to ``on_event`` (``"estop_sent"``: ``engage``, ``seq``, ``sent``; ``"estop_ack"``: ``engage``,
  ``ack_ms``, ``robot_estop``).

Time comes in as arguments (``now_mono_ns`` on the monotonic clock, arrival times on the operator clock).
"""

from __future__ import annotations

import logging
import queue
from collections import deque
from typing import Any, Callable, Protocol

from shared.messages import EmergencyStop, Telemetry

__all__ = ["RobotView", "EStopSender", "EventSink"]

log = logging.getLogger("operator_station.station")

#: ``on_event(kind, facts)``: what the station learns and does (the operator console shows it)
EventSink = Callable[[str, dict[str, Any]], None]


class _EStopLink(Protocol):
    def send_estop(self, engage: bool) -> EmergencyStop: ...

    def estop_acknowledged(self, ack_run: Any, ack_seq: Any, seq: int) -> bool: ...


class RobotView:
    """The robot's state as the operator sees it (module docstring)."""

    def __init__(self, event: EventSink) -> None:
        self._event = event
        self.seen: dict[str, Any] = {"mode": None, "estop": None, "presence": None, "announce_t": None, "t_robot_ns": None}
        #: bounded: the last 256 changes of the robot's state
        self.history: deque[dict[str, Any]] = deque(maxlen=256)

    def _changed(self, t_operator_ns: int, **changes: Any) -> None:
        self.seen.update(changes)
        s = self.seen
        self.history.append({"t_operator_ns": t_operator_ns, "mode": s["mode"], "estop": s["estop"], "presence": s["presence"]})
        log.info("robot: mode %s, e-stop %s, presence %s", s["mode"], s["estop"], s["presence"])
        self._event("robot", {"mode": s["mode"], "estop": s["estop"], "presence": s["presence"]})

    def on_telemetry(self, tel: Telemetry, t_arrival_ns: int) -> None:
        """One telemetry message (arrival on the operator clock [ns])."""
        mode, est = tel.info.get("mode"), tel.info.get("estop")
        last = self.seen["t_robot_ns"]
        # a much earlier robot clock is a restarted robot: its telemetry is the newest
        newest = last is None or tel.t_robot_ns >= last or tel.t_robot_ns < last - 60 * 10**9
        if not newest:
            return
        self.seen["t_robot_ns"] = tel.t_robot_ns
        if mode != self.seen["mode"] or est != self.seen["estop"]:
            self._changed(t_arrival_ns, mode=mode, estop=est)

    def on_announcement(self, t_announced: Any) -> bool:
        """Whether the robot's announcement stamped ``t_announced`` is new (then presence must hear of it)."""
        if t_announced == self.seen["announce_t"]:
            return False
        self.seen["announce_t"] = t_announced
        return True

    def on_presence(self, presence: Any, t_operator_ns: int) -> None:
        if presence != self.seen["presence"]:
            self._changed(t_operator_ns, presence=presence)


class EStopSender:
    """Emergency stops and resets, repeated until acknowledged (module docstring).

    Args:
        link: sends the messages and tells whether telemetry acknowledges one.
        resend_s: repeat period of an unacknowledged message [s].
        schedule: (seconds after start, engage) of the stops and resets to send by themselves (tests).
        event: ``on_event``.
    """

    def __init__(self, link: _EStopLink, resend_s: float, schedule: list[tuple[float, bool]], event: EventSink) -> None:
        self._link = link
        self._resend_ns = int(resend_s * 1e9)
        self._schedule = sorted(schedule)
        self._event = event
        #: the stop or reset not yet acknowledged
        self.pending: dict[str, Any] | None = None
        self.acknowledged: deque[dict[str, Any]] = deque(maxlen=64)

    def send(self, engage: bool, now_mono_ns: int, *, repeat: bool = False) -> None:
        m = self._link.send_estop(engage)
        pend = self.pending
        if not repeat or pend is None or pend["engage"] != engage:
            pend = {"engage": engage, "t_sent_ns": m.t_operator_ns, "sent": 0}
            log.warning("emergency stop %s sent (seq %d)", "ENGAGE" if engage else "RESET", m.seq)
        pend.update(seq=m.seq, sent=pend["sent"] + 1, next_mono=now_mono_ns + self._resend_ns)
        self.pending = pend
        self._event("estop_sent", {"engage": engage, "seq": m.seq, "sent": pend["sent"]})

    def poll(self, since_start_s: float, now_mono_ns: int, requests: "queue.SimpleQueue[bool] | None") -> None:
        """Send what is scheduled by now, what was requested, and the repeat that is due."""
        while self._schedule and since_start_s >= self._schedule[0][0]:
            self.send(self._schedule.pop(0)[1], now_mono_ns)
        while requests is not None:
            try:
                self.send(bool(requests.get_nowait()), now_mono_ns)
            except queue.Empty:
                break
        if self.pending is not None and now_mono_ns >= self.pending["next_mono"]:
            self.send(self.pending["engage"], now_mono_ns, repeat=True)

    def on_telemetry(self, tel: Telemetry, t_arrival_ns: int) -> None:
        """Only an acknowledgement naming this run counts (a restarted operator's seqs start at 0 again)."""
        pend = self.pending
        if pend is None or not self._link.estop_acknowledged(tel.info.get("estop_ack_run"), tel.info.get("estop_ack_seq"), pend["seq"]):
            return
        est = tel.info.get("estop")
        ack_ms = (t_arrival_ns - pend["t_sent_ns"]) * 1e-6
        self.acknowledged.append({"engage": pend["engage"], "t_sent_operator_ns": pend["t_sent_ns"],
                                  "t_ack_operator_ns": t_arrival_ns, "ack_ms": ack_ms,
                                  "messages_sent": pend["sent"], "robot_estop": est})  # fmt: skip
        log.warning("robot acknowledged the emergency %s after %.0f ms: e-stop %s",
                    "stop" if pend["engage"] else "reset", ack_ms, est)  # fmt: skip
        self._event("estop_ack", {"engage": pend["engage"], "ack_ms": ack_ms, "robot_estop": est})
        self.pending = None

    def unacknowledged(self) -> dict[str, Any] | None:
        p = self.pending
        return None if p is None else {"engage": p["engage"], "sent": p["sent"]}
