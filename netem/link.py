"""The emulator's link: two Zenoh sessions and a release thread between them.

One session faces the operator, the other the robot; they never connect to each other (scouting off,
explicit endpoints), so the only path between the stations is through this process. Each session subscribes
to the teleoperation key space (:attr:`shared.keys.Keys.teleop_space`) with ``allowed_origin=REMOTE`` (what
this process re-publishes itself is never picked up again) and hands every sample to the direction's
:class:`netem.delay_line.DelayLine`; the samples it schedules go into one heap, and a release thread waiting
on a condition variable re-publishes each on the other session when it is due, with the same key, priority,
congestion control and express flag. Keys and payloads are untouched: it is a link, not a rename.

Presence tokens (:mod:`shared.presence`) are outside the forwarded space: a :class:`netem.liveliness_relay.LivelinessRelay`
per station mirrors its liveliness token on the other side's session (undelayed; withdrawn when the station's
token goes, and with the emulator's sessions when the emulator stops).

The emulator publishes its statistics on :attr:`Keys.netem_stats` and takes profile switches on
:attr:`Keys.netem_control` (both outside the forwarded space), on both sessions. A switch payload is JSON:
``{"profile": "<name or file>"}`` or a whole profile object (see :mod:`shared.delay_profiles`), optionally
with ``"seed"``.

With ``annotate=True`` each forwarded sample carries a Zenoh attachment (msgpack ``{"intended_delay_ns",
"duplicate"}``) so a benchmark receiver can measure the release error end to end; stations ignore it.
"""

from __future__ import annotations

import heapq
import itertools
import json
import logging
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

import msgpack
import numpy as np
import zenoh

from netem.delay_line import DelayLine
from netem.liveliness_relay import LivelinessRelay
from shared.delay_profiles import LinkProfile, load_profile, profile_from_dict
from shared.errors import ConfigError
from shared.keys import Keys
from shared.link_stats import WindowStats

__all__ = ["NetemLink", "DIRECTIONS"]

log = logging.getLogger(__name__)

#: direction name -> (side the samples come from, side they go to)
DIRECTIONS = {"forward": ("operator", "robot"), "backward": ("robot", "operator")}


@dataclass(order=True)
class _Due:
    t_release_ns: int
    order: int
    direction: str = ""
    key: str = ""
    payload: bytes = b""
    qos: tuple[Any, Any, bool] = (None, None, False)
    intended_delay_ns: int = 0
    duplicate: bool = False


class _DirectionStats:
    def __init__(self) -> None:
        self.release_error_ms = WindowStats(8192)
        self.intended_delay_ms = WindowStats(8192)
        self.forwarded = 0
        self.put_errors = 0
        self.by_kind: dict[str, int] = {}


