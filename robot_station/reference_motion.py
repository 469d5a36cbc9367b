"""A generated moving reference for the bench and tests: minimum-jerk hand reaches at human speed.

Each hand moves between random targets drawn in a reachable box in front of it (robot frame), one reach after
another, each lasting ``reach_s`` (drawn in a range) with the minimum-jerk profile
``p(s) = p0 + (p1 - p0) (10 s^3 - 15 s^4 + 6 s^5)``, ``s = t / T`` (peak speed 1.875 |p1 - p0| / T). The other 14
channels (CoM, waist, arm/neck/torso joints) are what an operator's retargeted motion would carry: every channel,
hands included, is read from a second, hands-only kinematic solve of the same robot following the drawn hand
paths, so the reference is reachable and self-consistent like a recorded one. Randomness comes in as a ``numpy.random.Generator``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_station.controller import ControllerConfig, WholeBodyController
from shared.channels import CHANNEL_INDEX, LEFT_HAND, RIGHT_HAND
from shared.errors import ConfigError
from shared.min_jerk import min_jerk_profile

__all__ = ["ReachConfig", "minimum_jerk", "hand_reaches", "generate_reference"]


@dataclass(frozen=True)
class ReachConfig:
    """Random reaches.

    Attributes:
        reach_s: (min, max) duration of one reach [s].
        distance_m: (min, max) distance of one reach [m].
        x_m, y_abs_m, z_m: target box per hand, robot frame [m] (y mirrored for the right hand).
        pause_s: (min, max) rest between reaches [s].
    """

    reach_s: tuple[float, float] = (1.0, 1.5)
    distance_m: tuple[float, float] = (0.15, 0.30)
    x_m: tuple[float, float] = (0.17, 0.30)
    y_abs_m: tuple[float, float] = (0.08, 0.24)
    z_m: tuple[float, float] = (0.56, 0.74)
    pause_s: tuple[float, float] = (0.0, 0.3)

    def __post_init__(self) -> None:
        for name in ("reach_s", "distance_m", "x_m", "y_abs_m", "z_m", "pause_s"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ConfigError(f"{name} must be (min, max) with min <= max, got {(lo, hi)!r}")
        if self.reach_s[0] <= 0:
            raise ConfigError("reach durations must be > 0 s")


def minimum_jerk(p0: np.ndarray, p1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Minimum-jerk interpolation: rows of ``p0 + (p1 - p0) (10 s^3 - 15 s^4 + 6 s^5)``, s (n,) in [0, 1]."""
    return p0 + (p1 - p0) * min_jerk_profile(s)[:, None]


def _draw_target(rng: np.random.Generator, cfg: ReachConfig, side: str, start: np.ndarray) -> np.ndarray:
    sign = 1.0 if side == "l" else -1.0
    for _ in range(200):
        p = np.array([rng.uniform(*cfg.x_m), sign * rng.uniform(*cfg.y_abs_m), rng.uniform(*cfg.z_m)])
        d = float(np.linalg.norm(p - start))
        if cfg.distance_m[0] <= d <= cfg.distance_m[1]:
            return p
    return p  # the box is too small for the distance range: accept the last draw


def hand_reaches(rng: np.random.Generator, start: np.ndarray, side: str, duration_s: float, dt_s: float,
                 cfg: ReachConfig) -> np.ndarray:  # fmt: skip
    """One hand's positions (n, 3) [m] at t = k dt_s, k = 0 .. n-1, n = round(duration_s / dt_s)."""
    n = int(round(duration_s / dt_s))
    out = np.empty((n, 3))
    k, p = 0, np.asarray(start, dtype=float)
    # the first reach starts from the current hand position
    while k < n:
        pause = int(round(rng.uniform(*cfg.pause_s) / dt_s))
        out[k : k + pause] = p
        k += pause
        if k >= n:
            break
        target = _draw_target(rng, cfg, side, p)
        m = max(2, int(round(rng.uniform(*cfg.reach_s) / dt_s)))
        seg = minimum_jerk(p, target, np.arange(1, m + 1) / m)
        take = min(m, n - k)
        out[k : k + take] = seg[:take]
        k += take
        p = target
    return out


def generate_reference(rng: np.random.Generator, duration_s: float, dt_s: float = 0.01,
                       cfg: ReachConfig | None = None) -> np.ndarray:  # fmt: skip
    """Full 20-channel references (n, 20), CHANNEL_NAMES order, at t = k dt_s (see the module docstring)."""
    cfg = cfg or ReachConfig()
    # a small posture weight towards its own current joints damps the redundancy (0 lets the IK chatter)
    gen = WholeBodyController(ControllerConfig(dt_s=dt_s, joint_weight=0.01, regularization=1e-3))
    ref0 = gen.current_reference()
    li = np.array([CHANNEL_INDEX[n] for n in LEFT_HAND])
    ri = np.array([CHANNEL_INDEX[n] for n in RIGHT_HAND])
    lh = hand_reaches(rng, ref0[li], "l", duration_s, dt_s, cfg)
    rh = hand_reaches(rng, ref0[ri], "r", duration_s, dt_s, cfg)
    out = np.empty((lh.shape[0], ref0.shape[0]))
    ref = ref0.copy()
    for k in range(lh.shape[0]):
        ref[li], ref[ri] = lh[k], rh[k]
        gen.step(ref)
        # the reference is what the kinematic model reached while following the drawn hand path: reachable by
        # construction (within about 0.1 mm of the drawn path where the path itself is reachable)
        full = gen.current_reference()
        out[k] = full
        ref = full.copy()
        ref[[CHANNEL_INDEX["com_x"], CHANNEL_INDEX["com_y"], CHANNEL_INDEX["waist_z"]]] = ref0[
            [CHANNEL_INDEX["com_x"], CHANNEL_INDEX["com_y"], CHANNEL_INDEX["waist_z"]]]
    return out
