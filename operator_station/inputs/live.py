"""The base of live operator inputs: a device feeds human-space samples, the station polls the newest one.

A receiver thread (a UDP socket, a file played in real time, a WebSocket) calls :meth:`LiveSource.offer` with
each human-space sample (:data:`operator_station.retargeting.HUMAN_CHANNELS`) and its arrival time, or
:meth:`LiveSource.reject` with the reason when what arrived cannot be used. Each sample is retargeted to the
20 command channels there, on arrival (a few hundred microseconds that then overlap the wait for the next
command tick instead of delaying it). The station's 100 Hz loop calls :meth:`LiveSource.sample`: it returns
the newest retargeted sample (held, not interpolated: a tick never waits for the next sample), or ``None``
when the newest sample is older than
``stale_after_s``. On ``None`` the operator station sends no command (``operator_station.station.run`` counts the
tick in ``ticks_without_sample``), so the robot's command watchdog stops it as for a lost link; commands resume
with the next fresh sample.

Ages are measured on the source's own clock (``now_ns``, monotonic by default), the one that stamps arrivals,
not on the station's operator clock, which may be offset, drifting or stepped.

Bad input is never executed and never stops the station: a rejected sample (malformed datagram, wrong shape,
NaN) is counted by reason (:meth:`LiveSource.stats`) and logged (the first of each reason, then every 1000th).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable, NamedTuple

import numpy as np

from operator_station.inputs.base import InputSource
from operator_station.retargeting import HUMAN_CHANNELS, Retargeting, RetargetingConfig
from shared.errors import ConfigError

__all__ = ["LiveInputConfig", "LiveSource", "SampleUse"]

log = logging.getLogger(__name__)

#: after the first rejection of a reason, log every this many more
LOG_EVERY = 1000


@dataclass(frozen=True)
class LiveInputConfig:
    """Settings shared by every live source.

    Attributes:
        stale_after_s: a sample older than this is not used; the station stops sending commands [s]. Default
            0.25 s: 15 periods of a 60 Hz suit, longer than a dropped datagram or two, shorter than the robot
            watchdog's reaction (200 ms after the last command) plus a round trip, so a lost device stops the
            robot within about half a second.
        retargeting: the map from human to robot space (the person's height is in ``retargeting.human``).
    """

    stale_after_s: float = 0.25
    retargeting: RetargetingConfig = field(default_factory=RetargetingConfig)

    def __post_init__(self) -> None:
        if not 0.005 <= self.stale_after_s <= 10.0:
            raise ConfigError(f"LiveInputConfig.stale_after_s = {self.stale_after_s!r} must be in [0.005, 10] s")


class SampleUse(NamedTuple):
    """Which sample :meth:`LiveSource.sample` returned last.

    Attributes:
        seq: the sample's index among the accepted samples (0 for the first).
        t_arrival_ns: when it arrived, on the source's clock [ns].
        first_use: True if this call was the first to return it (the first command built from it).
        human: the sample before retargeting, shape (len(HUMAN_CHANNELS),) (m, rad), read-only.
    """

    seq: int
    t_arrival_ns: int
    first_use: bool
    human: np.ndarray


class LiveSource(InputSource):
    """Holds the newest human-space sample of a device and hands it to the station retargeted.

    Subclasses implement :meth:`_receive` (run in a daemon thread started by :meth:`start` until ``stop`` is
    set) and release their resources in :meth:`_release`.

    Args:
        config: staleness and retargeting.
        now_ns: the clock stamping arrivals and judging staleness [ns] (default ``time.monotonic_ns``).
        name: the kind of input, for logs (``"mvn"``, ``"bvh"``...).
    """

    def __init__(self, config: LiveInputConfig | None = None, *, now_ns: Callable[[], int] = time.monotonic_ns,
                 name: str = "live") -> None:  # fmt: skip
        self.config = config or LiveInputConfig()
        self.name = name
        self._now_ns = now_ns
        self._retarget = Retargeting(self.config.retargeting)
        self._stale_ns = int(round(self.config.stale_after_s * 1e9))
        self._lock = threading.Lock()
        # (seq, t_arrival_ns, retargeted values, human values)
        self._newest: tuple[int, int, np.ndarray, np.ndarray] | None = None
        self._n_accepted = 0
        self._rejected: Counter[str] = Counter()
        self._last_use: SampleUse | None = None
        self._stale = True
        self._n_stale = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._done = False

    # ---- the device side (receiver thread) ---------------------------------------------------------------
    def offer(self, human: np.ndarray, t_arrival_ns: int | None = None) -> bool:
        """A new human-space sample, shape (len(HUMAN_CHANNELS),) in that order (m, rad), that arrived at
        ``t_arrival_ns`` [ns] on this source's clock (default: now). Returns False (and counts it) if rejected."""
        t = self._now_ns() if t_arrival_ns is None else int(t_arrival_ns)
        h = np.asarray(human, dtype=np.float64)
        if h.shape != (len(HUMAN_CHANNELS),):
            self.reject("shape", f"a sample needs {len(HUMAN_CHANNELS)} human channels, got shape {h.shape}")
            return False
        if not np.all(np.isfinite(h)):
            bad = [HUMAN_CHANNELS[i] for i in np.flatnonzero(~np.isfinite(h))]
            self.reject("nan", f"non-finite values in {', '.join(bad)}")
            return False
        robot = self._retarget.retarget_values(h[None, :])[0]
        h = h.copy()
        for a in (robot, h):
            a.setflags(write=False)
        with self._lock:
            self._newest = (self._n_accepted, t, robot, h)
            self._n_accepted += 1
        return True

    def reject(self, reason: str, detail: str) -> None:
        """Count and log an input that cannot be used (``reason``: a short counter key; ``detail``: what was wrong)."""
        with self._lock:
            self._rejected[reason] += 1
            n = self._rejected[reason]
        if n == 1 or n % LOG_EVERY == 0:
            log.warning("%s input dropped (%s, %d so far): %s", self.name, reason, n, detail)

    # ---- the station side ------------------------------------------------------------------------------
    def sample(self, t_ns: int) -> np.ndarray | None:
        """The newest sample (retargeted on arrival), shape (20,) in CHANNEL_NAMES order (m, rad), read-only; ``None`` before
        the first sample or when the newest is older than ``stale_after_s``. ``t_ns`` (the station's operator
        clock) is not used: a live input is always "now"."""
        with self._lock:
            newest = self._newest
        now = self._now_ns()
        if newest is None or now - newest[1] > self._stale_ns:
            self._mark_stale(newest, now)
            return None
        seq, t_arrival, robot, human = newest
        if self._stale:
            self._stale = False
            log.info("%s input live (sample %d): sending commands", self.name, seq)
        first = self._last_use is None or self._last_use.seq != seq
        self._last_use = SampleUse(seq, t_arrival, first, human)
        return robot

    def _mark_stale(self, newest: tuple[int, int, np.ndarray, np.ndarray] | None, now: int) -> None:
        self._n_stale += 1
        if not self._stale:
            self._stale = True
            age_s = (now - newest[1]) * 1e-9 if newest is not None else float("nan")
            log.warning("%s input stale (newest sample %.2f s old, limit %.2f s): no commands sent; the robot's "
                        "watchdog stops it until input resumes", self.name, age_s, self.config.stale_after_s)  # fmt: skip

    def last_use(self) -> SampleUse | None:
        """Which sample the latest :meth:`sample` call returned (None if it returned nothing yet)."""
        return self._last_use

    def stats(self) -> dict[str, Any]:
        """Counters: samples accepted, rejected by reason, polls answered with None because input was stale."""
        with self._lock:
            return {"kind": self.name, "accepted": self._n_accepted, "rejected": dict(self._rejected),
                    "stale_polls": self._n_stale}  # fmt: skip

    # ---- lifecycle ----------------------------------------------------------------------------------------
    def start(self, t0_ns: int) -> None:
        """Start the receiver thread (once; later calls do nothing)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run_receiver, name=f"{self.name}-input", daemon=True)
            self._thread.start()

    def _run_receiver(self) -> None:
        try:
            self._receive(self._stop)
        except Exception:  # a receiver bug must not take the station down; input goes stale, the robot stops
            log.exception("%s input receiver failed; no more input (the robot's watchdog stops it)", self.name)
        finally:
            self._done = True

    def _receive(self, stop: threading.Event) -> None:
        """Feed :meth:`offer` / :meth:`reject` until ``stop`` is set (subclasses)."""
        stop.wait()

    def _release(self) -> None:
        """Close the device (subclasses)."""

    @property
    def finished(self) -> bool:
        """True once the receiver has ended on its own (a file played to its end); a live device never does."""
        return self._done and not self._stop.is_set()

    def close(self) -> None:
        self._stop.set()
        self._release()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