class NetemLink:
    """Forward the teleoperation key space between two sessions with per-direction delays.

    Args:
        operator_session: the session the operator station connects to (or that connects to it).
        robot_session: the session facing the robot station.
        keys: the robot's keys (what is forwarded, where stats and control live).
        profile: the initial link profile.
        seed: seed of the random generator (default: the profile's).
        annotate: attach the intended delay to every forwarded sample (for benchmarks).
        keep_congestion_control: re-publish with the sender's congestion control. By default the emulator
            re-publishes with BLOCK: the sender's DROP already applied on its own hop, and on the emulator's
            hop a DROP sample is dropped whenever Zenoh's transmit thread is starved of CPU for about a
            millisecond (measured: 8 of 3000 commands lost on a loaded 2-core machine), a loss no profile asked
            for. Losses are the profile's business.
        stats_period_s: how often statistics are published [s] (0: never).
        now_ns: the time source of the schedule [ns] (monotonic).
        spin_s: the release thread sleeps until this long before a release is due, then yields the processor
            (``time.sleep(0)``) until the due time instead of relying on a timed wake-up [s]: a timed wake-up of a
            normal-priority thread on a busy machine is late by the scheduler's latency, a yielding thread is
            already runnable. 0: timed wake-ups only.
    """

    def __init__(
        self,
        operator_session: zenoh.Session,
        robot_session: zenoh.Session,
        keys: Keys,
        profile: LinkProfile,
        *,
        seed: int | None = None,
        annotate: bool = False,
        keep_congestion_control: bool = False,
        stats_period_s: float = 1.0,
        now_ns: Callable[[], int] = time.monotonic_ns,
        spin_s: float = 0.0,
    ) -> None:
        if stats_period_s < 0:
            raise ConfigError(f"stats_period_s = {stats_period_s!r} must be >= 0 s")
        if not 0.0 <= spin_s <= 0.01:
            raise ConfigError(f"spin_s = {spin_s!r} must be in [0, 0.01] s")
        self._spin_ns = int(spin_s * 1e9)
        self.keys = keys
        self.annotate = annotate
        self.keep_congestion_control = keep_congestion_control
        self._now_ns = now_ns
        self._sessions = {"operator": operator_session, "robot": robot_session}
        self._profile = profile
        self._seed = profile.seed if seed is None else int(seed)
        self._rng = np.random.default_rng(self._seed)
        t0 = now_ns()
        self._t_start_ns = t0
        self._lines = {
            "forward": DelayLine(profile.forward, self._rng, t0),
            "backward": DelayLine(profile.backward, self._rng, t0),
        }
        self._stats = {d: _DirectionStats() for d in DIRECTIONS}
        self._heap: list[_Due] = []
        self._order = itertools.count()
        self._cv = threading.Condition()
        self._closed = False
        self._switches = 0
        self._control_errors = 0
        self._publishers: dict[tuple[str, str, int, int, bool], zenoh.Publisher] = {}

        self._subs = [
            operator_session.declare_subscriber(
                keys.teleop_space, self._callback("forward"), allowed_origin=zenoh.Locality.REMOTE
            ),
            robot_session.declare_subscriber(
                keys.teleop_space, self._callback("backward"), allowed_origin=zenoh.Locality.REMOTE
            ),
            operator_session.declare_subscriber(keys.netem_control, self._on_control, allowed_origin=zenoh.Locality.REMOTE),
            robot_session.declare_subscriber(keys.netem_control, self._on_control, allowed_origin=zenoh.Locality.REMOTE),
        ]
        self._stats_pubs = [s.declare_publisher(keys.netem_stats) for s in (operator_session, robot_session)]
        self._presence = [
            LivelinessRelay(robot_session, operator_session, keys.liveliness_robot),
            LivelinessRelay(operator_session, robot_session, keys.liveliness_operator),
        ]
        self._threads = [threading.Thread(target=self._release_loop, name="netem-release", daemon=True)]
        self._stats_period_s = float(stats_period_s)
        self._stop = threading.Event()
        if stats_period_s > 0:
            self._threads.append(threading.Thread(target=self._stats_loop, name="netem-stats", daemon=True))
        for t in self._threads:
            t.start()

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> "NetemLink":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop forwarding (what is still scheduled is dropped) and undeclare everything."""
        with self._cv:
            if self._closed:
                return
            self._closed = True
            self._cv.notify_all()
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        for r in self._presence:
            r.close()
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:
                pass
        for p in [*self._stats_pubs, *self._publishers.values()]:
            try:
                p.undeclare()
            except Exception:
                pass

    # ------------------------------------------------------------------ intake
    def _callback(self, direction: str) -> Callable[[zenoh.Sample], None]:
        def on_sample(sample: zenoh.Sample) -> None:
            now = self._now_ns()
            try:
                payload = sample.payload.to_bytes()
                key = str(sample.key_expr)
                cc = sample.congestion_control if self.keep_congestion_control else zenoh.CongestionControl.BLOCK
                qos = (sample.priority, cc, bool(sample.express))
            except Exception as e:  # never let a callback raise into Zenoh
                log.warning("netem: unreadable sample dropped: %r", e)
                return
            with self._cv:
                releases = self._lines[direction].submit(now, len(payload))
                for r in releases:
                    heapq.heappush(
                        self._heap,
                        _Due(r.t_release_ns, next(self._order), direction, key, payload, qos, r.intended_delay_ns, r.duplicate),
                    )
                if releases and self._heap[0].t_release_ns <= releases[0].t_release_ns:
                    self._cv.notify()
                kind = key.rsplit("/teleop/", 1)[-1].split("/")[0]
                st = self._stats[direction].by_kind
                st[kind] = st.get(kind, 0) + 1

        return on_sample

    # ------------------------------------------------------------------ release
    def _publisher(self, side: str, key: str, qos: tuple[Any, Any, bool]) -> zenoh.Publisher:
        k = (side, key, int(qos[0]), int(qos[1]), qos[2])  # the QoS enums are not hashable
        pub = self._publishers.get(k)
        if pub is None:
            priority, cc, express = qos
            pub = self._sessions[side].declare_publisher(key, priority=priority, congestion_control=cc, express=express)
            self._publishers[k] = pub
        return pub

    def _release_loop(self) -> None:
        spin_ns = self._spin_ns
        while True:
            with self._cv:
                while not self._closed:
                    if self._heap:
                        wait_ns = self._heap[0].t_release_ns - self._now_ns()
                        if wait_ns <= spin_ns:
                            break
                        self._cv.wait((wait_ns - spin_ns) * 1e-9)
                    else:
                        self._cv.wait(0.5)
                if self._closed:
                    return
                t_due_ns = self._heap[0].t_release_ns
            while self._now_ns() < t_due_ns:  # (only with spin_ns > 0) yield until due, runnable all along
                time.sleep(0)
            with self._cv:
                if not self._heap or self._heap[0].t_release_ns > self._now_ns():
                    continue  # the head changed while yielding (an earlier message arrived): schedule again
                due = heapq.heappop(self._heap)
            self._release(due)

    def _release(self, due: _Due) -> None:
        _, dest = DIRECTIONS[due.direction]
        st = self._stats[due.direction]
        try:
            pub = self._publisher(dest, due.key, due.qos)
            attachment = (
                msgpack.packb({"intended_delay_ns": due.intended_delay_ns, "duplicate": due.duplicate})
                if self.annotate
                else None
            )
            lateness_ns = self._now_ns() - due.t_release_ns
            pub.put(due.payload, attachment=attachment)
            st.forwarded += 1
            st.release_error_ms.add(lateness_ns * 1e-6)
            st.intended_delay_ms.add(due.intended_delay_ns * 1e-6)
        except Exception as e:
            st.put_errors += 1
            log.warning("netem: forwarding %s failed: %r", due.key, e)

    # ------------------------------------------------------------------ control
    @property
    def profile(self) -> LinkProfile:
        return self._profile

    def set_profile(self, profile: LinkProfile, *, seed: int | None = None) -> None:
        """Switch both directions to ``profile`` now (scheduled messages keep their release times)."""
        with self._cv:
            if seed is not None:
                self._rng = np.random.default_rng(int(seed))
                for line in self._lines.values():
                    line.rng = self._rng
            now = self._now_ns()
            self._lines["forward"].set_profile(profile.forward, now)
            self._lines["backward"].set_profile(profile.backward, now)
            self._profile = profile
            self._switches += 1
        log.info("netem: profile switched to %r", profile.name)
        self.publish_stats()

    def _on_control(self, sample: zenoh.Sample) -> None:
        try:
            body = json.loads(sample.payload.to_bytes())
            if not isinstance(body, dict):
                raise ConfigError("a profile switch must be a JSON object")
            seed = body.pop("seed", None)
            if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
                raise ConfigError(f"seed {seed!r} must be a non-negative integer")
            if set(body) == {"profile"}:
                profile = load_profile(str(body["profile"]))
            else:
                profile = profile_from_dict(body)
            self.set_profile(profile, seed=seed)
        except (ConfigError, ValueError, UnicodeDecodeError) as e:
            self._control_errors += 1
            log.warning("netem: profile switch refused: %s", e)

    # ------------------------------------------------------------------ stats
    def stats(self) -> dict[str, Any]:
        """Counters and release-error / delay statistics per direction (JSON-serialisable)."""
        with self._cv:
            out: dict[str, Any] = {
                "profile": self._profile.name,
                "seed": self._seed,
                "uptime_s": (self._now_ns() - self._t_start_ns) * 1e-9,
                "scheduled": len(self._heap),
                "profile_switches": self._switches,
                "control_errors": self._control_errors,
            }
            lines = {d: line.stats() for d, line in self._lines.items()}
        out["presence"] = [r.stats() for r in self._presence]
        for d, st in self._stats.items():
            out[d] = {
                **lines[d],
                "forwarded": st.forwarded,
                "put_errors": st.put_errors,
                "by_kind": dict(st.by_kind),
                "release_error_ms": st.release_error_ms.summary(),
                "intended_delay_ms": st.intended_delay_ms.summary(),
            }
        return out

    def publish_stats(self) -> None:
        payload = json.dumps(_finite(self.stats())).encode()
        for p in self._stats_pubs:
            try:
                p.put(payload)
            except Exception as e:
                log.debug("netem: stats put failed: %r", e)

    def _stats_loop(self) -> None:
        while not self._stop.wait(self._stats_period_s):
            self.publish_stats()


def _finite(v: Any) -> Any:
    """Replace NaN/inf by None so the statistics are strict JSON."""
    if isinstance(v, float):
        return v if v == v and abs(v) != float("inf") else None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    return v
