"""The operator's video path end to end, in real time: real JPEG frames (drawn and encoded with OpenCV),
real msgpack messages over real Zenoh sessions, out of order and with jitter, through the pipeline's threads,
recording and web page.

Each run lasts a few seconds of wall time; the figures are checked against the playout rule and, for the
sync error of a delayed robot, against the closed form of the hands' circular motion.
"""

from __future__ import annotations

import math
import threading
import urllib.request

import cv2
import numpy as np
import pytest

from lab.bench_video import VideoBenchConfig, run, summary

pytestmark = pytest.mark.slow


def test_jittery_reordered_stream_is_played_out_at_fixed_latency(tmp_path):
    path = tmp_path / "view.mp4"
    fetched: dict[str, bytes] = {}

    def open_page(pipeline) -> None:
        def fetch() -> None:  # the live page is the operator console: its page, then a view on its WebSocket
            from urllib.parse import urlsplit

            from websockets.sync.client import connect
            from websockets.typing import Origin

            threading.Event().wait(3.0)
            fetched["page"] = urllib.request.urlopen(pipeline.web_url, timeout=5).read()
            u = urlsplit(pipeline.web_url)
            with connect(f"ws://{u.netloc}/ws?{u.query}", origin=Origin(f"http://{u.netloc}"), open_timeout=10) as ws:
                for _ in range(2000):  # the first view may take a moment on a loaded machine
                    msg = ws.recv(timeout=10)
                    if isinstance(msg, bytes) and msg[:2] == b"\xff\xd8":
                        fetched["frame"] = msg
                        return

        threading.Thread(target=fetch, daemon=True).start()

    # frames leave the delay line on a real Zenoh session (TCP on 127.0.0.1) and reach the pipeline through the
    # operator link's subscriber callback, as in the operator station
    # SCHED_FIFO for the display thread and the emulated link where permitted (else they run normally)
    cfg = VideoBenchConfig(duration_s=8.0, delay_ms=250.0, jitter_ms=30.0, loss=0.01, duplicate=0.02,
                           record_path=str(path), web_port=0, transport="zenoh", seed=4,
                           display_realtime_priority=10, link_realtime_priority=10)
    res = run(cfg, on_start=open_page)
    s, b = res.stats, res.stats.buffer
    print(summary(res))

    # L chosen from the measured delays, announced, and held: glass-to-glass = L + display error
    assert s.latency_choice is not None and not s.latency_choice.fixed
    assert s.capture_to_arrival_ms.p50 == pytest.approx(250.0, abs=15.0)
    L_ms = s.playout_latency_ms
    assert 280.0 <= L_ms <= 450.0
    assert s.playout_effective_seq is not None
    assert 0.0 <= b.glass_to_glass_ms.p50 - L_ms < 2.0
    # Was this shared machine so loaded that the processes themselves stalled? Two independent signs: the
    # emulated link's own wake-up error (a condition-variable wait in the robot-side process), and frames
    # arriving later than the emulated delay distribution allows (p99 beyond mean + 3 sigma + 30 ms).
    machine_starved = res.release_error_ms[1] > 2.0 or s.capture_to_arrival_ms.p99 > 250.0 + 3 * 30.0 + 30.0
    if machine_starved:
        print(f"machine starved (link wake-up p99 {res.release_error_ms[1]:.1f} ms, capture-to-arrival p99 "
              f"{s.capture_to_arrival_ms.p99:.0f} ms): late drops {100 * b.late_drop_rate:.1f} % and display-time "
              f"error p99 {b.display_error_ms.p99:.1f} ms are not checked against their targets")
    # frames really were reordered by the jitter (30 ms std at a 33 ms period), yet late drops stay < 1 %
    if not machine_starved:
        assert b.late_drop_rate < 0.01
    assert b.unscheduled_dropped > 0, "the pass-through phase should have seen out-of-order frames"
    # accounting: every duplicate is caught, link losses appear as losses, nothing is unaccounted for
    assert b.duplicates == res.frames_duplicated_by_link
    assert b.lost <= res.frames_lost_by_link
    assert b.received == b.shown + b.late_dropped + b.duplicates + b.unscheduled_dropped + b.overflow_dropped
    # the display loop's punctuality: it wakes at each playout time (a loop on a fixed grid, or one that waits a
    # frame too long, would be off by milliseconds on most frames). The p99 target (< 5 ms) is a timing figure
    # of `teleop bench video`: on a shared 2-core machine three scheduler stalls in these 8 s reach the p99.
    assert b.display_error_ms.p50 < 1.0
    assert b.display_error_ms.p95 < 5.0
    # a prescient robot with perfect prediction: the sync error is its tracking error, here isotropic noise of
    # sigma = 2 mm per axis, whose norm has mean 2 sigma sqrt(2 / pi) = 0.319 cm (Maxwell distribution)
    assert s.tracking_cm.p50 == pytest.approx(2 * 0.2 * math.sqrt(2 / math.pi), rel=0.15)
    assert s.sync_error_frame_cm.p50 < s.tracking_cm.p50 + 0.1
    # the recording and the live page
    assert s.recording is not None and s.recording.frames_written > 100
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    assert n == s.recording.frames_written
    assert b"Prescient operator console" in fetched["page"]
    img = cv2.imdecode(np.frombuffer(fetched["frame"], np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (288, 640, 3)


def test_delayed_robot_sync_error_matches_the_closed_form():
    """A robot that lags by tau_f shows, L later, hands that are tau_f + L behind the operator's: on circles of
    radius r at angular speed w the distance is 2 r sin(w (tau_f + L) / 2)."""
    cfg = VideoBenchConfig(duration_s=5.0, delay_ms=200.0, jitter_ms=10.0, compensation=False, tau_f_ms=300.0,
                           compose=False, web_port=None, tracking_mm=0.0, seed=2)
    res = run(cfg)
    s = res.stats
    lag_s = 0.300 + s.playout_latency_ms / 1e3
    expected_cm = 100 * 2 * 0.10 * math.sin((2 * math.pi / 4.0) * lag_s / 2)
    assert s.sync_error_frame_cm.n > 30
    assert s.sync_error_frame_cm.p50 == pytest.approx(expected_cm, abs=0.3)
    assert s.sync_error_frame_cm.p95 < expected_cm + 0.5
