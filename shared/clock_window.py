"""The clock estimator's sliding windows as numpy columns (pure: no I/O, no clock).

:class:`~shared.clock_sync.OffsetEstimator` refits on every exchange over up to 2400 exchanges and 4000
forward one-way samples. Held as Python objects in deques, each refit converted them to arrays again (about
20 ms per exchange on a 2-core x86_64 VM once the 120 s window was full: 40 % of a core at 20 Hz, in the
robot's process, holding the interpreter lock against its control loop). Held here as preallocated columns,
each refit reads views.

Both windows keep the semantics of a ``deque(maxlen=capacity)``: appending beyond the capacity drops the
oldest entry, and dropping "before a horizon" removes entries from the left while they are older.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SampleColumns", "OneWayColumns"]


class _Ring:
    """Columns of one length in arrays of twice the capacity; live entries are ``[lo, hi)``."""

    def __init__(self, capacity: int, dtypes: dict[str, type]) -> None:
        if capacity < 1:
            raise ValueError(f"capacity = {capacity!r} must be >= 1")
        self.capacity = capacity
        self._cols: dict[str, np.ndarray] = {name: np.zeros(2 * capacity, dtype=dt) for name, dt in dtypes.items()}
        self._lo = self._hi = 0

    def __len__(self) -> int:
        return self._hi - self._lo

    def col(self, name: str) -> np.ndarray:
        """A read-only view of one column's live entries, oldest first."""
        v = self._cols[name][self._lo : self._hi]
        v.flags.writeable = False
        return v

    def clear(self) -> None:
        self._lo = self._hi = 0

    def keep_last(self, n: int) -> None:
        """Keep only the newest ``n`` entries."""
        self._lo = max(self._lo, self._hi - max(0, n))

    def _room(self) -> None:
        if self._hi == 2 * self.capacity:  # move the live entries to the front
            n = len(self)
            for a in self._cols.values():
                a[:n] = a[self._lo : self._hi]
            self._lo, self._hi = 0, n

    def _insert(self, k: int, values: dict[str, float | int]) -> None:
        """Insert before the ``k``-th live entry (``0 <= k <= len``), shifting the newer entries right by one."""
        self._room()
        i = self._lo + min(max(k, 0), len(self))
        for name, a in self._cols.items():
            a[i + 1 : self._hi + 1] = a[i : self._hi].copy()
            a[i] = values[name]
        self._hi += 1
        if len(self) > self.capacity:
            self._lo += 1

    def drop_older_than(self, name: str, horizon: int) -> None:
        """Remove entries from the left while their ``name`` column is below ``horizon``."""
        v = self._cols[name][self._lo : self._hi]
        newer = v >= horizon
        self._lo += int(np.argmax(newer)) if newer.any() else len(v)


class SampleColumns(_Ring):
    """The exchanges of the window, sorted by ``t_robot_ns``: columns ``t_robot_ns`` (int64), ``offset_ns``,
    ``round_trip_ns``, ``backward_ns``, ``forward_ns`` (float64; NaN when unknown)."""

    def __init__(self, capacity: int) -> None:
        super().__init__(capacity, {"t_robot_ns": np.int64, "offset_ns": np.float64, "round_trip_ns": np.float64,
                                    "backward_ns": np.float64, "forward_ns": np.float64})  # fmt: skip

    def add(self, t_robot_ns: int, offset_ns: float, round_trip_ns: float, backward_ns: float, forward_ns: float) -> None:
        """Insert one exchange at its place in time (after any of the same time)."""
        t = self._cols["t_robot_ns"][self._lo : self._hi]
        k = len(t)
        if k and t_robot_ns < t[-1]:  # out-of-order completion: keep it sorted
            k = int(np.searchsorted(t, t_robot_ns, side="right"))
        self._insert(k, {"t_robot_ns": t_robot_ns, "offset_ns": offset_ns, "round_trip_ns": round_trip_ns,
                         "backward_ns": backward_ns, "forward_ns": forward_ns})  # fmt: skip

    @property
    def newest_t_ns(self) -> int:
        return int(self._cols["t_robot_ns"][self._hi - 1])


class OneWayColumns(_Ring):
    """Forward one-way samples in arrival order: columns ``t_robot_ns`` (int64) and ``forward_ns``."""

    def __init__(self, capacity: int) -> None:
        super().__init__(capacity, {"t_robot_ns": np.int64, "forward_ns": np.float64})

    def add(self, t_robot_ns: int, forward_ns: float) -> None:
        self._room()
        self._cols["t_robot_ns"][self._hi] = t_robot_ns
        self._cols["forward_ns"][self._hi] = forward_ns
        self._hi += 1
        if len(self) > self.capacity:
            self._lo += 1
