"""Which plain Zenoh sessions would be reachable from beyond this host (secure by default).

A plain session (no TLS, no access control, no command signatures) that listens on an address other hosts can
reach lets anyone who reaches the port command the robot and watch its cameras. The stations therefore refuse
such a session unless ``--insecure`` is given (and then log a warning); ``--secure DIR`` is the way to listen
beyond loopback. This module holds the pure rule; :mod:`shared.transport` applies it to every session it opens.

Reachable beyond this host means any of:

- a listen endpoint whose address is not loopback: ``0.0.0.0`` and ``[::]`` (every interface), any other IPv4
  or IPv6 address, any host name except ``localhost``, and any protocol that is not IP-based and local
  (``serial``, ``vsock``, unknown protocols). Loopback is 127.0.0.0/8, ``::1`` (also as ``::ffff:127.x.y.z``)
  and ``localhost``; Unix sockets (``unixsock-stream``, ``unixpipe``) are local too;
- Zenoh's default listen endpoints, which apply when a peer or router names none (Zenoh 1.x: ``tcp/[::]:0``
  for a peer, ``tcp/[::]:7447`` for a router, every interface): :mod:`shared.transport` pins the list to what
  was asked for (nothing, when nothing was), so the defaults never apply;
- listen endpoints that cannot be read reliably (a Zenoh file whose ``listen/endpoints`` is not a list of
  strings or a per-mode map of lists of strings): counted as not loopback;
- multicast scouting (the session joins a multicast group on the local network, answers scouts with its
  locators and connects to whoever it discovers), and gossip scouting when a connect endpoint is not loopback
  (the session then learns and connects to other hosts' peers beyond the ones named).

A session that accepts only mutually authenticated TLS links (``transport/link/protocols`` limited to tls and
quic, ``enable_mtls`` and a root CA set, which is what ``--secure`` builds: :mod:`shared.secure_transport`) is
not plain and may listen anywhere.
"""

from __future__ import annotations

import ipaddress
import json
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

__all__ = [
    "LOCAL_PROTOCOLS",
    "ZENOH_DEFAULT_LISTEN",
    "IP_PROTOCOLS",
    "Exposure",
    "endpoint_host",
    "is_loopback_host",
    "is_loopback_endpoint",
    "non_loopback_endpoints",
    "endpoints_for_mode",
    "is_mutually_authenticated",
    "exposure_of_settings",
    "exposure_of_config",
]

#: protocols whose address is ``host:port`` (the host decides who can reach it)
IP_PROTOCOLS: frozenset[str] = frozenset({"tcp", "udp", "tls", "quic", "ws", "wss"})
#: protocols that only processes on this host can reach (a path in the file system)
LOCAL_PROTOCOLS: frozenset[str] = frozenset({"unixsock-stream", "unixpipe"})
#: Zenoh 1.x's listen endpoints when a configuration names none (DEFAULT_CONFIG.json5; every interface)
ZENOH_DEFAULT_LISTEN: Mapping[str, list[str]] = {"router": ["tcp/[::]:7447"], "peer": ["tcp/[::]:0"]}
#: protocols a mutually authenticated session may keep (the others are plain)
_SECURE_PROTOCOLS: frozenset[str] = frozenset({"tls", "quic"})


@dataclass(frozen=True)
class Exposure:
    """Why a plain session would be reachable from beyond this host (empty: it would not be).

    Attributes:
        endpoints: listen endpoints that are not loopback (or could not be read), as written.
        reasons: other ways in, as clauses ("has multicast scouting on (...)").
    """

    endpoints: tuple[str, ...] = ()
    reasons: tuple[str, ...] = ()

    @property
    def exposed(self) -> bool:
        """True when the session would be reachable from another host."""
        return bool(self.endpoints or self.reasons)

    def describe(self) -> str:
        """What makes the session reachable, as a clause ("listens beyond loopback on tcp/0.0.0.0:7448")."""
        parts = []
        if self.endpoints:
            parts.append("listens beyond loopback on " + ", ".join(self.endpoints))
        parts.extend(self.reasons)
        return " and ".join(parts) if parts else "is reachable on loopback only"


def endpoint_host(endpoint: str) -> str | None:
    """The host part of an IP endpoint (``tcp/[::1]:7447?x=y#iface=lo`` -> ``::1``); None for other protocols.

    Raises:
        ValueError: the endpoint has no ``protocol/`` prefix.
    """
    proto, sep, address = endpoint.partition("/")
    if not sep or not proto:
        raise ValueError(f"endpoint {endpoint!r} must look like 'tcp/127.0.0.1:7447' (protocol/address:port)")
    if proto.lower() not in IP_PROTOCOLS:
        return None
    address = address.split("#", 1)[0].split("?", 1)[0]
    if address.startswith("["):
        host, _, _ = address[1:].partition("]")
        return host
    host, colon, port = address.rpartition(":")
    if not colon:
        return address  # no port: the whole address is the host
    if ":" in host:  # an unbracketed IPv6 address ("::1:7447" is ambiguous: take the last part as the port)
        return host if port.isdigit() else address
    return host


