"""The estimator's column windows against a plain ``deque(maxlen)`` of the same operations (a second
implementation): sorted insertion, capacity, dropping before a horizon, keeping the newest."""

from __future__ import annotations

from collections import deque

import numpy as np
from hypothesis import given, settings, strategies as st

from shared.clock_window import OneWayColumns, SampleColumns

OPS = st.lists(st.one_of(st.tuples(st.just("add"), st.integers(0, 60)), st.tuples(st.just("drop"), st.integers(0, 60)),
                         st.tuples(st.just("keep"), st.integers(0, 8)), st.tuples(st.just("clear"), st.just(0))),
               max_size=120)  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(ops=OPS, capacity=st.integers(1, 9))
def test_sample_columns_behave_as_a_sorted_bounded_deque(ops: list[tuple[str, int]], capacity: int) -> None:
    ref: deque[tuple[int, float]] = deque(maxlen=capacity)
    cols = SampleColumns(capacity)
    for k, (op, x) in enumerate(ops):
        if op == "add":
            ref = deque(sorted([*ref, (x, float(k))], key=lambda e: e[0]), maxlen=capacity)  # stable: after equals
            cols.add(x, float(k), 2.0 * k, 3.0 * k, np.nan)
        elif op == "drop":
            while ref and ref[0][0] < x:
                ref.popleft()
            cols.drop_older_than("t_robot_ns", x)
        elif op == "keep":
            ref = deque(list(ref)[-x:] if x else [], maxlen=capacity)
            cols.keep_last(x)
        else:
            ref.clear()
            cols.clear()
        assert len(cols) == len(ref)
        assert cols.col("t_robot_ns").tolist() == [t for t, _ in ref]
        assert cols.col("offset_ns").tolist() == [v for _, v in ref]
        assert cols.col("round_trip_ns").tolist() == [2.0 * v for _, v in ref]
        assert np.isnan(cols.col("forward_ns")).all()
        if ref:
            assert cols.newest_t_ns == ref[-1][0]


@settings(max_examples=200, deadline=None)
@given(times=st.lists(st.integers(0, 100), max_size=80), capacity=st.integers(1, 7), horizon=st.integers(0, 100))
def test_one_way_columns_keep_arrival_order_and_drop_from_the_left(times: list[int], capacity: int, horizon: int) -> None:
    ref: deque[tuple[int, float]] = deque(maxlen=capacity)
    cols = OneWayColumns(capacity)
    for k, t in enumerate(times):
        ref.append((t, float(k)))
        cols.add(t, float(k))
    while ref and ref[0][0] < horizon:  # unsorted arrivals: stops at the first newer one, as a deque would
        ref.popleft()
    cols.drop_older_than("t_robot_ns", horizon)
    assert cols.col("t_robot_ns").tolist() == [t for t, _ in ref]
    assert cols.col("forward_ns").tolist() == [v for _, v in ref]
