"""Presence across the emulator: a station's liveliness token mirrored on the other side's session.

The emulator's two sessions never connect to each other, so a liveliness token that a station declares
(:mod:`shared.presence`) reaches only the emulator's session on its own side. A :class:`LivelinessRelay`
subscribes to one token key on the source session (with history, so a station already present is seen at
once) and holds a token of the same key on the destination session for as long as the source token exists:

- the station's token appears -> the relay declares the mirror token (the other station sees "present");
- the station's token is withdrawn (its session closed, its process died, or its link's lease expired) -> the
  relay undeclares the mirror (the other station sees "gone");
- the emulator stops -> its sessions close and Zenoh withdraws every mirror at once: with the emulator down
  the stations are, as far as presence goes, gone for each other, which is what the operator should be shown.

Presence is not delayed by the link profile: it is a display of who is there, not part of the teleoperation
stream, and the deadman is the robot's own watchdog (:mod:`robot_station.watchdog`), never presence.
"""

from __future__ import annotations

import logging
import threading
from typing import Any

import zenoh

__all__ = ["LivelinessRelay"]

log = logging.getLogger(__name__)


class LivelinessRelay:
    """Mirror the liveliness token ``key`` from ``source`` onto ``destination``.

    Args:
        source: the session that faces the station declaring the token.
        destination: the session that faces the station watching it.
        key: the token's key expression (an exact key, e.g. :attr:`shared.keys.Keys.liveliness_robot`).

    Attributes:
        appeared, withdrawn: how many times the source token appeared and was withdrawn.
    """

    def __init__(self, source: zenoh.Session, destination: zenoh.Session, key: str) -> None:
        self.key = key
        self._dest = destination
        self._lock = threading.Lock()
        self._token: Any = None
        self._closed = False
        self.appeared = 0
        self.withdrawn = 0
        self._sub = source.liveliness().declare_subscriber(key, self._on_sample, history=True)

    @property
    def mirrored(self) -> bool:
        """Whether the mirror token is currently declared on the destination."""
        with self._lock:
            return self._token is not None

    def _on_sample(self, sample: zenoh.Sample) -> None:
        alive = sample.kind == zenoh.SampleKind.PUT
        with self._lock:
            if self._closed:
                return
            if alive and self._token is None:
                self.appeared += 1
                try:
                    self._token = self._dest.liveliness().declare_token(self.key)
                except Exception as e:  # noqa: BLE001 - the destination session is closing
                    log.warning("cannot mirror liveliness token %s: %s", self.key, e)
                    return
                log.info("presence: %s present, mirrored", self.key)
            elif not alive and self._token is not None:
                self.withdrawn += 1
                self._undeclare_locked()
                log.info("presence: %s withdrawn, mirror withdrawn", self.key)

    def _undeclare_locked(self) -> None:
        token, self._token = self._token, None
        try:
            token.undeclare()
        except Exception:  # noqa: BLE001 - session already closed
            pass

    def stats(self) -> dict[str, Any]:
        with self._lock:
            return {"key": self.key, "mirrored": self._token is not None, "appeared": self.appeared,
                    "withdrawn": self.withdrawn}  # fmt: skip

    def close(self) -> None:
        """Stop mirroring and withdraw the mirror token."""
        with self._lock:
            self._closed = True
            if self._token is not None:
                self._undeclare_locked()
        try:
            self._sub.undeclare()
        except Exception:  # noqa: BLE001
            pass
