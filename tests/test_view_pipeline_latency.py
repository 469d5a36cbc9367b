"""The pipeline's choice and announcement of L, driven with a manual clock (no threads started)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from operator_station.jitter_buffer import PushOutcome
from operator_station.playout_latency import PlayoutLatencyConfig
from operator_station.video_pipeline import OperatorVideoPipeline, VideoPipelineConfig
from shared.clock import ManualClock
from shared.errors import ConfigError
from shared.messages import ClockState, Telemetry, VideoFrame

MS = 1_000_000
THETA = 4_000 * MS  # operator clock - robot clock
_, _JPEG = cv2.imencode(".jpg", np.zeros((24, 32, 3), np.uint8))
JPEG = _JPEG.tobytes()


def _frame(camera: str, seq: int, converged: bool = True) -> VideoFrame:
    return VideoFrame(seq=seq, camera=camera, t_capture_ns=seq * 33 * MS, width=32, height=24, jpeg=JPEG,
                      clock=ClockState(theta_ns=THETA, theta_std_ns=2 * MS, converged=converged))


def test_latency_is_chosen_after_convergence_announced_and_changed_at_a_future_boundary():
    clock = ManualClock()
    cfg = VideoPipelineConfig(
        cameras=("head", "external"), compose=False, live_view="none", change_lead_frames=30,
        latency=PlayoutLatencyConfig(min_samples=20, min_duration_ns=0, warmup_ns=0),
    )
    p = OperatorVideoPipeline(clock, cfg)
    delay = 700 * MS
    seq = 0
    for seq in range(40):
        clock.t_ns = seq * 33 * MS + THETA + delay
        for cam in cfg.cameras:
            assert p.on_frame(_frame(cam, seq, converged=seq >= 15)) == PushOutcome.QUEUED
        if seq < 24:  # 20 converged samples over both cameras are reached at seq 24 (external)
            assert p.playout_latency_ns() is None and p.playout_effective_seq() is None
    # constant delay: L = 700 + 3 * 2 (offset) + 5 (scheduling) = 711 -> 720 ms
    assert p.playout_latency_ns() == 720 * MS
    assert p.playout_effective_seq() == 25
    st = p.stats()
    assert st.capture_to_arrival_ms.p50 == pytest.approx(700.0)
    assert st.latency_choice is not None and st.latency_choice.n_samples == 20
    eff = p.request_playout_latency(800 * MS)
    assert eff == seq + 1 + 30
    assert p.playout_latency_ns() == 800 * MS and p.playout_effective_seq() == eff


def test_bad_payloads_and_unknown_cameras_are_counted_and_dropped():
    p = OperatorVideoPipeline(ManualClock(), VideoPipelineConfig(compose=False, live_view="none"))
    assert p.on_payload(b"\x00garbage") is None
    assert p.on_frame(_frame("left_eye", 0)) is None
    assert p.on_payload(_frame("head", 0).encode()) == PushOutcome.QUEUED
    assert p.stats().payload_errors == 2


def test_config_is_validated():
    with pytest.raises(ConfigError, match="reference_camera"):
        VideoPipelineConfig(cameras=("external",))
    with pytest.raises(ConfigError, match="compose"):
        VideoPipelineConfig(compose=False, record_path="x.mp4", live_view="none")
    with pytest.raises(ConfigError, match="record_backend"):
        VideoPipelineConfig(record_backend="vlc")
    with pytest.raises(ConfigError, match="live_view"):
        VideoPipelineConfig(live_view="tv")
    with pytest.raises(ConfigError, match="unknown overlay"):
        OperatorVideoPipeline(ManualClock(), VideoPipelineConfig(compose=False, live_view="none")).set_overlay(rtt=1)


def test_an_explicit_latency_before_the_automatic_choice_wins():
    clock = ManualClock()
    cfg = VideoPipelineConfig(cameras=("head",), compose=False, live_view="none", change_lead_frames=5,
                              latency=PlayoutLatencyConfig(min_samples=5, min_duration_ns=0, warmup_ns=0))
    p = OperatorVideoPipeline(clock, cfg)
    clock.t_ns = THETA + 300 * MS
    p.on_frame(_frame("head", 0))
    assert p.request_playout_latency(900 * MS) == 1 + 5
    assert p.recommended_playout_latency_ns() is None
    for seq in range(1, 12):
        clock.t_ns = seq * 33 * MS + THETA + 300 * MS
        p.on_frame(_frame("head", seq))
    assert p.playout_latency_ns() == 900 * MS and p.playout_effective_seq() == 6
    assert p.recommended_playout_latency_ns() == 320 * MS  # 300 + 3 * 2 (offset) + 5 (scheduling) -> 320


def test_overlay_takes_task_blend_and_round_trip_from_telemetry():
    p = OperatorVideoPipeline(ManualClock(), VideoPipelineConfig(compose=False, live_view="none"))
    assert p.overlay().round_trip_s is None and p.overlay().task is None
    tel = Telemetry(seq=0, t_robot_ns=0, joint_names=(), joint_positions=np.zeros(0), l_hand=np.zeros(3),
                    r_hand=np.zeros(3), com=np.zeros(3), reference=np.zeros(20), reference_source="blend",
                    info={"task": "BottleTable", "blend_weight": 0.25, "tau_f_s": 0.8, "tau_b_hat_s": 0.75})
    p.on_telemetry(tel)
    o = p.overlay()
    assert (o.task, o.blend_weight) == ("BottleTable", 0.25)
    assert o.round_trip_s == pytest.approx(1.55)
    p.set_overlay(task="override")
    assert p.overlay().task == "override"
