"""The video pipeline's public display-event hook, and the one wiring of pipeline and recorder that both
``teleop operator`` and the demo's operator process run (operator_station.video_session)."""

from __future__ import annotations

import time

import cv2
import numpy as np
import pytest

from operator_station.playout_latency import PlayoutLatencyConfig
from operator_station.video_pipeline import OperatorVideoPipeline, VideoPipelineConfig
from shared.clock import MonotonicClock
from shared.errors import ConfigError
from shared.messages import ClockState, VideoFrame

MS = 1_000_000
_, _JPEG = cv2.imencode(".jpg", np.zeros((24, 32, 3), np.uint8))


def test_display_listeners_see_every_frame_shown_at_capture_time_plus_L():
    clock = MonotonicClock()
    L_ns = 60 * MS
    cfg = VideoPipelineConfig(cameras=("head",), reference_camera="head", compose=False, live_view="none",
                              latency=PlayoutLatencyConfig(fixed_latency_ns=L_ns, min_duration_ns=0, warmup_ns=0))
    p = OperatorVideoPipeline(clock, cfg)
    seen: list[tuple[int, int, int]] = []
    p.add_display_listener(lambda ev, t_ns: seen.append((ev.frame.payload.seq, ev.frame.payload.t_capture_ns, t_ns)))
    p.start()
    try:
        with pytest.raises(ConfigError, match="before the video pipeline starts"):
            p.add_display_listener(lambda ev, t_ns: None)
        t0 = clock.now_ns()
        for seq in range(10):  # robot clock = operator clock (theta 0), a frame every 20 ms
            p.on_frame(VideoFrame(seq=seq, camera="head", t_capture_ns=t0 + seq * 20 * MS, width=32, height=24,
                                  jpeg=_JPEG.tobytes(), clock=ClockState(theta_ns=0, theta_std_ns=MS, converged=True)),
                       t_arrival_ns=clock.now_ns())  # fmt: skip
            time.sleep(0.02)
        time.sleep(0.15)
    finally:
        p.stop()
    shown = [s for s in seen if s[0] >= 1]  # the first frame fixes L; every later one is scheduled
    assert [s[0] for s in shown] == sorted(s[0] for s in shown) and len(shown) >= 8
    # shown within 15 ms of capture + L (a loaded 2-core machine's scheduling)
    errors_ms = [(t - (tc + L_ns)) / MS for _, tc, t in shown]
    assert float(np.median(np.abs(errors_ms))) < 15.0, errors_ms


def test_the_overlay_takes_an_unknown_telemetry_value_for_unknown():
    """The robot sends ``tau_b_hat_s`` = "" until L is announced (telemetry carries None as ""); the overlay then
    shows no round trip instead of failing to compose every frame (the demo's video stopped so under load)."""
    from types import SimpleNamespace


    p = OperatorVideoPipeline(MonotonicClock(), VideoPipelineConfig(cameras=("head",), reference_camera="head", compose=False,
                                                                    live_view="none"))  # fmt: skip
    p.on_telemetry(SimpleNamespace(info={"tau_f_s": 0.75, "tau_b_hat_s": "", "blend_weight": 0.0}))
    assert p.overlay().round_trip_s is None
    p.on_telemetry(SimpleNamespace(info={"tau_f_s": 0.75, "tau_b_hat_s": 0.75}))
    assert p.overlay().round_trip_s == pytest.approx(1.5)
