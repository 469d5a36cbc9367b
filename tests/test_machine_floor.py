"""The machine floor's statistics on constructed inputs, its loops with an injected clock, and the load."""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import pytest

from lab.machine_floor import (
    BackgroundLoad,
    CpuTimes,
    FloorConfig,
    FloorRun,
    add_floor_arguments,
    bound_ms,
    delay_bound_ms,
    floor_p99_ms,
    floor_config_from_args,
    floor_lines,
    jitter_figures,
    parse_cpu_model,
    parse_proc_stat,
    sleep_errors_ms,
    steal_fraction,
)
from shared.errors import ConfigError

PROC_STAT = """cpu  310063 39259 52279 353599 5708 0 2983 2995 100 0
cpu0 155000 19000 26000 176000 2800 0 1500 1500 50 0
intr 123 4 5
ctxt 999
"""


def test_known_percentiles():
    fig = jitter_figures(np.arange(101, dtype=float), "x_ms")  # 0..100: p50 50, p99 99, max 100
    assert fig == {"x_ms_p50": 50.0, "x_ms_p99": 99.0, "x_ms_max": 100.0}
    assert jitter_figures([], "x_ms") == {"x_ms_p50": None, "x_ms_p99": None, "x_ms_max": None}


def test_proc_stat_parsed_for_steal():
    t = parse_proc_stat(PROC_STAT)
    assert t.steal == 2995
    assert t.total == 310063 + 39259 + 52279 + 353599 + 5708 + 0 + 2983 + 2995  # guest not counted twice
    later = CpuTimes(total=t.total + 1000, steal=t.steal + 80)
    assert steal_fraction(t, later) == pytest.approx(0.08)
    assert steal_fraction(t, t) is None
    old_kernel = parse_proc_stat("cpu 10 0 5 85\n")  # no steal field
    assert old_kernel == CpuTimes(total=100, steal=0)
    with pytest.raises(ConfigError, match="cpu"):
        parse_proc_stat("intr 1 2\n")


def test_cpu_model_and_bound():
    assert parse_cpu_model("processor\t: 0\nmodel name\t: AMD EPYC 7B13\n") == "AMD EPYC 7B13"
    assert parse_cpu_model("processor : 0\n") is None
    assert bound_ms(2.0, 0.4, 1.0) == 2.0  # quiet machine: the fixed bound
    assert bound_ms(2.0, 2.9, 1.0) == pytest.approx(3.9)  # noisy machine: floor + margin
    assert bound_ms(2.0, None, 1.0) == 2.0


def test_delivered_delay_bound_grows_with_the_floor_beyond_a_quiet_one():
    quiet = {"sleep_jitter_ms_p99": 0.6, "condition_wait_ms_p99": 0.9}
    noisy = {"sleep_jitter_ms_p99": 2.9, "condition_wait_ms_p99": 3.0}
    assert floor_p99_ms(noisy) == 3.0 and floor_p99_ms({}) is None
    assert delay_bound_ms(250.0, 5.0, quiet) == 255.0  # a quiet machine: the fixed margin alone
    assert delay_bound_ms(250.0, 5.0, noisy) == pytest.approx(259.0)  # 2 wake-ups, each 2 ms later
    assert delay_bound_ms(250.0, 5.0, noisy, wakeups=1) == pytest.approx(257.0)
    assert delay_bound_ms(250.0, 5.0, {"sleep_jitter_ms_p99": None, "condition_wait_ms_p99": None}) == 255.0


def test_sleep_loop_with_injected_clock():
    now = [0.0]
    lateness = iter([0.001, 0.002, 0.0] * 10)

    def sleep(s: float) -> None:
        now[0] += s + next(lateness)

    e = sleep_errors_ms(0.05, 0.005, 100, sleep=sleep, clock=lambda: now[0])
    assert e.size == 9  # the 9th sleep starts at 49 ms, inside the 50 ms budget
    assert np.allclose(e, [1, 2, 0, 1, 2, 0, 1, 2, 0])
    assert sleep_errors_ms(10.0, 0.005, 3, sleep=sleep, clock=lambda: now[0]).size == 3


def test_config_and_options():
    with pytest.raises(ConfigError, match="--floor-s"):
        FloorConfig(duration_s=11.0)
    with pytest.raises(ConfigError, match="--load"):
        FloorConfig(load_processes=-1)
    p = argparse.ArgumentParser()
    add_floor_arguments(p)
    cfg = floor_config_from_args(p.parse_args(["--floor-s", "0.2", "--load", "2"]))
    assert cfg.duration_s == 0.2 and cfg.load_processes == 2


def test_floor_run_short_with_load_cleans_up():
    lines: list[str] = []
    with FloorRun(FloorConfig(duration_s=0.2, load_processes=1), log=lines.append) as run:
        procs = list(run._load.procs)
        assert len(procs) == 1 and procs[0].poll() is None
    assert all(p.poll() is not None for p in procs)  # stopped at the end
    f = run.figures
    assert f["sleeps"] > 0 and f["condition_waits"] > 0 and f["load_processes"] == 1
    assert f["sleep_jitter_ms_p50"] >= 0 and f["condition_wait_ms_p99"] >= f["condition_wait_ms_p50"]
    assert f["cpus"] == os.cpu_count() and len(f["load_average"]) == 3
    if os.path.exists("/proc/stat"):
        assert 0.0 <= f["steal_fraction"] <= 1.0
    assert len(lines) == 2 and "sleep_jitter_ms_p99" in lines[0] and "condition_wait_ms_p99" in lines[1]
    assert floor_lines(f) == lines


def test_floor_zero_is_not_measured():
    with FloorRun(FloorConfig(duration_s=0.0), log=lambda s: None) as run:
        pass
    assert run.figures["sleep_jitter_ms_p99"] is None and run.figures["sleeps"] == 0


def test_load_stopped_on_interrupt():
    load = BackgroundLoad(1, max_s=30.0)
    with pytest.raises(KeyboardInterrupt):
        with load:
            procs = list(load.procs)
            time.sleep(0.1)
            raise KeyboardInterrupt
    assert all(p.poll() is not None for p in procs)
