"""`teleop bench video` runs and prints its figures as JSON."""

from __future__ import annotations

import json

import pytest

from lab.cli import main as teleop

pytestmark = pytest.mark.slow


def test_bench_video_prints_figures(capsys):
    rc = teleop(["bench", "video", "--duration-s", "2.5", "--delay-ms", "60", "--jitter-ms", "5", "--no-view",
                 "--latency-ms", "120", "--floor-s", "1"])
    assert rc == 0
    out = capsys.readouterr().out
    figures = json.loads(out[out.index("{"):])
    assert figures["frames_sent"] == 150  # 2.5 s x 30 Hz x 2 cameras
    assert figures["playout_latency_ms"] == 120.0
    assert figures["late_dropped"] == 0
    assert figures["glass_to_glass_ms_p50"] == pytest.approx(120.0, abs=2.0)
