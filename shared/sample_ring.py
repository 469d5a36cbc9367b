"""A fixed-size ring of float samples backed by a numpy array.

Appending is O(1); :meth:`SampleRing.values` copies the kept samples in one memcpy, so a statistics snapshot
can be taken under a lock shared with a real-time thread and the percentiles computed after releasing it.
The array is written once when the ring is created, so its pages are resident from the start: a long run's
resident memory does not creep up while the ring fills (8 bytes a sample, against about 32 for a deque of
Python floats). :attr:`SampleRing.peak` is the largest sample since creation, kept or not.
"""

from __future__ import annotations

import numpy as np

from shared.errors import ConfigError

__all__ = ["SampleRing"]


class SampleRing:
    """The most recent ``capacity`` samples (not thread-safe; the owner locks).

    Args:
        capacity: samples kept, >= 1.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ConfigError(f"capacity={capacity!r} must be >= 1")
        self._a = np.full(int(capacity), np.nan, dtype=np.float64)  # written: resident from the start
        self._n = 0  # total appended
        self.peak = -np.inf

    def __len__(self) -> int:
        return min(self._n, self._a.shape[0])

    @property
    def total(self) -> int:
        """Samples appended since creation (including those overwritten)."""
        return self._n

    def append(self, x: float) -> None:
        self._a[self._n % self._a.shape[0]] = x
        self._n += 1
        if x > self.peak:
            self.peak = float(x)

    def values(self) -> np.ndarray:
        """A copy of the kept samples, oldest first, shape (len(self),)."""
        cap = self._a.shape[0]
        if self._n <= cap:
            return self._a[: self._n].copy()
        i = self._n % cap
        return np.concatenate((self._a[i:], self._a[:i]))

    def max(self, default: float = 0.0) -> float:
        return float(self.values().max()) if len(self) else default
