"""The browser input-to-command latency bench: the first-use accounting on a known case, and a short real run
(station loop, console server and a WebSocket client process on loopback)."""

from __future__ import annotations

import numpy as np
import pytest

from lab.bench_input_browser import TARGET_P99_MS, first_use_latencies_ms, measure_browser_input


def test_each_sample_counts_once_at_its_first_command() -> None:
    ms = 1_000_000
    uses = [(1, 0, 4 * ms), (1, 0, 14 * ms), (2, 10 * ms, 24 * ms), (4, 30 * ms, 34 * ms), (4, 30 * ms, 44 * ms)]
    assert np.allclose(first_use_latencies_ms(uses), [4.0, 14.0, 4.0])
    assert first_use_latencies_ms([]).size == 0


@pytest.mark.slow
def test_measure_browser_input_returns_the_figures() -> None:
    out = measure_browser_input(duration_s=3.0)
    assert out["input_kind"] == "browser" and out["target_p99_ms"] == TARGET_P99_MS
    assert out["samples"] > 100 and out["refused"] == {}
    assert 0.0 <= out["input_to_command_ms_p50"] <= out["input_to_command_ms_p99"] <= out["input_to_command_ms_max"]
    # at least one tick of waiting is the floor only on average: a sample can never be used before it arrived
    assert out["input_to_command_ms_p50"] > 0.0 and out["commands_sent"] > 200
