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

    before = rss_kb()
    ring = SampleRing(1_000_000)  # 8 MB
    after_create = rss_kb()
    for x in range(1_000_000):
        ring.append(0.5)
    after_fill = rss_kb()
    assert after_create - before > 7_000  # allocated and resident at once
    assert after_fill - after_create < 1_500  # filling adds (almost) nothing


def test_capacity_must_be_positive():
    with pytest.raises(ConfigError):
        SampleRing(0)
