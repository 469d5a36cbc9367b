"""The emulator's policy for one direction: when (and whether) each message comes out (pure, seeded).

:class:`DelayLine` takes a message's send time and size and returns its release times: none when it is
lost, one normally, two when it is duplicated. It applies, in order, for each message:

1. outages (a message sent while the link is down is lost, reason ``"outage"``),
2. loss (Bernoulli or Gilbert-Elliott, reason ``"loss"``),
3. the bandwidth cap: a serialising queue; a message that would overflow the queue is dropped
   (reason ``"queue"``), otherwise it leaves the queue when its last bit is transmitted,
4. the propagation delay drawn from the profile's distribution,
5. the reorder policy: ``"independent"`` keeps each draw as it is (jitter reorders messages);
   ``"in_order"`` releases no message before the previous one (release = max(draw, previous release)),
6. duplication: the copy gets its own delay draw (so with jitter it may arrive first).

No I/O and no clock: the caller passes ``now_ns`` and a :class:`numpy.random.Generator`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.delay_profiles import (
    BernoulliLoss,
    DirectionProfile,
    GilbertElliottLoss,
    TraceDelay,
)

__all__ = ["DelayLine", "Release"]


@dataclass(frozen=True)
class Release:
    """One scheduled delivery.

    Attributes:
        t_release_ns: when the message must come out [ns] (same clock as the ``now_ns`` given).
        intended_delay_ns: t_release_ns - send time [ns].
        duplicate: this is the extra copy of a duplicated message.
    """

    t_release_ns: int
    intended_delay_ns: int
    duplicate: bool = False


class DelayLine:
    """One direction of the emulated link.

    Args:
        profile: the direction's profile.
        rng: the random generator (seed it for reproducible runs).
        t0_ns: time the profile starts at (outages are counted from it) [ns].
    """

    def __init__(self, profile: DirectionProfile, rng: np.random.Generator, t0_ns: int = 0) -> None:
        self.rng = rng
        self._ge_bad = False
        self._trace_pos = 0
        self._last_release_ns = -(2**62)
        self._tx_free_ns = -(2**62)
        self._queue: list[tuple[int, int]] = []  # (tx done time, size) of messages in the bandwidth queue
        self.submitted = 0
        self.released = 0
        self.duplicated = 0
        self.dropped: dict[str, int] = {"outage": 0, "loss": 0, "queue": 0}
        self.set_profile(profile, t0_ns)

    def set_profile(self, profile: DirectionProfile, t0_ns: int) -> None:
        """Switch to another profile from ``t0_ns`` on (messages already scheduled keep their times)."""
        self.profile = profile
        self.t0_ns = int(t0_ns)
        if isinstance(profile.delay, TraceDelay):
            n = len(profile.delay.delays_ms)
            self._trace_pos = int(self.rng.integers(0, n)) if profile.delay.mode == "sequential" else 0
        self._ge_bad = False

    @property
    def lost(self) -> int:
        return sum(self.dropped.values())

    # ------------------------------------------------------------------ one policy step each
    def _down(self, now_ns: int) -> bool:
        t_s = (now_ns - self.t0_ns) * 1e-9
        return any(o.is_down(t_s) for o in self.profile.outages)

    def _lost(self) -> bool:
        loss = self.profile.loss
        if isinstance(loss, BernoulliLoss):
            return loss.p > 0 and bool(self.rng.random() < loss.p)
        if isinstance(loss, GilbertElliottLoss):
            # transition first, then lose with the state's probability (netem's gemodel order)
            if self._ge_bad:
                if self.rng.random() < loss.p_bad_to_good:
                    self._ge_bad = False
            elif self.rng.random() < loss.p_good_to_bad:
                self._ge_bad = True
            p = loss.loss_bad if self._ge_bad else loss.loss_good
            return p > 0 and bool(self.rng.random() < p)
        return False

    def _transmit(self, now_ns: int, size_bytes: int) -> int | None:
        """Time the message leaves the bandwidth queue [ns], or None when the queue would overflow."""
        bw = self.profile.bandwidth
        if bw is None:
            return now_ns
        self._queue = [(t, s) for t, s in self._queue if t > now_ns]
        backlog = sum(s for _, s in self._queue)
        if backlog + size_bytes > bw.queue_bytes:
            return None
        start = max(now_ns, self._tx_free_ns)
        done = start + int(round(size_bytes * 8 / (bw.rate_kbit_s * 1e3) * 1e9))
        self._tx_free_ns = done
        self._queue.append((done, size_bytes))
        return done

    def _draw_ms(self) -> float:
        d = self.profile.delay
        if isinstance(d, TraceDelay) and d.mode == "sequential":
            v = d.delays_ms[self._trace_pos % len(d.delays_ms)]
            self._trace_pos += 1
            return float(v)
        return float(d.sample_ms(self.rng, 1)[0])

    def _schedule(self, now_ns: int, t_out_ns: int, duplicate: bool) -> Release:
        t = t_out_ns + int(round(self._draw_ms() * 1e6))
        if self.profile.reorder == "in_order":
            t = max(t, self._last_release_ns)
        self._last_release_ns = max(self._last_release_ns, t)
        return Release(t_release_ns=t, intended_delay_ns=t - now_ns, duplicate=duplicate)

    # ------------------------------------------------------------------ the policy
    def submit(self, now_ns: int, size_bytes: int) -> list[Release]:
        """Schedule one message sent at ``now_ns`` of ``size_bytes``; returns its releases (empty when lost)."""
        self.submitted += 1
        if self._down(now_ns):
            self.dropped["outage"] += 1
            return []
        if self._lost():
            self.dropped["loss"] += 1
            return []
        t_out = self._transmit(now_ns, size_bytes)
        if t_out is None:
            self.dropped["queue"] += 1
            return []
        out = [self._schedule(now_ns, t_out, False)]
        if self.profile.duplicate_p > 0 and self.rng.random() < self.profile.duplicate_p:
            self.duplicated += 1
            out.append(self._schedule(now_ns, t_out, True))
        self.released += len(out)
        return out

    def stats(self) -> dict[str, int]:
        return {
            "submitted": self.submitted,
            "released": self.released,
            "duplicated": self.duplicated,
            "lost": self.lost,
            **{f"dropped_{k}": v for k, v in self.dropped.items()},
        }
