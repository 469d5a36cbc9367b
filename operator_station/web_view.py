"""The live view as a local web page: an MJPEG stream served on loopback by the standard library.

opencv-python-headless has no GUI backend, so on a host without a display (and by default) the operator's live
view is a page at ``http://127.0.0.1:<port>/`` showing ``/stream.mjpg`` (``multipart/x-mixed-replace``, one JPEG
per part, which every browser plays). ``/frame.jpg`` is the newest view, ``/stats.json`` the statistics given by
the owner's callback. The server binds to 127.0.0.1 only (never to other interfaces) and runs in its own
threads; :meth:`WebView.close` stops it and ends every open stream.

:func:`gui_available` tells whether a window (cv2.imshow) could be used instead: only when OpenCV was built
with a GUI backend *and* a display is set.
"""

from __future__ import annotations

import json
import math
import os
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Callable

import cv2
import numpy as np

from shared.errors import ConfigError, TransportError

__all__ = ["WebView", "gui_available"]

_BOUNDARY = "prescientframe"

_PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>Prescient operator view</title>
<style>body{{background:#111;color:#ddd;font-family:sans-serif;margin:1em}} img{{max-width:100%;image-rendering:auto}}
pre{{font-size:12px}}</style></head>
<body><h3>Prescient: robot cameras (shown at capture time + {latency})</h3>
<img src="/stream.mjpg" alt="live view">
<pre id="stats"></pre>
<script>
async function poll(){{try{{const r=await fetch('/stats.json');document.getElementById('stats').textContent=
JSON.stringify(await r.json(),null,1);}}catch(e){{}} setTimeout(poll,1000);}} poll();
</script></body></html>
"""


def gui_available() -> bool:
    """True if cv2.imshow can open a window here (OpenCV built with a GUI backend and a display set)."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    for line in cv2.getBuildInformation().splitlines():
        if line.strip().startswith("GUI:"):
            return line.split(":", 1)[1].strip().upper() not in ("NONE", "")
    return False


def _jsonable(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return _jsonable(x.item())
    return x


class WebView:
    """A tiny MJPEG server on 127.0.0.1.

    Args:
        port: TCP port; 0 picks a free one (see :attr:`url`).
        jpeg_quality: quality of the streamed JPEGs, 1..100.
        stats: callable returning a JSON-able dict for ``/stats.json`` (optional).
        latency_text: shown in the page title line (e.g. "L").
    """

    def __init__(
        self,
        port: int = 0,
        *,
        jpeg_quality: int = 80,
        stats: Callable[[], dict[str, Any]] | None = None,
        latency_text: str = "a fixed latency",
    ) -> None:
        if not 0 <= port <= 65535:
            raise ConfigError(f"port={port!r} must be in [0, 65535] (0 picks a free port)")
        if not 1 <= jpeg_quality <= 100:
            raise ConfigError(f"jpeg_quality={jpeg_quality!r} must be in [1, 100]")
        self._quality = int(jpeg_quality)
        self._stats = stats
        self._page = _PAGE.format(latency=latency_text).encode()
        self._cond = threading.Condition()
        self._jpeg: bytes | None = None
        self._version = 0
        self._closing = False
        self.frames_published = 0
        self.clients_served = 0
        view = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, format: str, *args: Any) -> None:  # quiet: no per-request log lines
                return

            def _send(self, body: bytes, ctype: str, status: HTTPStatus = HTTPStatus.OK) -> None:
                self.send_response(status)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

            def do_GET(self) -> None:
                path = self.path.split("?", 1)[0]
                if path in ("/", "/index.html"):
                    self._send(view._page, "text/html; charset=utf-8")
                elif path == "/frame.jpg":
                    jpeg = view.latest_jpeg()
                    if jpeg is None:
                        self._send(b"no frame yet", "text/plain", HTTPStatus.SERVICE_UNAVAILABLE)
                    else:
                        self._send(jpeg, "image/jpeg")
                elif path == "/stats.json":
                    body = json.dumps(_jsonable(view._stats() if view._stats else {})).encode()
                    self._send(body, "application/json")
                elif path == "/stream.mjpg":
                    view._stream(self)
                else:
                    self._send(b"not found", "text/plain", HTTPStatus.NOT_FOUND)

        try:
            self._server = ThreadingHTTPServer(("127.0.0.1", int(port)), Handler)
        except OSError as e:
            raise TransportError(f"cannot serve the live view on 127.0.0.1:{port}: {e}; choose another port") from e
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.2},
                                        name="web-view", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return int(self._server.server_address[1])

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/"

    def latest_jpeg(self) -> bytes | None:
        with self._cond:
            return self._jpeg

    def publish(self, image_bgr: np.ndarray) -> None:
        """Encode the view (BGR, (h, w, 3) uint8) and hand it to every open stream."""
        ok, buf = cv2.imencode(".jpg", image_bgr, [cv2.IMWRITE_JPEG_QUALITY, self._quality])
        if not ok:
            raise ConfigError(f"could not JPEG-encode an image of shape {np.shape(image_bgr)}")
        self.publish_jpeg(buf.tobytes())

    def publish_jpeg(self, jpeg: bytes) -> None:
        with self._cond:
            self._jpeg = bytes(jpeg)
            self._version += 1
            self.frames_published += 1
            self._cond.notify_all()

    def _stream(self, handler: BaseHTTPRequestHandler) -> None:
        handler.send_response(HTTPStatus.OK)
        handler.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={_BOUNDARY}")
        handler.send_header("Cache-Control", "no-store")
        handler.end_headers()
        with self._cond:
            self.clients_served += 1
        seen = -1
        try:
            while True:
                with self._cond:
                    self._cond.wait_for(lambda: self._closing or (self._jpeg is not None and self._version != seen),
                                        timeout=1.0)
                    if self._closing:
                        return
                    if self._jpeg is None or self._version == seen:
                        continue
                    jpeg, seen = self._jpeg, self._version
                handler.wfile.write(
                    f"--{_BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n".encode()
                    + jpeg + b"\r\n"
                )
                handler.wfile.flush()
        except (BrokenPipeError, ConnectionResetError):
            return  # the browser went away

    def close(self) -> None:
        """Stop serving and end open streams (idempotent)."""
        with self._cond:
            if self._closing:
                return
            self._closing = True
            self._cond.notify_all()
        self._server.shutdown()
        self._server.server_close()
        self._thread.join(timeout=5)

    def __enter__(self) -> "WebView":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
