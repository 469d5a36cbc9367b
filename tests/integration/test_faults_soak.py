"""The soak bench's measures: memory figures of an analytic RSS series, and the process-tree RSS against a
child process that holds a known amount of memory."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from lab.bench_soak import memory_figures, rss_tree_bytes


def test_memory_figures_of_a_linear_series():
    t = np.arange(0, 600, 5.0)  # 10 min, every 5 s
    r = 100.0 + 0.5 * t / 60.0  # 0.5 MB/min
    m = memory_figures(t, r, warmup_s=120.0)
    assert m["slope_mb_per_min"] == pytest.approx(0.5, rel=1e-9)
    # medians of the first and last minute after the warm-up: 120..180 s and 540..595 s
    assert m["growth_mb"] == pytest.approx(0.5 * (np.median(t[t >= 535]) - np.median(t[(t >= 120) & (t <= 180)])) / 60)
    assert m["rss_after_warmup_mb"] == pytest.approx(101.0)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_rss_of_the_tree_counts_a_child_holding_memory():
    code = "import time, numpy as np; a = np.ones(50_000_000 // 8); print('ready', flush=True); time.sleep(30)"
    before = rss_tree_bytes(os.getpid())
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "ready"
        time.sleep(0.2)
        own_child = rss_tree_bytes(child.pid)
        assert own_child > 50e6  # the 50 MB array is resident (touched by np.ones)
        assert rss_tree_bytes(os.getpid()) - before > 45e6  # seen through the parent's tree
    finally:
        child.kill()
        child.wait()
    assert rss_tree_bytes(child.pid) == 0  # gone
