"""Time modulation: a task's ProMP replayed faster or slower (METHOD.md, "Time modulation").

A task's mean demo lasts D_k seconds; the variant with speed alpha lasts D_k / alpha (the paper's
floor(s / alpha) steps at 100 Hz). A sample taken t_rel seconds after the motion's onset lies at phase

    z = t_rel * alpha / D_k,   clipped to [0, 1]   (the motion holds its final value once it is over).
"""

from __future__ import annotations

import numpy as np

__all__ = ["phase", "alpha_grid", "fine_alpha_grid"]


def phase(t_rel_s: np.ndarray | float, duration_s: float, alpha: float | np.ndarray) -> np.ndarray:
    """Phase z in [0, 1] of times ``t_rel_s`` [s after onset] for a task of mean duration ``duration_s`` [s]
    at speed ``alpha`` (scalar, or shape (A, 1) to broadcast over a grid)."""
    return np.clip(np.asarray(t_rel_s, dtype=np.float64) * alpha / duration_s, 0.0, 1.0)


def alpha_grid(alpha_min: float, alpha_max: float, n: int) -> np.ndarray:
    """Log-spaced speeds, shape (n,): equal steps in log-speed treat 'twice as fast' and 'twice as slow' alike."""
    return np.geomspace(alpha_min, alpha_max, n)


def fine_alpha_grid(alpha_best: float, coarse: np.ndarray, n: int) -> np.ndarray:
    """A finer log grid of n values spanning one coarse step on each side of ``alpha_best``, clipped to the
    coarse range."""
    step = float(coarse[1] / coarse[0])
    lo = max(alpha_best / step, float(coarse[0]))
    hi = min(alpha_best * step, float(coarse[-1]))
    return np.geomspace(lo, hi, n)
