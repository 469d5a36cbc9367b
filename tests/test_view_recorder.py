"""The view recording: a constant-rate MP4 that a player reads back, also after the process was killed."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
import time

import cv2
import numpy as np
import pytest

from operator_station.video_recorder import VideoRecorder

FPS = 30.0
PERIOD_NS = int(1e9 / FPS)


def _frame(i: int, w: int = 160, h: int = 96) -> np.ndarray:
    img = np.zeros((h, w, 3), np.uint8)
    img[:, :, 1] = (i * 8) % 256  # brightness encodes the index
    return img


def _read_all(path: str) -> list[np.ndarray]:
    cap = cv2.VideoCapture(path)
    assert cap.isOpened(), f"cannot open {path}"
    out = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        out.append(img)
    cap.release()
    return out


@pytest.mark.parametrize("backend", ["ffmpeg", "opencv"])
def test_constant_rate_file_fills_gaps_with_what_was_on_screen(tmp_path, backend):
    if backend == "ffmpeg" and shutil.which("ffmpeg") is None:
        pytest.skip("ffmpeg not installed")
    path = tmp_path / f"view_{backend}.mp4"
    t0 = 5_000_000_000
    # 10 frames on the grid, then a 5-period freeze (nothing shown), then 5 more; two images in one slot
    times = [t0 + k * PERIOD_NS for k in range(10)] + [t0 + k * PERIOD_NS for k in range(15, 20)]
    with VideoRecorder(path, fps=FPS, backend=backend) as rec:
        for i, t in enumerate(times):
            rec.write(_frame(i), t)
        rec.write(_frame(99), times[-1] + PERIOD_NS // 4)  # same slot as the last one: not a new frame
        summary = rec.close()
    assert summary.backend == backend
    assert summary.frames_written == 20  # 10 + 5 repeats + 5
    assert summary.images_received == 16
    frames = _read_all(str(path))
    assert len(frames) == 20
    assert frames[0].shape == (96, 160, 3)
    g = [float(f[:, :, 1].mean()) for f in frames]
    # slots 10..14 repeat image 9; the brightness ramps elsewhere (tolerance for lossy coding)
    for k in range(10, 15):
        assert abs(g[k] - g[9]) < 4.0
    assert g[15] > g[9] + 4.0


@pytest.mark.slow
def test_recording_survives_a_killed_process(tmp_path):
    """SIGKILL mid-recording: the fragmented MP4 written through ffmpeg stays playable."""
    if shutil.which("ffmpeg") is None:
        pytest.skip("ffmpeg not installed")
    path = tmp_path / "killed.mp4"
    code = textwrap.dedent(
        f"""
        import sys, time, numpy as np
        from operator_station.video_recorder import VideoRecorder
        rec = VideoRecorder({str(path)!r}, fps=30.0, backend="ffmpeg")
        t = 0
        for i in range(10_000):
            img = np.full((96, 160, 3), i % 256, np.uint8)
            rec.write(img, t)
            t += 33_333_333
            if i == 90:
                print("written", flush=True)
            time.sleep(0.002)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == b"written"
    proc.kill()
    proc.wait(timeout=10)
    deadline = time.monotonic() + 10
    frames: list[np.ndarray] = []
    while time.monotonic() < deadline:  # ffmpeg sees its input close and finishes the file
        time.sleep(0.3)
        frames = _read_all(str(path)) if path.exists() else []
        if len(frames) >= 60:
            break
    assert len(frames) >= 60, f"only {len(frames)} frames readable after the kill"
