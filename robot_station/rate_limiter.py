"""Velocity and acceleration limits on the executed reference, per channel: no jump, ever.

Switching between delayed and compensated commands (blending, fallback, a new recognition) can ask the
reference to move by tens of centimetres at once. The limiter turns any requested reference r_k into an
executed one p_k with, on every channel c and every tick of length dt:

    |v_k| <= v_max_c,   |v_k - v_{k-1}| <= a_max_c dt,   p_k = p_{k-1} + v_k dt

Per tick (a second-order tracker with a braking curve, exact on a feasible reference):

    v_ff = clip((r_k - r_{k-1}) / dt, +-v_max)                         (the reference's own velocity)
    e = r_k - (p_{k-1} + v_ff dt)                                      (the error left after following it)
    v_fb = sign(e) min(n a_max dt, |e| / dt),  a_max dt^2 n (n + 1) / 2 = |e|   (catch up; the discrete
                                                         braking curve: it can still stop on the target)
    v_k = clip(clip(v_ff + v_fb, v_{k-1} +- a_max dt), +-v_max)

A reference that itself respects the limits and starts where the executed one is, is reproduced exactly
(e = 0, v_k = v_ff). The limiter also records the largest executed hand speed and acceleration, as vectors per
hand (norm over x, y, z) [m/s, m/s^2].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from shared.channels import CHANNEL_NAMES, COMMAND_CHANNELS, LEFT_HAND, RIGHT_HAND
from shared.errors import ConfigError

__all__ = ["RateLimits", "RateLimiter", "default_rate_limits"]


@dataclass(frozen=True)
class RateLimits:
    """Per-channel limits, in the order of ``channels``.

    Attributes:
        channels: channel names.
        v_max: velocity limits, shape (C,) [unit/s], > 0.
        a_max: acceleration limits, shape (C,) [unit/s^2], > 0.
    """

    channels: tuple[str, ...]
    v_max: np.ndarray
    a_max: np.ndarray

    def __post_init__(self) -> None:
        v = np.asarray(self.v_max, dtype=np.float64).copy()
        a = np.asarray(self.a_max, dtype=np.float64).copy()
        n = len(self.channels)
        if v.shape != (n,) or a.shape != (n,):
            raise ConfigError(f"v_max {v.shape} and a_max {a.shape} must have shape ({n},), one per channel")
        if not (np.all(v > 0) and np.all(a > 0) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
            raise ConfigError("every velocity and acceleration limit must be finite and > 0")
        v.setflags(write=False)
        a.setflags(write=False)
        object.__setattr__(self, "v_max", v)
        object.__setattr__(self, "a_max", a)
        object.__setattr__(self, "channels", tuple(self.channels))


def default_rate_limits(
    *,
    hand_v_m_s: float = 1.2,
    hand_a_m_s2: float = 6.0,
    com_v_m_s: float = 0.4,
    com_a_m_s2: float = 3.0,
    joint_v_rad_s: float = 3.0,
    joint_a_rad_s2: float = 20.0,
) -> RateLimits:
    """Limits for the command channels by kind (hands, CoM and waist, joints).

    The defaults sit above what an operator's reach asks (peak hand speed about 0.5 m/s for 30 cm in 1 s,
    minimum-jerk) so that a feasible reference passes unchanged, with room for the catch-up of the transition,
    and below what the iCub position controllers and the simulator track well (STACK.md: references up to about
    5 rad/s).
    """
    v, a = [], []
    for c in COMMAND_CHANNELS:
        if c.kind == "hand":
            v.append(hand_v_m_s)
            a.append(hand_a_m_s2)
        elif c.kind in ("com", "waist"):
            v.append(com_v_m_s)
            a.append(com_a_m_s2)
        else:
            v.append(joint_v_rad_s)
            a.append(joint_a_rad_s2)
    return RateLimits(CHANNEL_NAMES, np.array(v), np.array(a))


class RateLimiter:
    """Applies :class:`RateLimits` tick by tick (law in the module docstring).

    Args:
        limits: per-channel limits.
        dt_s: tick length [s] (100 Hz: 0.01).
        hands: (x, y, z) channel triples whose vector speed and acceleration are recorded.
    """

    def __init__(
        self,
        limits: RateLimits,
        dt_s: float = 0.01,
        *,
        hands: Sequence[tuple[str, str, str]] = (LEFT_HAND, RIGHT_HAND),
    ) -> None:
        if not dt_s > 0:
            raise ConfigError(f"dt_s must be > 0, got {dt_s!r}")
        self.limits = limits
        self.dt_s = float(dt_s)
        ch = list(limits.channels)
        self._hand_idx = [np.array([ch.index(n) for n in h]) for h in hands if all(n in ch for n in h)]
        self.reset()

    def reset(self, position: np.ndarray | None = None) -> None:
        """Start over (at rest at ``position``, or at the first reference given)."""
        self._p: np.ndarray | None = None if position is None else np.asarray(position, dtype=np.float64).copy()
        self._v = np.zeros(len(self.limits.channels))
        self._r_prev: np.ndarray | None = None if self._p is None else self._p.copy()
        self.max_hand_speed_m_s = 0.0
        self.max_hand_accel_m_s2 = 0.0
        self.n_limited = 0  # ticks where the output differed from the requested reference

    @property
    def position(self) -> np.ndarray | None:
        """The last executed reference, shape (C,) (a copy), None before the first tick."""
        return None if self._p is None else self._p.copy()

    @property
    def velocity(self) -> np.ndarray:
        """The last executed velocity, shape (C,) [unit/s] (a copy)."""
        return self._v.copy()

    def step(self, reference: np.ndarray) -> np.ndarray:
        """One tick: the executed reference, shape (C,), given the requested one, shape (C,)."""
        r = np.asarray(reference, dtype=np.float64)
        if self._p is None or self._r_prev is None:
            self._p = r.copy()
            self._r_prev = r.copy()
            return self._p.copy()
        dt = self.dt_s
        vmax, amax = self.limits.v_max, self.limits.a_max
        v_ff = np.clip((r - self._r_prev) / dt, -vmax, vmax)
        e = r - (self._p + v_ff * dt)  # what is left once the reference's own motion is followed
        ae = np.abs(e)
        # discrete braking curve: moving v_fb = n a dt this tick, then n - 1, ..., 1 steps of a dt covers
        # a dt^2 n (n + 1) / 2, which must not exceed |e|
        n_brake = 0.5 * (np.sqrt(1.0 + 8.0 * ae / (amax * dt * dt)) - 1.0)
        v_fb = np.sign(e) * np.minimum(n_brake * amax * dt, ae / dt)
        v_new = np.clip(v_ff + v_fb, self._v - amax * dt, self._v + amax * dt)
        v_new = np.clip(v_new, -vmax, vmax)
        acc = (v_new - self._v) / dt
        p_new = self._p + v_new * dt
        if float(np.max(np.abs(p_new - r))) > 1e-12:
            self.n_limited += 1
        for idx in self._hand_idx:
            self.max_hand_speed_m_s = max(self.max_hand_speed_m_s, float(np.linalg.norm(v_new[idx])))
            self.max_hand_accel_m_s2 = max(self.max_hand_accel_m_s2, float(np.linalg.norm(acc[idx])))
        self._p = p_new
        self._v = v_new
        self._r_prev = r.copy()
        return p_new.copy()
