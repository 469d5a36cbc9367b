"""A token bucket: at most ``burst`` events at once and ``rate_per_s`` on average (pure: time comes in).

The robot's links use it to bound the work an attacker can cause: a message beyond its key's (or key id's)
budget is dropped before its signature is checked, and counted (``rate_limited``).
"""

from __future__ import annotations

from dataclasses import dataclass

from shared.errors import ConfigError

__all__ = ["BucketConfig", "TokenBucket"]


@dataclass(frozen=True)
class BucketConfig:
    """Settings of a :class:`TokenBucket`.

    Attributes:
        rate_per_s: tokens added per second (the long-run bound) [1/s].
        burst: bucket size: the most events accepted at once after a quiet period.
    """

    rate_per_s: float
    burst: float

    def __post_init__(self) -> None:
        if not self.rate_per_s > 0 or not self.burst >= 1:
            raise ConfigError(f"a token bucket needs rate_per_s > 0 and burst >= 1, got {self.rate_per_s!r}, {self.burst!r}")


class TokenBucket:
    """Classic token bucket (not thread-safe: guard it with the caller's lock).

    Args:
        config: rate and burst.
        now_s: time of creation [s] (any monotonic clock; the bucket starts full).
    """

    def __init__(self, config: BucketConfig, now_s: float) -> None:
        self.config = config
        self._tokens = float(config.burst)
        self._t_s = float(now_s)
        self.taken = 0
        self.refused = 0

    def take(self, now_s: float, n: float = 1.0) -> bool:
        """Take ``n`` tokens at time ``now_s`` [s] if there are enough; returns whether it did."""
        dt = max(0.0, float(now_s) - self._t_s)
        self._t_s = max(self._t_s, float(now_s))
        self._tokens = min(self.config.burst, self._tokens + dt * self.config.rate_per_s)
        if self._tokens >= n:
            self._tokens -= n
            self.taken += 1
            return True
        self.refused += 1
        return False
