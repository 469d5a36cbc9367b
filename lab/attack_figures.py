"""The attack campaign's figures from what its probe recorded (pure: samples in, numbers out).

The probe of ``teleop bench attacks`` keeps one :class:`TickSample` per telemetry message of the robot (the robot
stamps each with its tick's start on its clock, which in the campaign is this machine's monotonic clock, the one
the attackers stamp their windows with) and a series of the robot process's resident memory.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["TickSample", "longest_tick_gap_ms", "counter_delta", "accepted_of_seqs", "backlog_s", "peak_growth_mb",
           "values_seen", "count_between"]


@dataclass(frozen=True)
class TickSample:
    """One robot tick as its telemetry told it.

    Attributes:
        seq: the tick's index (telemetry seq: consecutive ticks have consecutive seqs).
        t_robot_ns: the tick's start on the robot clock [ns].
        rejected_total: payloads the robot's link had refused so far (all keys).
        accepted: commands the station had accepted so far.
        playout_latency_ms: the operator playout latency L the robot used [ms] (-1: none).
        estop: the robot's e-stop state ("clear", "stopping", "disabled").
        command_seq: the newest command seq of the current operator run the station had accepted (-1: none).
    """

    seq: int
    t_robot_ns: int
    rejected_total: int
    accepted: int
    playout_latency_ms: float
    estop: str
    command_seq: int = -1


def _in(samples: Sequence[TickSample], t0_ns: int, t1_ns: int) -> list[TickSample]:
    return sorted((s for s in samples if t0_ns <= s.t_robot_ns <= t1_ns), key=lambda s: s.seq)


def longest_tick_gap_ms(samples: Sequence[TickSample], t0_ns: int, t1_ns: int) -> float | None:
    """Longest interval between the starts of two consecutive ticks within [t0, t1] [ms] (None: fewer than two).

    Only pairs of consecutive seqs count (a lost telemetry message is not taken for a long tick); the gap from the
    last tick before the window into it counts too, so a loop frozen across the window's start is seen.
    """
    s = sorted(samples, key=lambda x: x.seq)
    gaps = [
        (b.t_robot_ns - a.t_robot_ns) * 1e-6
        for a, b in zip(s, s[1:])
        if b.seq == a.seq + 1 and b.t_robot_ns >= t0_ns and a.t_robot_ns <= t1_ns
    ]
    return max(gaps) if gaps else None


def counter_delta(samples: Sequence[TickSample], attr: str, t0_ns: int, t1_ns: int) -> int | None:
    """How much a cumulative counter (``rejected_total`` or ``accepted``) grew between the last tick at or before
    t0 and the last tick at or before t1 (None: no tick before t0 or none before t1)."""
    s = sorted(samples, key=lambda x: x.t_robot_ns)
    before = [x for x in s if x.t_robot_ns <= t0_ns]
    until = [x for x in s if x.t_robot_ns <= t1_ns]
    if not before or not until:
        return None
    return int(getattr(until[-1], attr) - getattr(before[-1], attr))


def accepted_of_seqs(samples: Sequence[TickSample], seq_first: int, seq_last: int, t_horizon_ns: int) -> int | None:
    """How many commands the station accepted while its newest accepted seq went from below ``seq_first`` to
    ``seq_last``: the commands of those seqs that were executed, however late they arrived (until ``t_horizon_ns``).

    The count runs from the last tick whose newest seq is below ``seq_first`` to the first tick whose newest seq
    is at least ``seq_last`` (or the last tick before the horizon, when the last ones never arrived). It counts
    every command accepted meanwhile, so it is exact when only that operator's commands are accepted (what
    ``commands_executed_from_other_identities`` checks). None: no tick before ``seq_first``.
    """
    s = sorted((x for x in samples if x.t_robot_ns <= t_horizon_ns), key=lambda x: x.t_robot_ns)
    before = [x for x in s if x.command_seq < seq_first]
    if not before:
        return None
    start = before[-1]
    later = [x for x in s if x.t_robot_ns > start.t_robot_ns]
    end = next((x for x in later if x.command_seq >= seq_last), later[-1] if later else start)
    return int(end.accepted - start.accepted)


def count_between(times_ns: Sequence[int], t0_ns: int, t1_ns: int) -> int:
    """How many of ``times_ns`` lie in [t0, t1]."""
    return sum(1 for t in times_ns if t0_ns <= t <= t1_ns)


def backlog_s(samples: Sequence[TickSample], t_end_ns: int, horizon_s: float = 5.0) -> float:
    """Time from ``t_end_ns`` (a flood's end) to the last tick within ``horizon_s`` after it at which the link's
    refusal count was still rising [s]: how long refused messages were still being processed (0: none after)."""
    s = _in(samples, t_end_ns - 10**9, t_end_ns + int(horizon_s * 1e9))
    last = None
    for a, b in zip(s, s[1:]):
        if b.rejected_total > a.rejected_total and b.t_robot_ns > t_end_ns:
            last = b.t_robot_ns
    return 0.0 if last is None else (last - t_end_ns) * 1e-9


def peak_growth_mb(series: Sequence[tuple[int, float]], t0_ns: int, t1_ns: int) -> float | None:
    """Peak of a memory series (t_ns, MB) within [t0, t1] minus its last value before t0 [MB]."""
    arr = np.asarray(series, dtype=np.float64).reshape(-1, 2)
    before = arr[arr[:, 0] < t0_ns]
    during = arr[(arr[:, 0] >= t0_ns) & (arr[:, 0] <= t1_ns)]
    if before.size == 0 or during.size == 0:
        return None
    return float(during[:, 1].max() - before[-1, 1])


def values_seen(samples: Sequence[TickSample], attr: str, t0_ns: int, t1_ns: int) -> list:
    """The distinct values of ``attr`` over the ticks in [t0, t1], in order of first appearance."""
    out: list = []
    for x in _in(samples, t0_ns, t1_ns):
        v = getattr(x, attr)
        if v not in out:
            out.append(v)
    return out
