"""What the robot has received from the operator: samples sorted by operator time, bounded.

Commands cross a jittery network (the paper's profile, forward delay Normal(750 ms, 100 ms) per message, reorders
about half of adjacent commands, NETWORK.md). The history keeps two views of the same stream:

- every valid sample, **sorted by the operator's timestamp** and without duplicates: this is what the predictor
  and the motion segmentation read (a late sample still carries information about the motion);
- the **newest command by sequence number**: what the robot executes when it runs uncompensated ("delayed
  command"). A command older (by sequence) than the newest one received is never executed, but it is kept.

Rules of :meth:`CommandHistory.add` (pure, no clock: the arrival time is passed in):

1. the values are validated with :func:`shared.channels.validate_command_vector`; an invalid command is
   rejected (outcome ``"invalid"``) and the history is unchanged — the robot keeps running on what it had;
2. a sequence number already held is a duplicate (``"duplicate"``), one at or below a sequence already evicted
   from the bounded history is ``"expired"``: both dropped;
3. a sample whose sequence is below the newest received is ``"late"``: stored in time order, not executable;
4. otherwise ``"newest"``: stored and becomes the executable command.

The history holds at most ``max_samples`` samples; the oldest (by operator time) are dropped first.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import Literal

import numpy as np

from shared.channels import N_CHANNELS, validate_command_vector
from shared.errors import ConfigError, ValidationError

__all__ = ["HeldCommand", "AddOutcome", "CommandHistory"]

AddOutcome = Literal["newest", "late", "duplicate", "expired", "invalid"]


@dataclass(frozen=True)
class HeldCommand:
    """One received command.

    Attributes:
        seq: the operator's sequence number (strictly increasing at the sender).
        t_operator_ns: the command's timestamp, operator clock [ns].
        values: shape (N_CHANNELS,), :data:`shared.channels.CHANNEL_NAMES` order, SI units; read-only.
        t_arrival_ns: when it was received, robot clock [ns].
    """

    seq: int
    t_operator_ns: int
    values: np.ndarray
    t_arrival_ns: int


class CommandHistory:
    """Received samples sorted by operator time, duplicates dropped, bounded; the newest by sequence.

    Args:
        max_samples: most samples held (the oldest by operator time are evicted first), >= 2.
    """

    def __init__(self, *, max_samples: int = 6000) -> None:
        if max_samples < 2:
            raise ConfigError(f"max_samples must be >= 2, got {max_samples!r}")
        self._max = int(max_samples)
        self._t: list[int] = []  # operator times, sorted
        self._items: list[HeldCommand] = []  # same order as _t
        self._seqs: set[int] = set()
        self._evicted_max_seq: int | None = None
        self._newest: HeldCommand | None = None
        #: outcome -> count, for the station's statistics
        self.counts: dict[str, int] = {"newest": 0, "late": 0, "duplicate": 0, "expired": 0, "invalid": 0}

    def __len__(self) -> int:
        return len(self._items)

    @property
    def newest(self) -> HeldCommand | None:
        """The command with the highest sequence number received (the delayed command), or None."""
        return self._newest

    @property
    def latest_time_ns(self) -> int | None:
        """The highest operator timestamp held [ns] (equal to the newest's for a monotonic sender)."""
        return self._t[-1] if self._t else None

    def add(self, seq: int, t_operator_ns: int, values: np.ndarray, t_arrival_ns: int) -> AddOutcome:
        """Insert one received command (rules in the module docstring); never raises on bad data.

        Args:
            seq: sequence number.
            t_operator_ns: timestamp, operator clock [ns].
            values: shape (N_CHANNELS,).
            t_arrival_ns: arrival time, robot clock [ns].

        Returns:
            ``"newest"``, ``"late"``, ``"duplicate"``, ``"expired"`` or ``"invalid"``.
        """
        try:
            v = validate_command_vector(values).copy()
        except ValidationError:
            self.counts["invalid"] += 1
            return "invalid"
        seq = int(seq)
        t_op = int(t_operator_ns)
        if seq in self._seqs:
            self.counts["duplicate"] += 1
            return "duplicate"
        if self._evicted_max_seq is not None and seq <= self._evicted_max_seq:
            self.counts["expired"] += 1
            return "expired"
        v.setflags(write=False)
        item = HeldCommand(seq=seq, t_operator_ns=t_op, values=v, t_arrival_ns=int(t_arrival_ns))
        i = bisect.bisect_right(self._t, t_op)
        self._t.insert(i, t_op)
        self._items.insert(i, item)
        self._seqs.add(seq)
        outcome: AddOutcome
        if self._newest is None or seq > self._newest.seq:
            self._newest = item
            outcome = "newest"
        else:
            outcome = "late"
        while len(self._items) > self._max:
            old = self._items.pop(0)
            self._t.pop(0)
            self._seqs.discard(old.seq)
            if self._evicted_max_seq is None or old.seq > self._evicted_max_seq:
                self._evicted_max_seq = old.seq
        self.counts[outcome] += 1
        return outcome

    def window(self, t_from_ns: int | None = None, t_to_ns: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Samples with ``t_from_ns <= t_operator_ns <= t_to_ns`` in operator-time order.

        Returns:
            times (n,) [ns, int64] and values (n, N_CHANNELS) (copies).
        """
        lo = 0 if t_from_ns is None else bisect.bisect_left(self._t, int(t_from_ns))
        hi = len(self._t) if t_to_ns is None else bisect.bisect_right(self._t, int(t_to_ns))
        t = np.array(self._t[lo:hi], dtype=np.int64)
        if hi > lo:
            v = np.stack([it.values for it in self._items[lo:hi]])
        else:
            v = np.zeros((0, N_CHANNELS))
        return t, v

    def value_at(self, t_operator_ns: int) -> np.ndarray | None:
        """Linear interpolation of the received samples at an operator time (clamped at the ends), shape
        (N_CHANNELS,); None when empty."""
        if not self._items:
            return None
        i = bisect.bisect_left(self._t, int(t_operator_ns))
        if i <= 0:
            return self._items[0].values.copy()
        if i >= len(self._t):
            return self._items[-1].values.copy()
        t0, t1 = self._t[i - 1], self._t[i]
        w = (int(t_operator_ns) - t0) / (t1 - t0)
        return (1.0 - w) * self._items[i - 1].values + w * self._items[i].values
