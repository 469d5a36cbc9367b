"""Open a Zenoh session from a typed configuration.

Defaults are the safe ones for emulated hosts: multicast and gossip scouting off (so two stations never find
each other behind the emulator's back), shared memory off (it would bypass any emulator on one machine),
explicit endpoints. A Zenoh JSON5 file can be given for everything else; our settings are applied on top of
it as minimal overrides.
"""

from __future__ import annotations

import json
import socket
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Sequence

import zenoh

from shared.errors import ConfigError, TransportError

__all__ = ["TransportConfig", "open_session", "free_tcp_port", "add_transport_arguments", "transport_from_args"]

Mode = Literal["peer", "client", "router"]


@dataclass(frozen=True)
class TransportConfig:
    """How a station joins the Zenoh network.

    Attributes:
        mode: "peer", "client" (needs a router to answer at once) or "router"; None keeps the mode of
            ``config_file`` (peer when there is no file).
        listen: endpoints to listen on, e.g. ("tcp/127.0.0.1:7447",).
        connect: endpoints to connect to.
        config_file: optional Zenoh JSON5 file applied first.
        shared_memory: allow Zenoh shared memory (never when hosts are emulated on one machine).
        multicast_scouting: allow multicast discovery.
        gossip_scouting: allow gossip discovery (peers learning other peers through a common peer).
    """

    mode: Mode | None = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    config_file: str | None = None
    shared_memory: bool = False
    multicast_scouting: bool = False
    gossip_scouting: bool = False
    extra_json5: tuple[tuple[str, str], ...] = field(default=())

    def __post_init__(self) -> None:
        if self.mode is not None and self.mode not in ("peer", "client", "router"):
            raise ConfigError(f"transport mode {self.mode!r} must be one of peer, client, router")
        for ep in self.listen + self.connect:
            if "/" not in ep:
                raise ConfigError(f"endpoint {ep!r} must look like 'tcp/127.0.0.1:7447' (protocol/address:port)")
        if self.mode == "client" and not self.connect:
            raise ConfigError("client mode needs at least one connect endpoint (the router)")

    def to_zenoh(self) -> zenoh.Config:
        if self.config_file:
            path = Path(self.config_file)
            if not path.is_file():
                raise ConfigError(f"Zenoh config file {self.config_file!r} does not exist")
            try:
                conf = zenoh.Config.from_file(str(path))
            except Exception as e:  # zenoh raises its own ZError
                raise ConfigError(f"Zenoh config file {self.config_file!r} is invalid: {e}") from e
        else:
            conf = zenoh.Config()
        settings: list[tuple[str, str]] = []
        if self.mode is not None or not self.config_file:
            settings.append(("mode", json.dumps(self.mode or "peer")))
        settings += [
            ("scouting/multicast/enabled", json.dumps(self.multicast_scouting)),
            ("scouting/gossip/enabled", json.dumps(self.gossip_scouting)),
            ("transport/shared_memory/enabled", json.dumps(self.shared_memory)),
        ]
        if self.listen:
            settings.append(("listen/endpoints", json.dumps(list(self.listen))))
        if self.connect:
            settings.append(("connect/endpoints", json.dumps(list(self.connect))))
        settings.extend(self.extra_json5)
        for key, value in settings:
            try:
                conf.insert_json5(key, value)
            except Exception as e:
                raise ConfigError(f"Zenoh rejected setting {key} = {value}: {e}") from e
        return conf


def open_session(cfg: TransportConfig) -> zenoh.Session:
    """Open a Zenoh session (use it with ``with``)."""
    try:
        return zenoh.open(cfg.to_zenoh())
    except ConfigError:
        raise
    except Exception as e:
        hint = (
            "no router answered: start the router (or the robot station in router mode) first, or use peer mode"
            if cfg.mode == "client"
            else "check that the listen endpoints are free and the addresses exist on this host"
        )
        raise TransportError(f"cannot open a Zenoh session ({cfg.mode}, listen={cfg.listen}, connect={cfg.connect}): {e}; {hint}") from e


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free right now on ``host`` (for tests and local demos)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def add_transport_arguments(parser, *, default_mode: Mode = "peer") -> None:  # type: ignore[no-untyped-def]
    """Add --mode/--listen/--connect/--zenoh-config to an argparse parser."""
    g = parser.add_argument_group("Zenoh transport")
    g.add_argument("--mode", choices=("peer", "client", "router"), default=None,
                   help=f"Zenoh mode (default: the --zenoh-config file's mode, else {default_mode})")
    parser.set_defaults(_default_zenoh_mode=default_mode)
    g.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)")
    g.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    g.add_argument("--zenoh-config", default=None, metavar="FILE", help="Zenoh JSON5 file applied before these options")


def transport_from_args(args) -> TransportConfig:  # type: ignore[no-untyped-def]
    mode = args.mode
    if mode is None and not args.zenoh_config:
        mode = getattr(args, "_default_zenoh_mode", "peer")
    return TransportConfig(
        mode=mode,
        listen=tuple(args.listen),
        connect=tuple(args.connect),
        config_file=args.zenoh_config,
    )


