"""Serve a station's session live to the Foxglove app over its WebSocket protocol (the ``foxglove-sdk`` server).

:class:`FoxgloveLive` owns one SDK ``Context`` and its WebSocket server; :class:`shared.session_recorder.
SessionRecorder` logs every message it records here too (same topics, schemas and bytes), so what the app shows
live is what the recording holds. The server binds to loopback only: to watch a remote station, forward the port
(``ssh -L 8765:127.0.0.1:8765 robot-host``) rather than expose an unauthenticated server. In the app: *Open
connection* -> *Foxglove WebSocket* -> ``ws://127.0.0.1:PORT``.

Logging never blocks: the SDK queues up to ``backlog`` messages per client and drops the oldest for a slow one.
"""

from __future__ import annotations

import argparse
import logging
import threading
from dataclasses import dataclass
from typing import Any

from shared.errors import ConfigError, MissingDependencyError, TransportError
from shared.foxglove_messages import ChannelSpec

__all__ = ["FoxgloveLiveConfig", "FoxgloveLive", "add_foxglove_arguments", "foxglove_config_from_args", "DEFAULT_ROBOT_PORT", "DEFAULT_OPERATOR_PORT"]

log = logging.getLogger(__name__)

#: default ports: the robot on Foxglove's usual 8765, the operator next to it, so both fit on one host
DEFAULT_ROBOT_PORT = 8765
DEFAULT_OPERATOR_PORT = 8766
_LOOPBACK = ("127.0.0.1", "::1", "localhost")


@dataclass(frozen=True)
class FoxgloveLiveConfig:
    """Where and how the live server listens.

    Attributes:
        port: TCP port (0: any free port, read back from :attr:`FoxgloveLive.port`).
        host: loopback address to bind (127.0.0.1, ::1 or localhost).
        name: the server's name shown in the app.
        backlog: messages queued per client before the oldest are dropped.
    """

    port: int = DEFAULT_ROBOT_PORT
    host: str = "127.0.0.1"
    name: str = "prescient"
    backlog: int = 1024

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ConfigError(f"Foxglove live port {self.port!r} must be in 0..65535 (0: any free port)")
        if self.host not in _LOOPBACK:
            raise ConfigError(f"Foxglove live host {self.host!r} is not loopback ({', '.join(_LOOPBACK)}): the server "
                              "has no authentication; forward the port instead (ssh -L 8765:127.0.0.1:8765 HOST)")  # fmt: skip
        if not 16 <= self.backlog <= 1_000_000:
            raise ConfigError(f"backlog {self.backlog!r} must be in [16, 1e6] messages")


class FoxgloveLive:
    """A running Foxglove WebSocket server with channels created on first use. Thread-safe; a context manager.

    Raises:
        shared.errors.TransportError: the port cannot be bound (the message says how to choose another).
        shared.errors.MissingDependencyError: ``foxglove-sdk`` is not installed.
    """

    def __init__(self, config: FoxgloveLiveConfig = FoxgloveLiveConfig()) -> None:
        try:
            import foxglove
        except ImportError as e:
            raise MissingDependencyError("--foxglove-live needs the Foxglove SDK: pip install -c deploy/constraints.txt "
                                         "foxglove-sdk") from e  # fmt: skip
        self._fox = foxglove
        self._ctx = foxglove.Context()
        try:
            self._server = foxglove.start_server(context=self._ctx, host=config.host, port=config.port,
                                                 name=config.name, message_backlog_size=config.backlog)  # fmt: skip
        except RuntimeError as e:
            raise TransportError(f"cannot serve Foxglove on {config.host}:{config.port}: {e}; choose another port "
                                 "with --foxglove-port (0 for any free one)") from e  # fmt: skip
        self.config = config
        self._channels: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._closed = False
        self.sent = 0
        log.info("Foxglove live session at ws://%s:%d", config.host, self.port)

    @property
    def port(self) -> int:
        """The port actually bound."""
        return int(self._server.port)

    @property
    def url(self) -> str:
        return f"ws://{self.config.host}:{self.port}"

    def _channel(self, spec: ChannelSpec) -> Any:
        ch = self._channels.get(spec.topic)
        if ch is None:
            schema = self._fox.Schema(name=spec.schema_name, encoding=spec.schema_encoding, data=spec.schema_data)
            ch = self._fox.Channel(spec.topic, schema=schema, message_encoding=spec.message_encoding, context=self._ctx)
            self._channels[spec.topic] = ch
        return ch

    def log(self, spec: ChannelSpec, data: bytes, log_time_ns: int) -> None:
        """Send one message (already encoded as ``spec`` says) to every subscribed client."""
        with self._lock:
            if self._closed:
                return
            self._channel(spec).log(bytes(data), log_time=max(0, int(log_time_ns)))
            self.sent += 1

    def close(self) -> None:
        """Stop the server (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._server.stop()

    def __enter__(self) -> "FoxgloveLive":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def add_foxglove_arguments(p: argparse.ArgumentParser, *, default_port: int) -> None:
    """``--foxglove-live`` and ``--foxglove-port`` of a station's command line."""
    p.add_argument("--foxglove-live", action="store_true",
                   help="serve the session live to the Foxglove app over its WebSocket protocol on 127.0.0.1 "
                   "(in the app: Open connection, Foxglove WebSocket, ws://127.0.0.1:PORT): the cameras, the hands "
                   "in 3D and as plots, and every recorded topic; with or without --record-session")
    p.add_argument("--foxglove-port", type=int, default=default_port, metavar="PORT",
                   help=f"port of --foxglove-live (default {default_port}; 0: any free port, logged at start)")


def foxglove_config_from_args(a: argparse.Namespace, *, name: str) -> FoxgloveLiveConfig | None:
    """The live server's settings from :func:`add_foxglove_arguments`' options, None without ``--foxglove-live``."""
    return FoxgloveLiveConfig(port=a.foxglove_port, name=name) if a.foxglove_live else None
