"""SampleRing keeps exactly the most recent samples, oldest first (checked against a deque)."""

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


def test_capacity_must_be_positive():
    with pytest.raises(ConfigError):
        SampleRing(0)
