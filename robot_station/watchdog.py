"""Command watchdog and the controlled stop (pure: times come in as arguments).

**When have commands stopped?** Judged on the robot's own clock from the arrival stream alone, so neither the
delay's constant part nor any clock offset between the stations (nor a step in the operator's clock) matters.
The watchdog keeps ``t_last``, the robot-clock arrival time of the newest arrival of a valid command it has not
seen before (commands are told apart by their operator timestamp; repeats of one already seen are ignored, so a
replayed or duplicated command does not keep the robot going). Commands are sent every ``period`` (measured as
the median spacing of recent operator timestamps), so their mean inter-arrival time is ``period`` whatever the
jitter; the watchdog fires when::

    now - t_last > period + timeout_ms

Why the arrival gap and not the expected arrival of the *next* command: with the paper's forward jitter
(Normal(750 ms, 100 ms) at 100 Hz) the newest command held is usually one that had a short delay, so "newest +
period + minimum delay" is too early and a 200 ms timeout tripped about 100 times a minute. Arrivals of jittered
periodic commands with a jitter far above the period are close to a Poisson stream of rate 1 / period, so the
chance that a gap exceeds ``period + timeout`` is about ``exp(-(timeout + period) / period)``: for 10 ms and
200 ms, ~1e-9 per arrival, i.e. of the order of one spurious trip in a thousand hours (the longest gap in one
hour of seeded paper-profile delays is under 180 ms). In an outage the watchdog fires exactly
``period + timeout_ms`` after the last arrival (plus up to one control tick, when :meth:`check` is called).
Loss thins the stream: with a fraction ``p`` lost the mean gap is ``period / (1 - p)``, still far below the
timeout for the loss rates of :mod:`shared.delay_profiles`' lossy profiles; a burst longer than the timeout is a
stop, as it should be.

**Controlled stop (stop category 2, IEC 60204-1):** the robot decelerates with bounded deceleration and then
holds its posture with the actuators powered. :class:`StopRamp` does this on the reference: from the last executed
reference ``r`` and its velocity ``v``, each tick ``v`` shrinks by at most ``max_decel * dt`` per channel group
(hands, CoM, waist: m/s^2; joints: rad/s^2; the direction of a group's velocity is kept) and ``r += v dt``, until
``v = 0``, then ``r`` is held.

**Smooth resume:** when fresh commands arrive after a stop, :class:`ResumeBlend` moves from the held reference to
the live command with a minimum-jerk weight over ``resume_s`` (10 x^3 - 15 x^4 + 6 x^5), so there is no jump.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from shared.channels import COMMAND_CHANNELS, N_CHANNELS
from shared.errors import ConfigError
from shared.min_jerk import min_jerk_profile

__all__ = ["WatchdogConfig", "CommandWatchdog", "StopRamp", "ResumeBlend", "channel_groups"]


@dataclass(frozen=True)
class WatchdogConfig:
    """Watchdog and stop settings.

    Attributes:
        timeout_ms: how long the gap since the last new command may exceed the command period before stopping [ms].
        default_period_ms: command period assumed until it can be measured [ms].
        window: operator timestamps kept for the period estimate and to recognise repeats (bounded memory).
        max_linear_decel_m_s2: deceleration bound of position channels (hands, CoM, waist) [m/s^2].
        max_angular_decel_rad_s2: deceleration bound of joint channels [rad/s^2].
        max_linear_speed_m_s: velocity clip of position channels when the stop starts [m/s].
        max_angular_speed_rad_s: velocity clip of joint channels when the stop starts [rad/s].
        resume_s: duration of the blend back to live commands after a stop [s].
    """

    timeout_ms: float = 200.0
    default_period_ms: float = 10.0
    window: int = 500
    max_linear_decel_m_s2: float = 2.0
    max_angular_decel_rad_s2: float = 8.0
    max_linear_speed_m_s: float = 1.5
    max_angular_speed_rad_s: float = 4.0
    resume_s: float = 0.5

    def __post_init__(self) -> None:
        if not 10.0 <= self.timeout_ms <= 10_000.0:
            raise ConfigError(f"timeout_ms must be in [10, 10000] ms, got {self.timeout_ms!r}")
        if not 1.0 <= self.default_period_ms <= 1000.0:
            raise ConfigError(f"default_period_ms must be in [1, 1000] ms, got {self.default_period_ms!r}")
        if self.window < 2:
            raise ConfigError(f"window must be >= 2 arrivals, got {self.window!r}")
        for name in ("max_linear_decel_m_s2", "max_angular_decel_rad_s2", "max_linear_speed_m_s",
                     "max_angular_speed_rad_s"):  # fmt: skip
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.resume_s <= 10.0:
            raise ConfigError(f"resume_s must be in [0, 10] s, got {self.resume_s!r}")


class CommandWatchdog:
    """Decides whether commands have stopped arriving (see the module docstring). Memory: O(``window``)."""

    def __init__(self, config: WatchdogConfig | None = None) -> None:
        self.config = config or WatchdogConfig()
        self._seen: deque[int] = deque(maxlen=self.config.window)  # recent operator stamps (period, repeats)
        self._period_ns: int | None = None  # cached estimate, recomputed after new arrivals
        self._period_every = max(1, self.config.window // 20)
        self._n_since_period = 0
        self._seen_set: set[int] = set()
        self._newest_t_operator_ns: int | None = None
        self._t_last_arrival_ns: int | None = None
        self.trips = 0
        self._tripped = False

    def on_arrival(self, t_operator_ns: int, t_arrival_ns: int) -> None:
        """Record one valid command arrival (operator sample time, robot-clock arrival time) [ns]."""
        t_op, t_arr = int(t_operator_ns), int(t_arrival_ns)
        if t_op in self._seen_set:
            return  # a repeat of a command already seen: not a sign of life
        if len(self._seen) == self._seen.maxlen:
            self._seen_set.discard(self._seen[0])
        self._seen.append(t_op)
        self._seen_set.add(t_op)
        if self._t_last_arrival_ns is None or t_arr > self._t_last_arrival_ns:
            self._t_last_arrival_ns = t_arr
        if self._newest_t_operator_ns is None or t_op > self._newest_t_operator_ns:
            self._newest_t_operator_ns = t_op
        self._n_since_period += 1
        if self._n_since_period >= self._period_every or len(self._seen) < self._period_every:
            # the period moves slowly: re-estimated every window / 20 arrivals (a sort of the window each
            # 100 Hz tick cost about 3 % of the robot's control loop)
            self._period_ns = None

    @property
    def last_arrival_ns(self) -> int | None:
        """Robot-clock arrival of the newest arrival of a new command, or None before any [ns]."""
        return self._t_last_arrival_ns

    def period_ns(self) -> int:
        """Command period: median spacing of the recent operator timestamps once sorted (arrivals reorder), or
        the configured default [ns]."""
        if self._period_ns is None:
            self._n_since_period = 0
            self._period_ns = int(self.config.default_period_ms * 1e6)
            if len(self._seen) >= 3:
                diffs = np.diff(np.sort(np.asarray(self._seen, dtype=np.int64)))
                diffs = diffs[diffs > 0]
                if diffs.size:
                    self._period_ns = int(np.median(diffs))
        return self._period_ns

    def expected_next_arrival_ns(self) -> int | None:
        """Robot-clock time by which another new command is expected on average (last arrival + period), or
        None before any command [ns]."""
        if self._t_last_arrival_ns is None:
            return None
        return self._t_last_arrival_ns + self.period_ns()

    def overdue_ms(self, now_ns: int) -> float:
        """How far past the expected next arrival ``now_ns`` is [ms] (<= 0: not overdue; 0 before any command)."""
        e = self.expected_next_arrival_ns()
        return 0.0 if e is None else (int(now_ns) - e) * 1e-6

    def check(self, now_ns: int) -> bool:
        """True when commands are overdue by more than the timeout (counts each new trip once)."""
        fired = self.overdue_ms(now_ns) > self.config.timeout_ms
        if fired and not self._tripped:
            self.trips += 1
        self._tripped = fired
        return fired


def channel_groups() -> list[np.ndarray]:
    """Index groups whose velocity is decelerated together: each hand, CoM xy, waist, each joint channel."""
    groups: dict[str, list[int]] = {}
    for i, c in enumerate(COMMAND_CHANNELS):
        key = c.name[:6] if c.kind == "hand" else ("com" if c.kind == "com" else c.name)
        groups.setdefault(key, []).append(i)
    return [np.array(v) for v in groups.values()]


class StopRamp:
    """Category-2 stop on the reference: decelerate to zero velocity with bounded deceleration, then hold.

    Args:
        reference: the last executed reference (N_CHANNELS,).
        velocity: its velocity (N_CHANNELS,) [unit/s], e.g. the last difference over dt.
        config: deceleration bounds.
    """

    def __init__(self, reference: np.ndarray, velocity: np.ndarray, config: WatchdogConfig) -> None:
        self.reference = np.array(reference, dtype=float, copy=True)
        v = np.array(velocity, dtype=float, copy=True)
        v[~np.isfinite(v)] = 0.0
        self._groups = channel_groups()
        linear = np.array([c.unit == "m" for c in COMMAND_CHANNELS])
        self._decel = np.where(linear, config.max_linear_decel_m_s2, config.max_angular_decel_rad_s2)
        vmax = np.where(linear, config.max_linear_speed_m_s, config.max_angular_speed_rad_s)
        for g in self._groups:
            s = float(np.linalg.norm(v[g]))
            if s > vmax[g[0]]:
                v[g] *= vmax[g[0]] / s
        self.velocity = v
        if self.reference.shape != (N_CHANNELS,) or v.shape != (N_CHANNELS,):
            raise ConfigError(f"StopRamp needs ({N_CHANNELS},) reference and velocity, got {self.reference.shape}, {v.shape}")

    @property
    def stopped(self) -> bool:
        """True once every channel's velocity is zero."""
        return not np.any(self.velocity)

    def step(self, dt_s: float) -> np.ndarray:
        """Advance ``dt_s`` [s]; returns the reference to execute (a copy)."""
        v = self.velocity
        for g in self._groups:
            s = float(np.linalg.norm(v[g]))
            if s < 1e-12:  # (also clears denormal leftovers whose norm underflows)
                v[g] = 0.0
                continue
            dv = self._decel[g[0]] * dt_s
            s_new = max(0.0, s - dv)
            # trapezoid: the position advances with the mean of the old and new speed (exact for constant decel)
            v_new = v[g] * (s_new / s)
            self.reference[g] += 0.5 * (v[g] + v_new) * dt_s
            v[g] = v_new
        return self.reference.copy()


class ResumeBlend:
    """From a held reference to live commands with a minimum-jerk weight over ``duration_s``.

    Args:
        held: the reference held when fresh commands came back (N_CHANNELS,).
        t_start_ns: robot time the blend starts [ns].
        duration_s: blend duration [s] (0: jump at once).
    """

    def __init__(self, held: np.ndarray, t_start_ns: int, duration_s: float) -> None:
        self.held = np.array(held, dtype=float, copy=True)
        self.t_start_ns = int(t_start_ns)
        self.duration_s = float(duration_s)

    def weight(self, now_ns: int) -> float:
        """Blend weight in [0, 1] of the live command at ``now_ns``."""
        if self.duration_s <= 0:
            return 1.0
        return float(min_jerk_profile((now_ns - self.t_start_ns) * 1e-9 / self.duration_s))

    def done(self, now_ns: int) -> bool:
        return self.weight(now_ns) >= 1.0

    def apply(self, live: np.ndarray, now_ns: int) -> np.ndarray:
        """(1 - w) held + w live."""
        w = self.weight(now_ns)
        return (1.0 - w) * self.held + w * np.asarray(live, dtype=float)
