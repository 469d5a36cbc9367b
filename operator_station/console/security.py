"""Who may use the operator console: the per-run token, the Origin rule, and HTTPS with client certificates.

The console is a control path (it moves the robot), so it is secured like one:

* **a per-run token**: a random secret made at start and printed in the console's URL (``/?token=...``); every
  request (page and WebSocket) must carry it. Compared in constant time;
* **an Origin check** on the WebSocket: a browser sends the page's origin with the upgrade, so a page from any
  other site that the person has open cannot drive the robot, even with the token (cross-site WebSocket
  hijacking). Allowed: the console's own origins (``scheme://host:port`` for the bound host, and for loopback
  also ``127.0.0.1`` and ``localhost``); a missing Origin is refused too;
* **plain HTTP only on loopback**; any other address needs HTTPS with the operator host's server certificate,
  and the browser's client certificate checked against the CA given (for the project's certificates,
  ``DIR/ca/operator-ca.pem`` of ``teleop certs``: the operator's own ``cert.pem`` is accepted, certificates of
  other roles are not). WebXR needs a secure context, so a headset off this host uses this too.

:func:`check_request` is pure (the request's path and headers in, the refusal reason or None out); the server
counts and logs each refusal.
"""

from __future__ import annotations

import hmac
import secrets
import ssl
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping
from urllib.parse import parse_qs, urlsplit

from shared.errors import ConfigError
from shared.listen_policy import is_loopback_host

__all__ = ["ConsoleTLS", "ConsoleSecurity", "new_token", "check_request", "server_ssl_context"]


def new_token() -> str:
    """A fresh per-run token (32 random bytes, URL-safe base64)."""
    return secrets.token_urlsafe(32)


@dataclass(frozen=True)
class ConsoleTLS:
    """HTTPS for the console.

    Attributes:
        cert_file: the console's server certificate (PEM, the chain after it), naming the host it is reached at.
        key_file: its private key (PEM).
        client_ca_file: CA certificates (PEM) that issue the operators' browser client certificates.
    """

    cert_file: str
    key_file: str
    client_ca_file: str

    def __post_init__(self) -> None:
        for name in ("cert_file", "key_file", "client_ca_file"):
            if not Path(getattr(self, name)).is_file():
                raise ConfigError(f"console TLS {name} {getattr(self, name)!r} is not a file: give the PEM files of the "
                                  "console's certificate, its key and the operators' CA (see docs/console.md)")  # fmt: skip


@dataclass(frozen=True)
class ConsoleSecurity:
    """Where the console listens and who may use it.

    Attributes:
        host: address to bind (default loopback). Anything else needs ``tls``.
        port: TCP port (0: a free one).
        token: the per-run token (default: a fresh one).
        tls: HTTPS settings, or None for plain HTTP (loopback only).
    """

    host: str = "127.0.0.1"
    port: int = 0
    token: str = field(default_factory=new_token, repr=False)
    tls: ConsoleTLS | None = None

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ConfigError(f"console port {self.port!r} must be in [0, 65535] (0 picks a free one)")
        if len(self.token) < 16:
            raise ConfigError("the console token must have at least 16 characters (default: a fresh random one)")
        if self.tls is None and not is_loopback_host(self.host):
            raise ConfigError(f"the console may serve plain HTTP on loopback only, not on {self.host!r}: give "
                              "--console-cert, --console-key and --console-client-ca for HTTPS with client "
                              "certificates, or keep --console-host 127.0.0.1")  # fmt: skip

    @property
    def scheme(self) -> str:
        return "http" if self.tls is None else "https"

    def origins(self, port: int) -> frozenset[str]:
        """The page origins allowed to open the WebSocket, for the bound ``port``."""
        hosts = {self.host}
        if is_loopback_host(self.host):
            hosts |= {"127.0.0.1", "localhost"}
        fmt = lambda h: f"[{h}]" if ":" in h else h  # noqa: E731  (IPv6 literal)
        return frozenset(f"{self.scheme}://{fmt(h)}:{port}" for h in hosts)


def check_request(path: str, headers: Mapping[str, str], *, token: str, origins: frozenset[str],
                  websocket: bool) -> str | None:  # fmt: skip
    """Why a request is refused, or None when it may proceed.

    Args:
        path: the request target (``/ws?token=...``).
        headers: its headers (case-insensitive lookup expected, e.g. ``websockets.datastructures.Headers``).
        token: the run's token.
        origins: allowed origins (:meth:`ConsoleSecurity.origins`).
        websocket: True for the WebSocket upgrade (the Origin rule applies).

    Returns:
        "token" (missing or wrong), "origin" (missing or foreign, WebSocket only), or None.
    """
    given = parse_qs(urlsplit(path).query).get("token", [""])[0]
    if not hmac.compare_digest(given.encode(), token.encode()):
        return "token"
    if websocket and headers.get("Origin") not in origins:
        return "origin"
    return None


def server_ssl_context(tls: ConsoleTLS) -> ssl.SSLContext:
    """A TLS 1.2+ server context that requires a client certificate issued by ``tls.client_ca_file``."""
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    ctx.minimum_version = ssl.TLSVersion.TLSv1_2
    try:
        ctx.load_cert_chain(tls.cert_file, tls.key_file)
        ctx.load_verify_locations(cafile=tls.client_ca_file)
    except (ssl.SSLError, OSError) as e:
        raise ConfigError(f"cannot load the console's TLS files ({tls.cert_file}, {tls.key_file}, "
                          f"{tls.client_ca_file}): {e}; check they are PEM and the key matches") from e  # fmt: skip
    ctx.verify_mode = ssl.CERT_REQUIRED
    # the project's trust files hold intermediate CAs (one per role), not the root: each is a trust anchor
    ctx.verify_flags |= ssl.VERIFY_X509_PARTIAL_CHAIN
    return ctx
