"""Temporal alignment of a task's training demos before the ProMP fit (dynamic time warping).

The plain fit resamples every demo linearly onto the task's mean length (METHOD.md, "Length normalisation"), so
a demo whose second sub-movement starts later than average is compared, phase by phase, with demos that are
already further on: the weight distribution then carries timing variance as if it were shape variance. Here
each demo is warped onto the task's mean before the ridge fit (the standard ProMP practice):

1. the demos are resampled every ``step_s`` seconds and standardised per channel (the task's spread);
2. each is aligned on the current template (the mean of the linearly normalised demos at first) by dynamic
   time warping, :func:`dtw_path`, in which every demo sample advances the template by 0, 1 or 2 steps
   (local slope in [0, 2]; a step of 0 costs ``stay_penalty``), both ends fixed;
3. the path, smoothed by a moving average of ``smooth_samples`` (monotone, so still a warp), gives every demo
   time t its canonical phase z_i(t); the inverse tau_i(z) is the time at which demo i reaches phase z;
4. the canonical phase is made time-like again: z' = mean_i tau_i(z) / T_i (the demos' mean relative time),
   so that a phase still reads as a fraction of the motion's duration and the time modulation of
   :mod:`.time_modulation` (z = t alpha / D_k) keeps its meaning;
5. the template becomes the mean of the aligned demos; steps 2 to 5 are repeated ``iterations`` times.

The ProMP is then fitted on y_i(tau_i(z)) at evenly spaced z (:func:`.promp.fit_task_promp`). Nothing else
changes: recognition, conditioning and prediction read the aligned prior with the same linear phase.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["dtw_path", "aligned_phases"]


def dtw_path(x: np.ndarray, template: np.ndarray, *, stay_penalty: float = 0.0) -> np.ndarray:
    """Dynamic time warping of a sequence onto a template, both ends fixed.

    Cost of a path j(0) = 0, ..., j(N-1) = G-1 with j(i) - j(i-1) in {0, 1, 2}:

        sum_i || x_i - template_{j(i)} ||_1  +  stay_penalty * #{i : j(i) = j(i-1)}

    minimised by dynamic programming over the N x G table, one vectorised row per sample.

    Args:
        x: the sequence, shape (N, C) [standardised channel units].
        template: shape (G, C), with G <= 2 N - 1 so that a path exists.
        stay_penalty: cost of a template step of 0 (a sample that does not advance the template).

    Returns:
        template index of every sample, shape (N,), non-decreasing, from 0 to G - 1.

    Raises:
        ValueError: G > 2 N - 1 (the sequence is too short for the template).
    """
    n, g = x.shape[0], template.shape[0]
    if g > 2 * n - 1:
        raise ValueError(f"template of {g} points is too long for a sequence of {n} samples (needs G <= 2 N - 1)")
    cost = np.abs(x[:, None, :] - template[None, :, :]).sum(axis=-1)  # (N, G)
    acc = np.full(g, np.inf)
    acc[0] = cost[0, 0]
    back = np.zeros((n, g), dtype=np.int64)
    cand = np.full((3, g), np.inf)  # row s: arriving at template index j by a step of s
    for i in range(1, n):
        cand[0] = acc + stay_penalty
        cand[1, 1:] = acc[:-1]
        cand[2, 2:] = acc[:-2]
        b = np.argmin(cand, axis=0)
        acc = cost[i] + cand[b, np.arange(g)]
        back[i] = b
    path = np.empty(n, dtype=np.int64)
    j = g - 1
    path[-1] = j
    for i in range(n - 1, 0, -1):
        j -= int(back[i, j])
        path[i - 1] = j
    return path


def _moving_average(a: np.ndarray, width: int) -> np.ndarray:
    if width <= 1:
        return a.astype(np.float64)
    padded = np.pad(a.astype(np.float64), (width // 2, width - 1 - width // 2), mode="edge")
    return np.convolve(padded, np.ones(width) / width, mode="valid")


def _resample(t_s: np.ndarray, values: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(t_new, t_s, values[:, c]) for c in range(values.shape[1])], axis=1)


def aligned_phases(
    demos: Sequence[tuple[np.ndarray, np.ndarray]],
    z_grid: np.ndarray,
    *,
    step_s: float = 0.05,
    stay_penalty: float = 0.5,
    smooth_samples: int = 5,
    iterations: int = 1,
    min_scale: float = 1e-3,
) -> np.ndarray:
    """The time at which every demo reaches each canonical phase, after alignment (module docstring).

    Args:
        demos: (t_s (n_i,) from the onset, values (n_i, C)) per demo, each one whole motion.
        z_grid: canonical phases to report, shape (Z,), increasing from 0 to 1.
        step_s: resampling step of the alignment [s] (the template spans the mean duration at this step).
        stay_penalty: cost of a sample that does not advance the template [standardised L1 units].
        smooth_samples: moving-average width applied to each warp path [samples of ``step_s``].
        iterations: alignment passes (0: the plain linear normalisation).
        min_scale: floor of the per-channel standardisation [channel units].

    Returns:
        tau, shape (n_demos, Z): tau[i, k] = time since onset at which demo i reaches z_grid[k] [s];
        tau[i, 0] = 0 and tau[i, -1] = T_i, non-decreasing.
    """
    t_end = np.array([float(t[-1] - t[0]) for t, _ in demos])
    tau = t_end[:, None] * z_grid[None, :]
    if iterations <= 0 or len(demos) < 2:
        return tau
    scale = np.maximum(np.concatenate([v for _, v in demos], axis=0).std(axis=0), min_scale)
    n_template = max(int(round(float(np.mean(t_end)) / step_s)) + 1, 2)
    z_template = np.linspace(0.0, 1.0, n_template)
    grids = [np.arange(0.0, t_end[i] + 1e-9, step_s) for i in range(len(demos))]
    series = [_resample(t - t[0], v, grid) / scale for (t, v), grid in zip(demos, grids)]
    for _ in range(iterations):
        aligned = np.stack([_resample(t - t[0], v, tau_i) for (t, v), tau_i in zip(demos, tau)])  # (n, Z, C)
        mean = aligned.mean(axis=0) / scale
        template = _resample(z_grid, mean, z_template)
        new_tau = []
        for grid, x in zip(grids, series):
            if 2 * x.shape[0] - 1 < n_template:  # a demo much faster than the mean: keep its linear warp
                new_tau.append(grid[-1] * z_grid)
                continue
            z_i = _moving_average(dtw_path(x, template, stay_penalty=stay_penalty), smooth_samples) / (n_template - 1)
            z_i = (z_i - z_i[0]) / max(z_i[-1] - z_i[0], 1e-12)
            # strictly increasing for the inverse (a stay leaves z constant while t advances)
            z_i = z_i + np.linspace(0.0, 1e-9, z_i.shape[0])
            new_tau.append(np.interp(z_grid, z_i / z_i[-1], grid))
        tau = np.stack(new_tau)
        # time-like canonical phase: z' = mean relative time at which the demos reach z
        z_time = (tau / t_end[:, None]).mean(axis=0)
        tau = np.stack([np.interp(z_grid, z_time, tau_i) for tau_i in tau])
    return tau
