"""The live web view: page, single frame, MJPEG stream and stats, fetched over loopback HTTP."""

from __future__ import annotations

import json
import threading
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest

from operator_station.web_view import WebView, gui_available


def _img(value: int) -> np.ndarray:
    img = np.zeros((120, 160, 3), np.uint8)
    img[:, :, 2] = value
    return img


def test_page_frame_stats_and_stream_over_loopback():
    with WebView(0, stats=lambda: {"late_dropped": 0, "p99": float("nan")}) as view:
        assert view.url.startswith("http://127.0.0.1:")
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(view.url + "frame.jpg", timeout=5)
        assert e.value.code == 503  # nothing published yet
        page = urllib.request.urlopen(view.url, timeout=5).read().decode()
        assert "/stream.mjpg" in page
        view.publish(_img(200))
        jpeg = urllib.request.urlopen(view.url + "frame.jpg", timeout=5).read()
        img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert img.shape == (120, 160, 3) and abs(float(img[:, :, 2].mean()) - 200) < 3
        stats = json.loads(urllib.request.urlopen(view.url + "stats.json", timeout=5).read())
        assert stats == {"late_dropped": 0, "p99": None}

        # the stream: the current frame first, then each new one as its own multipart part
        resp = urllib.request.urlopen(view.url + "stream.mjpg", timeout=5)
        assert resp.headers["Content-Type"].startswith("multipart/x-mixed-replace")
        parts = []

        def read_parts() -> None:
            for _ in range(2):
                while True:
                    line = resp.readline()
                    if line.lower().startswith(b"content-length:"):
                        n = int(line.split(b":")[1])
                        break
                resp.readline()
                parts.append(resp.read(n))

        reader = threading.Thread(target=read_parts)
        reader.start()
        while not parts and reader.is_alive():
            reader.join(0.05)
        view.publish(_img(50))
        reader.join(5)
        assert len(parts) == 2
        values = [float(cv2.imdecode(np.frombuffer(p, np.uint8), cv2.IMREAD_COLOR)[:, :, 2].mean()) for p in parts]
        assert abs(values[0] - 200) < 3 and abs(values[1] - 50) < 3
        with pytest.raises(urllib.error.HTTPError):
            urllib.request.urlopen(view.url + "nope", timeout=5)
    resp.close()


def test_headless_opencv_has_no_window_backend(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert gui_available() is False


def test_window_view_refuses_without_gui_and_says_how_to_fix(monkeypatch):
    from operator_station.window_view import WindowView
    from shared.errors import MissingDependencyError

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(MissingDependencyError, match="web view"):
        WindowView()
