"""The ``browser`` input source: the person at the operator console drives the robot from a web page.

The console (:mod:`operator_station.console.server`) hands every WebSocket message to :meth:`BrowserInput.submit`
with its arrival time; the source checks it (:func:`~operator_station.inputs.browser_messages.parse_message`),
maps an input sample to a robot command at once (:class:`~operator_station.inputs.browser_pose.BrowserPoseMapper`:
human posture, then retargeting) and keeps the newest one. The station's 100 Hz loop calls :meth:`sample`, which
returns that command as it is (held, not interpolated: no waiting for the next sample) while it is fresh.

Input stops -- the tab is closed or the WebSocket drops (:meth:`disconnect`), or no input message arrived for
``input_timeout_s`` -- and :meth:`sample` returns None: the station then sends no command and the robot's
watchdog stops the robot as for a lost link. One connection controls at a time (the first one; the others may
watch and use the e-stop); its sequence numbers must increase. A refused message is counted by reason, logged
(the first of each reason, then one in 100) and dropped: it never reaches the robot.

Time: arrival and freshness are judged on the injected monotonic clock ``now_ns`` (never on the station's
clock, which may be offset or stepped).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from dataclasses import dataclass
from typing import Callable

import numpy as np

from operator_station.inputs.base import InputSource, register_source
from operator_station.inputs.browser_messages import MAX_MESSAGE_BYTES, EStopMessage, InputMessage, parse_message
from operator_station.inputs.browser_pose import BrowserPoseMapper
from shared.errors import ConfigError, DecodeError

__all__ = ["BrowserInputConfig", "BrowserInput", "HeldSample", "browser_source"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class BrowserInputConfig:
    """Settings of the browser source.

    Attributes:
        input_timeout_s: no input message for this long and the source has nothing (the station stops sending) [s].
        max_message_bytes: the largest WebSocket message accepted [bytes].
    """

    input_timeout_s: float = 0.5
    max_message_bytes: int = MAX_MESSAGE_BYTES

    def __post_init__(self) -> None:
        if not 0.02 <= self.input_timeout_s <= 10.0:
            raise ConfigError(f"input_timeout_s = {self.input_timeout_s!r} must be in [0.02, 10] s")
        if not 256 <= self.max_message_bytes <= 65536:
            raise ConfigError(f"max_message_bytes = {self.max_message_bytes!r} must be in [256, 65536]")


@dataclass(frozen=True, eq=False)
class HeldSample:
    """The newest accepted input and the command built from it.

    Attributes:
        seq: the page's sequence number.
        source: "pointer", "gamepad" or "xr".
        t_arrival_ns: arrival of its message at the station (monotonic clock) [ns].
        command: the robot command, shape (20,), CHANNEL_NAMES order, read-only.
    """

    seq: int
    source: str
    t_arrival_ns: int
    command: np.ndarray


class BrowserInput(InputSource):
    """Browser input held for the station's loop (module docstring).

    Args:
        config: the source's settings.
        mapper: input sample -> robot command (default: :class:`BrowserPoseMapper` with the default retargeting).
        now_ns: the monotonic clock [ns] (injected in tests).
    """

    def __init__(self, config: BrowserInputConfig | None = None, *, mapper: BrowserPoseMapper | None = None,
                 now_ns: Callable[[], int] = time.monotonic_ns) -> None:  # fmt: skip
        cfg = config or BrowserInputConfig()
        self.config = cfg
        self.mapper = mapper or BrowserPoseMapper()
        self._now_ns = now_ns
        self._timeout_ns = int(round(cfg.input_timeout_s * 1e9))
        self._lock = threading.Lock()
        self._controller: int | None = None
        self._held: HeldSample | None = None
        self._last_seq = -1
        self._used: HeldSample | None = None
        self._fresh = False
        self.counters: Counter[str] = Counter()

    # ---------------------------------------------------------------- the console's side (WebSocket threads)
    def connect(self, client_id: int) -> bool:
        """A page connected; True if it takes control (no other page has it)."""
        with self._lock:
            self.counters["connections"] += 1
            if self._controller is None:
                self._controller, self._last_seq, self._held = client_id, -1, None
                return True
            return False

    def disconnect(self, client_id: int) -> None:
        """A page went away (tab closed, WebSocket dropped); the controlling one's input stops at once."""
        with self._lock:
            self.counters["disconnections"] += 1
            if self._controller == client_id:
                self._controller, self._held = None, None
                log.warning("the controlling console page disconnected: no more commands until one reconnects")

    def controller(self) -> int | None:
        """The connection that controls the robot, or None."""
        with self._lock:
            return self._controller

    def submit(self, client_id: int, raw: str | bytes, t_arrival_ns: int | None = None) -> EStopMessage | InputMessage | None:
        """Check one message from a page and, if it is the controller's newer input, hold its command.

        Returns the accepted message (an :class:`EStopMessage` is for the caller to send), None if refused.
        """
        t = self._now_ns() if t_arrival_ns is None else int(t_arrival_ns)
        try:
            msg = parse_message(raw, max_bytes=self.config.max_message_bytes)
        except DecodeError as e:
            self._refuse(e.reason, str(e))
            return None
        if isinstance(msg, EStopMessage):
            with self._lock:
                self.counters["estop_messages"] += 1
            return msg
        command = self.mapper.command(msg)
        with self._lock:
            if client_id != self._controller:
                reason = "not_controller"
            elif msg.seq <= self._last_seq:
                reason = "stale_seq"
            else:
                self._last_seq = msg.seq
                self._held = HeldSample(msg.seq, msg.source, t, command)
                self.counters["accepted"] += 1
                self.counters[f"accepted_{msg.source}"] += 1
                return msg
        self._refuse(reason, f"input seq {msg.seq} from connection {client_id}")
        return None

    def _refuse(self, reason: str, detail: str) -> None:
        with self._lock:
            self.counters[f"refused_{reason}"] += 1
            n = self.counters[f"refused_{reason}"]
        if n == 1 or n % 100 == 0:
            log.warning("browser input refused (%s, %d so far): %s", reason, n, detail)

    # ---------------------------------------------------------------- the station's side (its loop)
    def sample(self, t_ns: int) -> np.ndarray | None:
        """The held command while fresh (its message arrived less than ``input_timeout_s`` ago), else None."""
        with self._lock:
            h = self._held
            fresh = h is not None and self._now_ns() - h.t_arrival_ns <= self._timeout_ns
            if self._fresh and not fresh:
                self.counters["input_timeouts" if h is not None else "input_lost"] += 1
            self._fresh = fresh
            self._used = h if fresh else None
        return None if h is None or not fresh else h.command

    def last_sampled(self) -> HeldSample | None:
        """The sample whose command the newest :meth:`sample` call returned (None if it returned None)."""
        with self._lock:
            return self._used

    def held(self) -> HeldSample | None:
        """The newest accepted sample, fresh or not (what the console shows as being sent)."""
        with self._lock:
            return self._held

    def stats(self) -> dict[str, int]:
        with self._lock:
            return dict(self.counters)

    @property
    def finished(self) -> bool:
        return False


@register_source("browser")
def browser_source(*, input_timeout_s: float = 0.5, rest_s: float | None = None) -> BrowserInput:
    """The ``browser`` source of ``teleop operator --input browser`` (``rest_s`` is for replayed sources: a person
    at the console rests when they like)."""
    return BrowserInput(BrowserInputConfig(input_timeout_s=input_timeout_s))
