"""The operator console's server: the page, and one WebSocket per open page (input up, view and status down).

One ``websockets`` server (threads, no event loop) on one port serves

* ``GET /?token=T``: the console page (plain HTML and JavaScript, :file:`console.html`);
* ``GET /ws?token=T`` (WebSocket upgrade, Origin checked): per page, the server sends a ``hello`` (whether this
  page controls the robot, the workspace geometry for the drag views), then the newest composed view as binary
  JPEG messages (latest only: a slow page skips frames, it never queues them) and a ``status`` JSON message every
  ``status_period_s``; the page sends its input and e-stop messages
  (:mod:`operator_station.inputs.browser_messages`), which go to the browser source with their arrival time and,
  for the e-stop, to ``on_estop`` at once.

Every refused request (token, Origin, unknown path) is counted in :attr:`ConsoleServer.counters` and logged; it
gets a 403/404 and nothing else; a page beyond ``max_pages`` is closed at once (WebSocket code 1013). The rules are :mod:`operator_station.console.security`.
Each connection has a receiving thread (the server's) and a sending thread (its own), since a WebSocket
connection must not be sent on from two threads at once.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import Counter
from http import HTTPStatus
from importlib import resources
from typing import Any, Callable

from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response
from websockets.sync.server import Server, ServerConnection, serve

from operator_station.console.security import ConsoleSecurity, check_request, server_ssl_context
from operator_station.inputs.browser import BrowserInput
from operator_station.inputs.browser_messages import EStopMessage, parse_message
from shared.errors import DecodeError, TransportError

__all__ = ["ConsoleServer"]

log = logging.getLogger(__name__)


def _page() -> bytes:
    return resources.files("operator_station.console").joinpath("console.html").read_bytes()


def _response(status: HTTPStatus, body: bytes, ctype: str) -> Response:
    # no framing by other sites (a hidden e-stop or drag view under someone else's page), no token in a Referer
    headers = Headers([("Content-Type", ctype), ("Content-Length", str(len(body))), ("Cache-Control", "no-store"),
                       ("Connection", "close"), ("X-Content-Type-Options", "nosniff"), ("X-Frame-Options", "DENY"),
                       ("Content-Security-Policy", "frame-ancestors 'none'"), ("Referrer-Policy", "no-referrer")])  # fmt: skip
    return Response(status.value, status.phrase, headers, body)


class ConsoleServer:
    """The console's HTTP and WebSocket server (module docstring).

    Args:
        security: where to listen, the token, TLS.
        status: returns the JSON-able status sent to every page (robot state, overlay figures, e-stop, input).
        on_estop: called with True (stop) or False (reset) when a page asks; must not block.
        source: the browser input source, or None (the console then only shows and stops: input is refused).
        hello: JSON-able facts sent once to each page (workspace geometry, rest pose).
        status_period_s: status message period [s].
        max_pages: pages served at once (more are closed at once with code 1013, "try again later").
    """

    def __init__(self, security: ConsoleSecurity, *, status: Callable[[], dict[str, Any]],
                 on_estop: Callable[[bool], None], source: BrowserInput | None = None,
                 hello: dict[str, Any] | None = None, status_period_s: float = 0.1, max_pages: int = 4) -> None:  # fmt: skip
        self.security = security
        self._status, self._on_estop, self._source = status, on_estop, source
        self._hello = dict(hello or {})
        self._period_s = float(status_period_s)
        self._max_pages = int(max_pages)
        self._page = _page()
        self._cond = threading.Condition()
        self._jpeg: bytes | None = None
        self._version = 0
        self._closing = False
        self._pages = 0
        self._next_id = 0
        self.counters: Counter[str] = Counter()
        ssl_ctx = None if security.tls is None else server_ssl_context(security.tls)
        try:
            self._server: Server = serve(self._handle, security.host, security.port, ssl=ssl_ctx,
                                         process_request=self._process_request, compression=None,
                                         max_size=65536, max_queue=64, server_header=None, open_timeout=5, close_timeout=1,
                                         logger=logging.getLogger(__name__ + ".websockets"))  # fmt: skip
        except OSError as e:
            raise TransportError(f"cannot serve the console on {security.host}:{security.port}: {e}; choose another "
                                 "--console-port") from e  # fmt: skip
        self.port = int(self._server.socket.getsockname()[1])
        self._origins = security.origins(self.port)
        self._thread = threading.Thread(target=self._server.serve_forever, name="console", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """The console's address with the run's token (what the person opens)."""
        host = self.security.host if ":" not in self.security.host else f"[{self.security.host}]"
        return f"{self.security.scheme}://{host}:{self.port}/?token={self.security.token}"

    def publish_jpeg(self, jpeg: bytes) -> None:
        """The newest composed view (JPEG) for every page."""
        with self._cond:
            self._jpeg, self._version = bytes(jpeg), self._version + 1
            self._cond.notify_all()

    # ---------------------------------------------------------------- HTTP and the upgrade
    def _refuse(self, reason: str, request: Request, status: HTTPStatus, text: str) -> Response:
        with self._cond:
            self.counters[f"refused_{reason}"] += 1
        log.warning("console: refused %s (%s): %s", request.path.split("?", 1)[0], reason, text)
        return _response(status, text.encode(), "text/plain; charset=utf-8")

    def _process_request(self, conn: ServerConnection, request: Request) -> Response | None:
        path = request.path.split("?", 1)[0]
        if path not in ("/", "/index.html", "/ws"):
            return _response(HTTPStatus.NOT_FOUND, b"not found", "text/plain")
        websocket = path == "/ws"
        why = check_request(request.path, request.headers, token=self.security.token, origins=self._origins,
                            websocket=websocket)  # fmt: skip
        if why == "token":
            return self._refuse("token", request, HTTPStatus.FORBIDDEN, "open the console with the URL the operator "
                                "station printed (it carries this run's token)")  # fmt: skip
        if why == "origin":
            return self._refuse("origin", request, HTTPStatus.FORBIDDEN,
                                f"origin {request.headers.get('Origin')!r} may not open the console's WebSocket")
        if not websocket:
            return _response(HTTPStatus.OK, self._page, "text/html; charset=utf-8")
        return None

    # ---------------------------------------------------------------- one page
    def _handle(self, conn: ServerConnection) -> None:
        with self._cond:
            busy = self._pages >= self._max_pages
            if busy:
                self.counters["refused_busy"] += 1
            else:
                self._pages += 1
                self._next_id += 1
                cid = self._next_id
                self.counters["pages"] += 1
        if busy:  # counted here, where every accepted WebSocket ends, so that a failed upgrade cannot leak a slot
            log.warning("console: refused a page: %d pages are open already", self._max_pages)
            conn.close(1013, f"{self._max_pages} console pages are open already; close one")
            return
        controls = self._source.connect(cid) if self._source is not None else False
        done = threading.Event()
        sender = threading.Thread(target=self._send_loop, args=(conn, cid, done), name=f"console-send-{cid}", daemon=True)
        try:
            conn.send(json.dumps({"type": "hello", "controls": controls, **self._hello}))
            sender.start()
            for raw in conn:
                self._on_message(cid, raw, time.monotonic_ns())
        except ConnectionClosed as e:
            if e.sent is not None and e.sent.code == 1009:  # a message above the library's bound: closed
                with self._cond:
                    self.counters["closed_oversized"] += 1
                log.warning("console: page %d sent a message over 64 KiB: connection closed", cid)
        finally:
            done.set()
            if self._source is not None:
                self._source.disconnect(cid)
            with self._cond:
                self._pages -= 1
                self._cond.notify_all()
            if sender.is_alive():
                sender.join(timeout=2)

    def _on_message(self, cid: int, raw: str | bytes, t_arrival_ns: int) -> None:
        if self._source is not None:
            msg = self._source.submit(cid, raw, t_arrival_ns)
        else:
            try:
                msg = parse_message(raw)
            except DecodeError as e:
                msg = None
                with self._cond:
                    self.counters[f"refused_{e.reason}"] += 1
            if msg is not None and not isinstance(msg, EStopMessage):
                with self._cond:
                    self.counters["refused_no_browser_input"] += 1
                msg = None
        if isinstance(msg, EStopMessage):
            log.warning("console: emergency %s pressed (page %d)", "STOP" if msg.engage else "RESET", cid)
            self._on_estop(msg.engage)

    def _send_loop(self, conn: ServerConnection, cid: int, done: threading.Event) -> None:
        seen, next_status = -1, 0.0
        try:
            while not done.is_set():
                with self._cond:
                    self._cond.wait_for(lambda: self._closing or done.is_set() or self._version != seen,
                                        timeout=max(0.0, next_status - time.monotonic()))  # fmt: skip
                    if self._closing:
                        return
                    jpeg, version = self._jpeg, self._version
                if jpeg is not None and version != seen:
                    seen = version
                    conn.send(jpeg)
                if time.monotonic() >= next_status:
                    next_status = time.monotonic() + self._period_s
                    conn.send(json.dumps(self._page_status(cid), allow_nan=False, default=str))
        except (ConnectionClosed, OSError):
            return

    def _page_status(self, cid: int) -> dict[str, Any]:
        st = _finite(self._status())
        st["type"] = "status"
        st["controls"] = self._source is not None and self._source.controller() == cid
        with self._cond:
            st["console"] = dict(self.counters)
        return st

    def final_stats(self) -> dict[str, Any]:
        """The console's counters (``console``) and, with a browser source, its counters (``browser_input``)."""
        with self._cond:
            out: dict[str, Any] = {"console": dict(self.counters)}
        if self._source is not None:
            out["browser_input"] = self._source.stats()
        return out

    def close(self) -> None:
        """Stop serving and close every page's connection (idempotent)."""
        with self._cond:
            if self._closing:
                return
            self._closing = True
            self._cond.notify_all()
        self._server.shutdown()
        self._thread.join(timeout=5)

    def __enter__(self) -> "ConsoleServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _finite(x: Any) -> Any:
    """``x`` with NaN and infinities replaced by None (JSON has neither), numpy scalars as Python numbers."""
    if isinstance(x, float):
        return x if x == x and abs(x) != float("inf") else None
    if isinstance(x, dict):
        return {str(k): _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if hasattr(x, "tolist") and callable(x.tolist):  # numpy arrays and scalars
        return _finite(x.tolist())
    return x
