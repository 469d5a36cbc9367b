"""The live view's window (where a display and an OpenCV GUI exist); its web page is the operator console
(tests/test_console_server.py, tests/integration/test_operator_cli_video.py)."""

from __future__ import annotations

import pytest

from operator_station.video_pipeline import VideoPipelineConfig
from operator_station.window_view import gui_available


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


def test_auto_live_view_is_the_web_page_without_a_gui(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert VideoPipelineConfig(live_view="auto").live_view_mode() == "web"
    assert VideoPipelineConfig(live_view="none").live_view_mode() == "none"
