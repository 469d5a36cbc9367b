"""Minimum-jerk submovements and their superposition.

A point-to-point human reach follows the minimum-jerk profile (Flash & Hogan, J. Neurosci. 1985):
x(tau) = x0 + (x1 - x0) s(tau), s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = (t - t0) / D in [0, 1], whose speed
is bell-shaped. Sequences, overlaps and corrections are sums of such submovements (Flash & Henis, J. Cogn.
Neurosci. 1991: a correction is a second submovement superimposed on the first, not a restart).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.errors import ConfigError

__all__ = ["min_jerk_profile", "min_jerk_speed", "Submovement", "superpose"]


def min_jerk_profile(tau: float | np.ndarray) -> np.ndarray:
    """s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 with tau clamped to [0, 1]; same shape as ``tau`` [-]."""
    t = np.clip(np.asarray(tau, dtype=np.float64), 0.0, 1.0)
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))


def min_jerk_speed(tau: float | np.ndarray) -> np.ndarray:
    """ds/dtau = 30 tau^2 (1 - tau)^2 (zero outside [0, 1]); peak 1.875 at tau = 0.5 [-]."""
    t = np.asarray(tau, dtype=np.float64)
    v = 30.0 * t * t * (1.0 - t) ** 2
    return np.where((t >= 0.0) & (t <= 1.0), v, 0.0)


@dataclass(frozen=True)
class Submovement:
    """One minimum-jerk displacement of a d-dimensional quantity.

    Attributes:
        t0_s: start time [s].
        duration_s: D > 0 [s].
        delta: displacement, shape (d,) [unit of the quantity].
        bump: mid-course lateral deviation, shape (d,): adds ``bump * 4 s (1 - s)`` (zero at both ends, full
            at s = 0.5), which curves the path without changing its end points. Zero for a straight path.
    """

    t0_s: float
    duration_s: float
    delta: np.ndarray
    bump: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not (self.duration_s > 0.0 and np.isfinite(self.duration_s)):
            raise ConfigError(f"Submovement.duration_s = {self.duration_s!r} must be > 0 s")


def superpose(t_s: np.ndarray, start: np.ndarray, moves: list[Submovement]) -> np.ndarray:
    """Value of ``start + sum of submovements`` at times ``t_s``.

    Args:
        t_s: sample times, shape (n,) [s].
        start: initial value, shape (d,).
        moves: submovements (they may overlap in time).

    Returns:
        shape (n, d).
    """
    t = np.asarray(t_s, dtype=np.float64)
    x0 = np.asarray(start, dtype=np.float64).reshape(-1)
    out = np.tile(x0, (t.shape[0], 1))
    for m in moves:
        s = min_jerk_profile((t - m.t0_s) / m.duration_s)[:, None]
        out += s * np.asarray(m.delta, dtype=np.float64)[None, :]
        if m.bump is not None:
            out += 4.0 * s * (1.0 - s) * np.asarray(m.bump, dtype=np.float64)[None, :]
    return out
