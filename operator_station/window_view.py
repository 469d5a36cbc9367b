"""The live view in a desktop window (cv2.imshow), where a display and an OpenCV GUI backend exist.

The project depends on opencv-python-headless, which has no GUI backend: there the live view is the web page
(the operator console, :mod:`operator_station.console`) and constructing a :class:`WindowView` raises with the
fix. :func:`gui_available` tells whether a window could be used: only when OpenCV was built with a GUI backend
*and* a display is set. On a desktop
with the full ``opencv-python`` wheel installed instead, the window shows the newest view; OpenCV's HighGUI
must be driven from one thread, so the window has its own (``imshow`` + ``waitKey`` at about 60 Hz).
"""

from __future__ import annotations

import os
import threading

import cv2
import numpy as np

from shared.errors import MissingDependencyError

__all__ = ["WindowView", "gui_available"]


def gui_available() -> bool:
    """True if cv2.imshow can open a window here (OpenCV built with a GUI backend and a display set)."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    for line in cv2.getBuildInformation().splitlines():
        if line.strip().startswith("GUI:"):
            return line.split(":", 1)[1].strip().upper() not in ("NONE", "")
    return False


class WindowView:
    """A window showing the newest published image.

    Args:
        title: window title.
        refresh_hz: how often the window is redrawn and its events processed [Hz].
    """

    def __init__(self, title: str = "Prescient operator view", refresh_hz: float = 60.0) -> None:
        if not gui_available():
            raise MissingDependencyError(
                "no window can be opened here: OpenCV has no GUI backend (opencv-python-headless) or no display is "
                "set; use the web view (the operator console, the default), or on a desktop `pip install opencv-python` in place of "
                "opencv-python-headless and set DISPLAY"
            )
        self._title = title
        self._period_ms = max(1, int(round(1000.0 / refresh_hz)))
        self._lock = threading.Lock()
        self._image: np.ndarray | None = None
        self._stop = threading.Event()
        self.frames_published = 0
        self._thread = threading.Thread(target=self._run, name="window-view", daemon=True)
        self._thread.start()

    def publish(self, image_bgr: np.ndarray) -> None:
        with self._lock:
            self._image = image_bgr
            self.frames_published += 1

    def _run(self) -> None:
        shown = None
        try:
            while not self._stop.is_set():
                with self._lock:
                    img = self._image
                if img is not None and img is not shown:
                    cv2.imshow(self._title, img)
                    shown = img
                cv2.waitKey(self._period_ms)
        finally:
            cv2.destroyWindow(self._title)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
