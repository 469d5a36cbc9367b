"""Recording the operator's view as an MP4 a person can play.

Frames arrive at display events (not on a grid); the recorder writes a constant-rate video of what was on
screen: frame index ``round((t_ns - t_first_ns) * fps / 1e9)``; a second image for a slot already written is not
written but kept as what is on screen, a skipped slot repeats what was on screen (a freeze stays a freeze).

Backends:

* ``"ffmpeg"`` (default when the ``ffmpeg`` program exists): raw BGR frames piped to ffmpeg, H.264 (yuv420p,
  playable by browsers and common players) in a *fragmented* MP4 (``empty_moov+frag_keyframe``): what was
  written stays playable even if this process is killed (ffmpeg sees its input close and finishes the file).
* ``"opencv"``: ``cv2.VideoWriter`` with the ``mp4v`` codec (MPEG-4 part 2); the file is only complete after
  :meth:`VideoRecorder.close`, which the owner calls in ``finally``.
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np

from shared.errors import ConfigError, MissingDependencyError, PrescientError

__all__ = ["RecordingSummary", "VideoRecorder"]

Backend = Literal["auto", "ffmpeg", "opencv"]


@dataclass(frozen=True)
class RecordingSummary:
    """What was recorded.

    Attributes:
        path: the video file.
        backend: "ffmpeg" or "opencv".
        frames_written: frames in the file (including repeats that fill gaps) [frames].
        images_received: images given to :meth:`VideoRecorder.write` [images].
        duration_s: frames_written / fps [s].
        size_px: (width, height) [px] (0, 0 when nothing was written).
    """

    path: str
    backend: str
    frames_written: int
    images_received: int
    duration_s: float
    size_px: tuple[int, int]


class VideoRecorder:
    """Constant-frame-rate MP4 writer fed at display times (see the module docstring).

    Args:
        path: output file (".mp4"); its directory is created.
        fps: frame rate of the file [Hz].
        backend: "auto" (ffmpeg if installed, else opencv), "ffmpeg" or "opencv".
        max_fill_frames: at most this many repeated frames fill one gap (a long outage is cut short) [frames].
    """

    def __init__(self, path: str | Path, *, fps: float = 30.0, backend: Backend = "auto", max_fill_frames: int = 300) -> None:
        if not 1.0 <= fps <= 240.0:
            raise ConfigError(f"fps={fps!r} must be in [1, 240] Hz")
        if backend not in ("auto", "ffmpeg", "opencv"):
            raise ConfigError(f"backend={backend!r} must be one of 'auto', 'ffmpeg', 'opencv'")
        if max_fill_frames < 0:
            raise ConfigError(f"max_fill_frames={max_fill_frames!r} must be >= 0")
        self.path = Path(path)
        self.fps = float(fps)
        ffmpeg = shutil.which("ffmpeg")
        if backend == "ffmpeg" and ffmpeg is None:
            raise MissingDependencyError("the ffmpeg program is not installed: `apt-get install ffmpeg`, or use backend='opencv'")
        self.backend: str = "ffmpeg" if backend in ("auto", "ffmpeg") and ffmpeg else "opencv"
        self._ffmpeg = ffmpeg
        self._max_fill = int(max_fill_frames)
        self._proc: subprocess.Popen[bytes] | None = None
        self._writer: cv2.VideoWriter | None = None
        self._size: tuple[int, int] | None = None
        self._t0_ns: int | None = None
        self._next_index = 0
        self._last: np.ndarray | None = None
        self._frames = 0
        self._images = 0
        self._closed = False

    def __enter__(self) -> "VideoRecorder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ backends
    def _open(self, width: int, height: int) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._size = (width, height)
        if self.backend == "ffmpeg":
            cmd = [
                str(self._ffmpeg), "-hide_banner", "-loglevel", "error", "-y",
                "-f", "rawvideo", "-pix_fmt", "bgr24", "-s", f"{width}x{height}", "-r", f"{self.fps:g}", "-i", "-",
                "-an", "-c:v", "libx264", "-preset", "ultrafast", "-tune", "zerolatency", "-pix_fmt", "yuv420p",
                "-g", str(max(1, int(round(self.fps)))),
                "-movflags", "+frag_keyframe+empty_moov+default_base_moof",
                str(self.path),
            ]  # fmt: skip
            try:
                self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            except OSError as e:
                raise PrescientError(f"could not start ffmpeg to record {self.path}: {e}") from e
        else:
            fourcc = cv2.VideoWriter.fourcc(*"mp4v")
            self._writer = cv2.VideoWriter(str(self.path), fourcc, self.fps, (width, height))
            if not self._writer.isOpened():
                raise PrescientError(f"OpenCV could not open {self.path} for writing (mp4v); try backend='ffmpeg'")

    def _emit(self, img: np.ndarray) -> None:
        if self._proc is not None:
            assert self._proc.stdin is not None
            try:
                self._proc.stdin.write(np.ascontiguousarray(img).tobytes())
            except BrokenPipeError as e:
                err = self._proc.stderr.read().decode(errors="replace") if self._proc.stderr else ""
                raise PrescientError(f"ffmpeg stopped while recording {self.path}: {err.strip()}") from e
        else:
            assert self._writer is not None
            self._writer.write(img)
        self._frames += 1

    # ------------------------------------------------------------------ API
    def write(self, image_bgr: np.ndarray, t_ns: int) -> int:
        """Record what is on screen from ``t_ns`` [ns] on; returns the frames written by this call.

        Args:
            image_bgr: shape (height, width, 3) uint8, the same size on every call.
            t_ns: the time it was put on screen [ns] (any clock, non-decreasing).
        """
        if self._closed:
            raise PrescientError(f"recorder for {self.path} is closed")
        img = np.asarray(image_bgr)
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ConfigError(f"image must be (h, w, 3) uint8 BGR, got {img.shape} {img.dtype}")
        h, w = img.shape[:2]
        if self._size is None:
            self._open(w, h)
            self._t0_ns = int(t_ns)
        elif (w, h) != self._size:
            raise ConfigError(f"image size {(w, h)} differs from the recording's {self._size}")
        self._images += 1
        assert self._t0_ns is not None
        index = int(round((int(t_ns) - self._t0_ns) * self.fps / 1e9))
        written = 0
        if index < self._next_index:  # this slot is already filled
            self._last = img.copy()
            return 0
        if self._last is not None:
            fill = min(index - self._next_index, self._max_fill)
            for _ in range(fill):
                self._emit(self._last)
                written += 1
        self._emit(img)
        written += 1
        self._next_index = index + 1
        self._last = img.copy()
        return written

    @property
    def frames_written(self) -> int:
        return self._frames

    def close(self) -> RecordingSummary:
        """Finish the file (idempotent); returns what was recorded."""
        if not self._closed:
            self._closed = True
            if self._proc is not None:
                try:
                    if self._proc.stdin is not None:
                        self._proc.stdin.close()
                except BrokenPipeError:
                    pass
                try:
                    self._proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    self._proc.kill()
                    self._proc.wait()
                if self._proc.stderr is not None:
                    self._proc.stderr.close()
            if self._writer is not None:
                self._writer.release()
        w, h = self._size or (0, 0)
        return RecordingSummary(str(self.path), self.backend, self._frames, self._images, self._frames / self.fps, (w, h))
