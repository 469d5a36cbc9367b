"""``teleop bench input``: the figure per kind from the real station loop, and a kind added by registering one
function (as the browser input will be)."""

from __future__ import annotations

import json
import threading
from contextlib import contextmanager

import numpy as np
import pytest

from lab.bench_input import INPUT_BENCH_KINDS, bench_kind, latency_figures, main, register_input_bench
from operator_station.inputs.live import LiveSource
from operator_station.retargeting import HUMAN_CHANNELS
from shared.errors import ConfigError


def test_latency_figures():
    f = latency_figures(np.arange(1.0, 101.0))
    assert f == {"input_to_command_ms_p50": 50.5, "input_to_command_ms_p99": 99.01, "input_to_command_ms_max": 100.0,
                 "n_samples": 100}  # fmt: skip
    assert latency_figures(np.empty(0))["input_to_command_ms_p99"] is None


def test_a_registered_kind_is_measured():
    """A kind fed every 25 ms from a thread: every sample is used by a command within a tick or two."""
    rest = np.zeros(len(HUMAN_CHANNELS))
    rest[HUMAN_CHANNELS.index("pelvis_z")] = 0.93

    @contextmanager
    def fed(duration_s: float):
        src = LiveSource(name="test")
        stop = threading.Event()

        def feed() -> None:
            while not stop.wait(0.025):
                src.offer(rest)

        th = threading.Thread(target=feed, daemon=True)
        th.start()
        try:
            yield src
        finally:
            stop.set()
            th.join(1.0)

    register_input_bench("test-kind")(fed)
    try:
        with pytest.raises(ConfigError, match="already registered"):
            register_input_bench("test-kind")(fed)
        fig = bench_kind("test-kind", 1.5)
    finally:
        del INPUT_BENCH_KINDS["test-kind"]
    assert fig["n_samples"] >= 30 and fig["samples_accepted"] >= fig["n_samples"]
    assert 0.0 <= fig["input_to_command_ms_p50"] <= fig["input_to_command_ms_p99"] <= fig["input_to_command_ms_max"]
    assert fig["input_to_command_ms_p50"] < 15.0  # half a tick on average, plus the machine's lateness


@pytest.mark.slow
def test_bench_cli_writes_every_kind_with_the_machine_floor(tmp_path):
    out = tmp_path / "input.json"
    code = main(["--json", str(out), "--duration-s", "2", "--floor-s", "0.5"])
    r = json.loads(out.read_text())
    kinds = {"mvn", "bvh", "browser"}
    assert set(r["kinds"]) == kinds and set(r["input_to_command_ms_p99"]) == kinds
    for kind, fig in r["kinds"].items():
        assert fig["n_samples"] >= 60 and not fig["samples_rejected"], (kind, fig)
        assert fig["met"] == (fig["input_to_command_ms_p99"] < fig["bound_ms"])
    assert code == (0 if all(f["met"] for f in r["kinds"].values()) else 1)
    assert {"sleep_jitter_ms_p99", "load_average", "steal_fraction"} <= set(r["machine_floor"])
