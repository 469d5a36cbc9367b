"""Open a Zenoh session from a typed configuration.

Defaults are the safe ones for emulated hosts: multicast and gossip scouting off (so two stations never find
each other behind the emulator's back), shared memory off (it would bypass any emulator on one machine),
explicit endpoints. A Zenoh JSON5 file can be given for everything else; our settings are applied on top of
it as minimal overrides.

Secure by default: a session listens only on the endpoints asked for (``--listen`` or the Zenoh file; never
Zenoh's defaults, which are every interface), and a plain session (not the mutual TLS of ``--secure``) that
would be reachable from another host is refused unless ``insecure`` is set (``--insecure``), in which case a
warning is logged (:mod:`shared.listen_policy`).
"""

from __future__ import annotations

import json
import logging
import socket
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Sequence

import zenoh

from shared.errors import ConfigError, TransportError
from shared.listen_policy import ZENOH_DEFAULT_LISTEN, Exposure, endpoints_for_mode, exposure_of_config

__all__ = [
    "TransportConfig",
    "open_session",
    "check_exposure",
    "free_tcp_port",
    "add_transport_arguments",
    "transport_from_args",
]

log = logging.getLogger("shared.transport")

Mode = Literal["peer", "client", "router"]


#: How often a lost link to a connect endpoint is tried again: from 0.2 s, growing by 1.5 to at most 1 s.
#: Zenoh's default (1 s, doubling to 4 s) let a restarted robot station wait up to 4 s for the emulator to come
#: back to it (a restart's recovery measured 3.9 to 6.0 s on 2-core VMs, of which 1.5 s is the round trip).
CONNECT_RETRY_JSON5 = "{period_init_ms: 200, period_max_ms: 1000, period_increase_factor: 1.5}"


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
        insecure: allow a plain session to be reachable from other hosts (listening beyond loopback, or
            scouting), with a warning; False (default): such a session is refused (``--secure`` is the way to
            listen beyond loopback).
    """

    mode: Mode | None = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    config_file: str | None = None
    shared_memory: bool = False
    multicast_scouting: bool = False
    gossip_scouting: bool = False
    extra_json5: tuple[tuple[str, str], ...] = field(default=())
    insecure: bool = False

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
        listen = self._listen_endpoints(conf)
        if listen is not None:
            settings.append(("listen/endpoints", json.dumps(list(listen))))
        if self.connect:
            settings.append(("connect/endpoints", json.dumps(list(self.connect))))
            if not self.config_file:
                settings.append(("connect/retry", CONNECT_RETRY_JSON5))
        settings.extend(self.extra_json5)
        for key, value in settings:
            try:
                conf.insert_json5(key, value)
            except Exception as e:
                raise ConfigError(f"Zenoh rejected setting {key} = {value}: {e}") from e
        return conf

    def _listen_endpoints(self, conf: zenoh.Config) -> tuple[str, ...] | None:
        """The listen endpoints to pin: ``listen``, else the Zenoh file's for this mode, else none at all.

        Zenoh listens on its defaults (every interface) when nothing is named; pinning the list stops that. A
        file whose endpoints equal Zenoh's defaults is taken as naming none (the two cannot be told apart).
        None: the file's value cannot be read (it is left as it is, and counted as not loopback).
        """
        if self.listen:
            return self.listen
        if not self.config_file:
            return ()
        try:
            raw = json.loads(conf.get_json("listen/endpoints"))
            mode = self.mode or json.loads(conf.get_json("mode")) or "peer"
        except Exception:  # zenoh's ZError, or not JSON
            return None
        if raw == ZENOH_DEFAULT_LISTEN:
            return ()
        return endpoints_for_mode(raw, str(mode))

    def exposure(self) -> Exposure:
        """How a session opened with these settings would be reachable from other hosts (empty: it would not)."""
        return exposure_of_config(self.to_zenoh())


_FIX = ("use --secure DIR with the folder made by `teleop certs --out DIR --host <address>` for every address the "
        "robot and the emulator are reached at (tls/ endpoints; deploy/secure/README.md), listen on 127.0.0.1 only, "
        "or pass --insecure explicitly (TransportConfig(insecure=True) in code) on a lab network you trust")  # fmt: skip


def check_exposure(cfg: TransportConfig, conf: zenoh.Config | None = None, *, warn: bool = True) -> Exposure:
    """Refuse a plain session that would be reachable from other hosts unless ``cfg.insecure`` (then warn).

    Args:
        cfg: the session's settings.
        conf: ``cfg.to_zenoh()`` if already built.
        warn: log the warning for an allowed insecure session (once per opened session).

    Returns:
        The exposure (empty for a loopback-only or a mutually authenticated session).

    Raises:
        ConfigError: reachable beyond this host without ``insecure``; the message says how to fix it.
    """
    exp = exposure_of_config(cfg.to_zenoh() if conf is None else conf)
    if not exp.exposed:
        return exp
    what = f"a plain Zenoh session ({cfg.mode or 'mode of ' + str(cfg.config_file)}) that {exp.describe()}"
    if not cfg.insecure:
        raise ConfigError(f"refusing {what}: without TLS, access control or signed commands, anyone who reaches it "
                          f"could command the robot or watch its cameras; {_FIX}")  # fmt: skip
    if warn:
        log.warning("INSECURE (--insecure): %s, with no TLS, no access control and no command signatures: anyone "
                    "who reaches it can command the robot and watch its cameras; lab networks only, use --secure DIR "
                    "(teleop certs) anywhere else", what)  # fmt: skip
    return exp


def open_session(cfg: TransportConfig) -> zenoh.Session:
    """Open a Zenoh session (use it with ``with``).

    Raises:
        ConfigError: invalid settings, or a plain session reachable from other hosts without ``cfg.insecure``
            (:func:`check_exposure`).
        TransportError: Zenoh could not open it.
    """
    conf = cfg.to_zenoh()
    check_exposure(cfg, conf)
    try:
        return zenoh.open(conf)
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


def add_transport_arguments(parser, *, default_mode: Mode = "peer") -> None:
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
    g.add_argument("--insecure", action="store_true",
                   help="allow listening beyond loopback (e.g. tcp/0.0.0.0:7448) without --secure: no TLS, no access "
                   "control, no command signatures, anyone who reaches the port can command the robot (lab networks "
                   "only; logged as a warning). Without it such a plain session is refused")  # fmt: skip


def transport_from_args(args) -> TransportConfig:
    """The TransportConfig of parsed :func:`add_transport_arguments` options.

    Without ``--secure`` (``args.secure`` None or absent), a session reachable from other hosts is refused here
    already (:func:`check_exposure`) unless ``--insecure``: before a station spends seconds starting up.

    Raises:
        ConfigError: bad settings, or exposure without ``--insecure``.
    """
    mode = args.mode
    if mode is None and not args.zenoh_config:
        mode = getattr(args, "_default_zenoh_mode", "peer")
    cfg = TransportConfig(
        mode=mode,
        listen=tuple(args.listen),
        connect=tuple(args.connect),
        config_file=args.zenoh_config,
        insecure=bool(getattr(args, "insecure", False)),
    )
    if getattr(args, "secure", None) is None:
        check_exposure(cfg, warn=False)
    return cfg