def is_loopback_host(host: str) -> bool:
    """True for 127.0.0.0/8, ``::1`` (also IPv4-mapped ``::ffff:127.x.y.z``) and the name ``localhost``.

    Unspecified addresses (``0.0.0.0``, ``::``) mean every interface: not loopback. Other names are not
    resolved (what a name resolves to can change): only ``localhost`` (RFC 6761) counts as loopback.
    """
    h = host.strip().lower()
    if h.rstrip(".") == "localhost":
        return True
    try:
        ip = ipaddress.ip_address(h.split("%", 1)[0])
    except ValueError:
        return False
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        return ip.ipv4_mapped.is_loopback
    return ip.is_loopback


def is_loopback_endpoint(endpoint: str) -> bool:
    """True when only processes on this host can reach ``endpoint`` (see the module docstring)."""
    try:
        host = endpoint_host(endpoint)
    except ValueError:
        return False
    if host is None:
        return endpoint.partition("/")[0].lower() in LOCAL_PROTOCOLS
    return is_loopback_host(host)


def non_loopback_endpoints(endpoints: Iterable[str]) -> tuple[str, ...]:
    """The endpoints of ``endpoints`` that another host could reach, in order."""
    return tuple(ep for ep in endpoints if not is_loopback_endpoint(ep))


def endpoints_for_mode(value: Any, mode: str) -> tuple[str, ...] | None:
    """A Zenoh ``listen/endpoints`` (or ``connect/endpoints``) value as the list that applies in ``mode``.

    Args:
        value: the JSON value: a list of strings, or a per-mode map ``{"router": [...], "peer": [...]}`` (a mode
            missing from the map gets none; Zenoh 1.10 behaves so), or None (nothing set: an empty list).
        mode: "peer", "client" or "router".

    Returns:
        The endpoints, or None when the value is not one of these shapes (it cannot be read reliably).
    """
    if value is None:
        return ()
    if isinstance(value, Mapping):
        value = value.get(mode, [])
        if value is None:
            return ()
    if isinstance(value, list) and all(isinstance(ep, str) for ep in value):
        return tuple(value)
    return None


def _flag(value: Any, mode: str, *, default: bool) -> bool:
    """A boolean setting that may be per mode; None means Zenoh's default; anything else counts as on."""
    if isinstance(value, Mapping):
        value = value.get(mode)
    if value is None:
        return default
    return value is not False


def is_mutually_authenticated(protocols: Any, tls: Any) -> bool:
    """True when a session accepts only TLS/QUIC links with client certificates checked against a CA.

    Args:
        protocols: the JSON value of ``transport/link/protocols`` (None: every protocol).
        tls: the JSON value of ``transport/link/tls``.
    """
    if not isinstance(protocols, list) or not protocols or not set(protocols) <= _SECURE_PROTOCOLS:
        return False
    if not isinstance(tls, Mapping):
        return False
    return tls.get("enable_mtls") is True and bool(tls.get("root_ca_certificate") or tls.get("root_ca_certificate_base64"))


def exposure_of_settings(*, mode: str, listen: Any, connect: Any = None, multicast: Any = None, gossip: Any = None,
                         protocols: Any = None, tls: Any = None) -> Exposure:  # fmt: skip
    """How a session with these Zenoh settings (JSON values as ``zenoh.Config.get_json`` gives them) is reachable.

    Args:
        mode: the session's mode ("peer", "client", "router").
        listen: ``listen/endpoints`` (None: Zenoh's defaults, :data:`ZENOH_DEFAULT_LISTEN`).
        connect: ``connect/endpoints``.
        multicast: ``scouting/multicast/enabled`` (None: Zenoh's default, on).
        gossip: ``scouting/gossip/enabled`` (None: Zenoh's default, on).
        protocols, tls: ``transport/link/protocols`` and ``transport/link/tls``.

    Returns:
        The exposure; empty for a mutually authenticated session (it may be reachable: it is not plain).
    """
    if is_mutually_authenticated(protocols, tls):
        return Exposure()
    eps = endpoints_for_mode(ZENOH_DEFAULT_LISTEN if listen is None else listen, mode)
    endpoints = (f"unreadable listen endpoints {json.dumps(listen)}",) if eps is None else non_loopback_endpoints(eps)
    reasons: list[str] = []
    if _flag(multicast, mode, default=True):
        reasons.append("has multicast scouting on (it announces itself on the local network and connects to "
                       "whatever it discovers there)")  # fmt: skip
    connects = endpoints_for_mode(connect, mode)
    if _flag(gossip, mode, default=True) and (connects is None or non_loopback_endpoints(connects)):
        reasons.append("has gossip scouting on with a connect endpoint beyond loopback (peers of other hosts "
                       "would learn of it and connect)")  # fmt: skip
    return Exposure(endpoints=endpoints, reasons=tuple(reasons))


def exposure_of_config(conf: Any) -> Exposure:
    """:func:`exposure_of_settings` of a ``zenoh.Config`` (the settings as the session would open with them)."""

    def get(key: str, missing: Any = None) -> Any:
        try:
            return json.loads(conf.get_json(key))
        except Exception:  # zenoh raises its own ZError for a key it does not know
            return missing

    mode = get("mode") or "peer"
    listen = get("listen/endpoints", "<not readable>")  # a string: counted as not loopback
    return exposure_of_settings(
        mode=str(mode), listen=listen, connect=get("connect/endpoints"),
        multicast=get("scouting/multicast/enabled"), gossip=get("scouting/gossip/enabled"),
        protocols=get("transport/link/protocols"), tls=get("transport/link/tls"),
    )  # fmt: skip
