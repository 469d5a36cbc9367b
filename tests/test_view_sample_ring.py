"""SampleRing keeps exactly the most recent samples, oldest first (checked against a deque), its peak over
all samples, and its memory resident from creation."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from shared.sample_ring import SampleRing
from shared.errors import ConfigError


@given(st.integers(min_value=1, max_value=20), st.lists(st.floats(-1e6, 1e6), max_size=80))
def test_ring_matches_a_bounded_deque(capacity, xs):
    ring, ref = SampleRing(capacity), deque(maxlen=capacity)
    for x in xs:
        ring.append(x)
        ref.append(x)
    np.testing.assert_array_equal(ring.values(), np.asarray(list(ref), dtype=np.float64))
    assert len(ring) == len(ref) and ring.total == len(xs)
    v = ring.values()
    if len(v):
        v[0] = 12345.0  # a copy: the ring is unchanged
        assert ring.values()[0] != 12345.0 or list(ref)[0] == 12345.0


@given(st.integers(min_value=1, max_value=10), st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=60))
def test_peak_is_the_maximum_of_everything_appended_kept_or_not(capacity, xs):
    ring = SampleRing(capacity)
    for x in xs:
        ring.append(x)
    assert ring.peak == max(xs)


def test_the_rings_pages_are_resident_from_the_start():
    """A long run's resident memory must not creep up while the ring fills: every page is written at creation."""

    def rss_kb() -> int:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))

    # 40 MB: above glibc's largest dynamic mmap threshold (32 MB), so the block is always freshly mapped and
    # not recycled from memory that earlier tests left resident
    before = rss_kb()
    ring = SampleRing(5_000_000)
    after_create = rss_kb()
    for _ in range(1_000_000):  # the first 8 MB of it
        ring.append(0.5)
    after_fill = rss_kb()
    assert after_create - before > 36_000  # allocated and resident at once
    assert after_fill - after_create < 2_000  # filling adds (almost) nothing


def test_capacity_must_be_positive():
    with pytest.raises(ConfigError):
        SampleRing(0)
