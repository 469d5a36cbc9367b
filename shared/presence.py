"""Presence: each station declares a Zenoh liveliness token and watches the other side's (and its announcements).

A station declares :attr:`shared.keys.Keys.liveliness_operator` or :attr:`~shared.keys.Keys.liveliness_robot`
for as long as it runs, and subscribes to the other side's token (with history, so a peer already present is
seen at once). Zenoh withdraws a token when its session closes or its process dies (seen at once), or when the
link lease expires (about 9 s with the default 10 s lease for a frozen peer): presence is what an operator is
shown, **not** a deadman -- the robot's own watchdog (:mod:`robot_station.watchdog`) is.

Across the delay emulator the two stations share no Zenoh session path: the emulator mirrors each token on
the other side's session (:mod:`netem.liveliness_relay`), withdrawn with the station's token and when the
emulator itself stops. The other side's *announcements* (about once a second, through the emulator's delayed
link, :class:`shared.messages.Announcement`) are the second source: :class:`PeerView` combines both into one
displayed state:

- ``"gone"``: the token was withdrawn (and no announcement since);
- ``"silent"``: no announcement for more than ``silent_after_s`` (3 s by default: longer than a 2 s outage
  plus the round trip would be "down", which the operator should see);
- otherwise the peer's last announced status (``"running"``, ``"estop_disabled"``, ...);
- ``"unknown"``: nothing heard yet.

Bounded: :class:`PeerView` keeps the last ``max_events`` (64) state changes.
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Literal

from shared.errors import ConfigError

__all__ = ["PeerView", "Presence", "PresenceConfig"]

log = logging.getLogger(__name__)

Side = Literal["operator", "robot"]


@dataclass(frozen=True)
class PresenceConfig:
    """Attributes:
    silent_after_s: the peer is shown ``"silent"`` after this long without an announcement [s].
    max_events: state changes kept (bounded memory).
    """

    silent_after_s: float = 3.0
    max_events: int = 64

    def __post_init__(self) -> None:
        if not 0.1 <= self.silent_after_s <= 600.0:
            raise ConfigError(f"silent_after_s must be in [0.1, 600] s, got {self.silent_after_s!r}")
        if not 1 <= self.max_events <= 100_000:
            raise ConfigError(f"max_events must be in [1, 100000], got {self.max_events!r}")


class PeerView:
    """What is known about the other station (pure: times are this station's clock [ns], passed in)."""

    def __init__(self, config: PresenceConfig | None = None) -> None:
        self.config = config or PresenceConfig()
        self.token: str = "unknown"  # "alive" | "gone" | "unknown"
        self.t_token_ns: int | None = None
        self.status: str | None = None
        self.t_announced_ns: int | None = None
        self.events: deque[tuple[int, str]] = deque(maxlen=self.config.max_events)
        self._shown: str = "unknown"

    def on_token(self, alive: bool, now_ns: int) -> None:
        self.token, self.t_token_ns = ("alive" if alive else "gone"), int(now_ns)

    def on_announcement(self, status: str, now_ns: int) -> None:
        self.status, self.t_announced_ns = str(status), int(now_ns)

    def state(self, now_ns: int) -> str:
        """The state to show at ``now_ns`` (see the module docstring); records a change in :attr:`events`."""
        if self.token == "gone" and (self.t_announced_ns is None or self.t_announced_ns <= (self.t_token_ns or 0)):
            s = "gone"
        elif self.t_announced_ns is None:
            s = "present" if self.token == "alive" else "unknown"
        elif (int(now_ns) - self.t_announced_ns) * 1e-9 > self.config.silent_after_s:
            s = "silent"
        else:
            s = self.status or "present"
        if s != self._shown:
            self._shown = s
            self.events.append((int(now_ns), s))
        return s


class Presence:
    """This station's liveliness token and the other side's :class:`PeerView` on a real Zenoh session.

    Args:
        session: an open Zenoh session.
        keys: the robot's key set.
        side: this station (``"operator"`` or ``"robot"``); the other side is watched.
        clock_ns: this station's clock [ns].
        config: display settings.
        on_change: called (peer state, now_ns) from :meth:`poll` when the shown state changes.
    """

    def __init__(self, session: Any, keys: Any, side: Side, clock_ns: Callable[[], int],
                 config: PresenceConfig | None = None, on_change: Callable[[str, int], None] | None = None) -> None:  # fmt: skip
        if side not in ("operator", "robot"):
            raise ConfigError(f"side must be 'operator' or 'robot', got {side!r}")
        self.side, self.peer = side, ("robot" if side == "operator" else "operator")
        self.view = PeerView(config)
        self._clock_ns = clock_ns
        self._lock = threading.Lock()
        self._on_change = on_change
        self._last_shown = "unknown"
        own = keys.liveliness_operator if side == "operator" else keys.liveliness_robot
        other = keys.liveliness_robot if side == "operator" else keys.liveliness_operator
        lv = session.liveliness()
        self._token = lv.declare_token(own)
        self._sub = lv.declare_subscriber(other, self._on_sample, history=True)

    def _on_sample(self, sample: Any) -> None:
        import zenoh

        with self._lock:
            self.view.on_token(sample.kind == zenoh.SampleKind.PUT, self._clock_ns())

    def on_announcement(self, status: str, t_arrival_ns: int | None = None) -> None:
        """Feed the peer's announcement (its status) as it arrives."""
        with self._lock:
            self.view.on_announcement(status, self._clock_ns() if t_arrival_ns is None else t_arrival_ns)

    def poll(self) -> str:
        """The peer state now; calls ``on_change`` (and logs) when it changed since the previous poll."""
        now = self._clock_ns()
        with self._lock:
            s = self.view.state(now)
        if s != self._last_shown:
            log.info("%s station: %s -> %s", self.peer, self._last_shown, s)
            self._last_shown = s
            if self._on_change is not None:
                self._on_change(s, now)
        return s

    def close(self) -> None:
        for h in (self._sub, self._token):
            try:
                h.undeclare()
            except Exception:  # session already closed
                pass

    def __enter__(self) -> "Presence":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
