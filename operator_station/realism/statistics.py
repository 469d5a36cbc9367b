"""The realism statistics of a set of repeated demonstrations: one method for generated and real motion.

A **demo** is the position track of the tracked points of one repetition (shape (n, d): both hands' x y z for
an operator dataset, one coordinate for GunPoint, the hand's x y z for the reaches), sampled at ``rate_hz``.
Every statistic is computed per task (the demos of one task), then the median over tasks is taken; several
datasets of one kind (seeds) are pooled: a task's demos from every seed form one group
(:mod:`operator_station.realism.compare`).

The method, with the parameters of :class:`RealismConfig` (fixed before the generator was tuned against it):

1. **Smoothing and speed**: positions low-passed by a 4th-order zero-lag Butterworth at ``cutoff_hz`` (6 Hz,
   the usual cut-off for human movement kinematics); speed = norm of the central-difference velocity.
2. **Onset / offset**: the first and the last sample whose speed reaches ``onset_fraction`` (10 %) of the
   demo's peak speed. The **duration** T is the time between them; the motion is the samples in between. A
   recording that stops at target contact (the reaches) has its offset at its last sample.
3. **Rest**: the samples more than ``rest_margin_s`` (0.2 s) before the onset or after the offset; the
   **resting speed** is their median speed (demos with less than 0.1 s of rest are left out).
4. **Phase estimator**: per task a *template*, the training demo of median duration; every demo's motion is
   resampled to ``dtw_samples`` (200) samples on its relative time z = (t - onset) / T and aligned to the
   template's by dynamic time warping (Euclidean cost on positions, symmetric steps, Sakoe-Chiba band of
   ``dtw_band`` = 0.25 of the length). The phase map z(u) gives when the demo reaches the template's relative
   time u (mean z of the path cells at u).
5. **Halves**: the first half of a demo ends when it reaches the template's u = 0.5; D1, D2 are the two
   halves' durations [s].
6. **Holds and movements**: a demo is still where its speed is below ``still_fraction`` (5 %) of its peak; a
   *hold* is a still run of at least ``min_hold_s`` (0.15 s) inside the motion. The template's holds are
   mapped to each demo by the phase map and matched to the demo's still run overlapping the mapped interval
   most (no overlap: the hold is missing in that demo). *Movements* are the intervals between onset, the
   matched holds and offset.

Statistics (duration and timing ones on the ``train`` split, spatial ones on all demos):

* ``sd_log_duration``: sd (ddof 1) of log T.
* ``half_duration_corr``: Pearson correlation of log D1 and log D2 with the speed factor divided out (the
  durations multiplied by the demo's ``speed_factor`` when it is known; real demos have none).
* ``sd_log_second_half_given_first``: residual sd (ddof 2) of the least-squares line of log D2 on log D1.
* ``hold_cv``, ``movement_cv``: per hold / movement of the template, sd / mean of its duration over the demos
  that have it (at least 3), median over holds / movements.
* ``second_half_explained``: share of the second half's variance explained by linear conditioning on the
  first half, leave-one-out: motions time-normalised by their duration to ``norm_samples`` (100) samples, X =
  first half, Y = second half (flattened); for each demo, a ridge regression of Y on X fitted on the other
  demos (centred, ridge ``ridge_fraction`` x the mean squared norm of the centred X) predicts its Y; share =
  1 - sum |Y - Y_pred|^2 / sum |Y - mean of the others' Y|^2.
* ``spread_over_path``: mean over demos of the RMS (over the 100 normalised samples) Euclidean distance to
  the task's mean motion, divided by the mean path length (sum of |step| of the smoothed motion).
* ``sd_peak_count``: sd (ddof 1) of the number of speed peaks inside the motion (local maxima of at least
  ``peak_height_fraction`` (10 %) of the peak speed with a prominence of at least ``peak_prominence_fraction``
  (5 %) of it).
* ``rest_over_peak_speed``: median over demos of resting speed / peak speed.
* ``duration_path_corr``: Pearson correlation of log T and log path length.
* ``timing_jitter``: sd over the demos (template excluded) of the relative phase z at which the template's
  u = 0.1, 0.2 ... 0.9 are reached, mean over the nine points.

All functions are pure (arrays in, numbers out).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.signal import butter, filtfilt, find_peaks
from scipy.stats import rankdata

from shared.errors import ConfigError, DatasetError

__all__ = [
    "STATISTICS",
    "Demo",
    "RealismConfig",
    "smooth",
    "speed_of",
    "onset_offset",
    "dtw_path",
    "phase_map",
    "still_runs",
    "demo_set_statistics",
    "task_statistics",
]

#: the statistics, in the order of the issue's table
STATISTICS: tuple[str, ...] = (
    "sd_log_duration",
    "half_duration_corr",
    "sd_log_second_half_given_first",
    "hold_cv",
    "movement_cv",
    "second_half_explained",
    "spread_over_path",
    "sd_peak_count",
    "rest_over_peak_speed",
    "duration_path_corr",
    "timing_jitter",
)

#: statistics computed on the training split (the test split of a generated set holds extrapolated speeds)
TRAIN_ONLY: frozenset[str] = frozenset(
    {"sd_log_duration", "half_duration_corr", "sd_log_second_half_given_first", "hold_cv", "movement_cv",
     "duration_path_corr", "timing_jitter"}
)  # fmt: skip


@dataclass(frozen=True)
class Demo:
    """One repetition of a task.

    Attributes:
        task: task label (statistics are per task).
        positions: tracked coordinates, shape (n, d), any length unit (statistics are scale-free).
        rate_hz: sampling rate [Hz].
        split: ``"train"`` or ``"test"`` (real recordings: ``"train"``).
        speed_factor: the generator's overall speed factor (> 1 faster), or None for real motion.
        name: for messages.
    """

    task: str
    positions: np.ndarray
    rate_hz: float
    split: str = "train"
    speed_factor: float | None = None
    name: str = ""

    def __post_init__(self) -> None:
        p = np.asarray(self.positions, dtype=np.float64)
        if p.ndim == 1:
            p = p[:, None]
        if p.ndim != 2 or p.shape[0] < 8 or not np.all(np.isfinite(p)):
            raise DatasetError(f"demo {self.name!r}: positions must be a finite (n >= 8, d) array, got shape {p.shape}")
        if not (1.0 <= self.rate_hz <= 10000.0):
            raise DatasetError(f"demo {self.name!r}: rate_hz = {self.rate_hz!r} outside [1, 10000] Hz")
        object.__setattr__(self, "positions", p)


@dataclass(frozen=True)
class RealismConfig:
    """The estimator's parameters (module docstring). Fixed: changing one changes every figure."""

    cutoff_hz: float = 6.0
    onset_fraction: float = 0.10
    min_move_s: float = 0.1
    rest_margin_s: float = 0.2
    min_rest_s: float = 0.1
    still_fraction: float = 0.05
    min_hold_s: float = 0.15
    dtw_samples: int = 200
    dtw_band: float = 0.25
    norm_samples: int = 100
    ridge_fraction: float = 0.1
    peak_height_fraction: float = 0.10
    peak_prominence_fraction: float = 0.05
    phase_points: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)

    def __post_init__(self) -> None:
        for name in ("onset_fraction", "still_fraction", "dtw_band", "peak_height_fraction", "peak_prominence_fraction"):
            v = getattr(self, name)
            if not (0.0 < v < 1.0):
                raise ConfigError(f"RealismConfig.{name} = {v!r} must lie in (0, 1)")
        if self.dtw_samples < 10 or self.norm_samples < 4 or self.norm_samples % 2:
            raise ConfigError("RealismConfig.dtw_samples must be >= 10 and norm_samples an even number >= 4")
        if self.ridge_fraction <= 0.0 or self.cutoff_hz <= 0.0:
            raise ConfigError("RealismConfig.ridge_fraction and cutoff_hz must be > 0")


# ---- signal steps ----

def smooth(x: np.ndarray, rate_hz: float, cutoff_hz: float) -> np.ndarray:
    """Zero-lag 4th-order Butterworth low-pass of (n, d) positions; unchanged when the cut-off is >= Nyquist."""
    wn = 2.0 * cutoff_hz / rate_hz
    if wn >= 1.0 or x.shape[0] <= 27:
        return x.copy()
    b, a = butter(4, wn)
    return filtfilt(b, a, x, axis=0)


def speed_of(x: np.ndarray, rate_hz: float) -> np.ndarray:
    """Speed (n,) of (n, d) positions [unit/s] by central differences."""
    return np.linalg.norm(np.gradient(x, 1.0 / rate_hz, axis=0), axis=1)


def onset_offset(speed: np.ndarray, fraction: float, min_len: int = 1) -> tuple[int, int]:
    """Start of the first and end (inclusive) of the last run of at least ``min_len`` samples whose speed
    reaches ``fraction`` of the peak speed (shorter runs, e.g. a filter's edge transient, are ignored)."""
    above = np.concatenate([[False], speed >= fraction * float(np.max(speed)), [False]])
    edges = np.flatnonzero(np.diff(above.astype(np.int8)))
    runs = [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]
    kept = [r for r in runs if r[1] - r[0] >= min_len] or [max(runs, key=lambda r: r[1] - r[0])]
    return kept[0][0], kept[-1][1] - 1


def resample(x: np.ndarray, n: int) -> np.ndarray:
    """(m, d) -> (n, d) by linear interpolation on a uniform relative-time grid."""
    z_src = np.linspace(0.0, 1.0, x.shape[0])
    z = np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(z, z_src, x[:, j]) for j in range(x.shape[1])], axis=1)


def dtw_path(a: np.ndarray, b: np.ndarray, band: float) -> tuple[np.ndarray, np.ndarray]:
    """Dynamic time warping of (n, d) ``a`` to (m, d) ``b``: Euclidean cost, symmetric steps (1,0), (0,1),
    (1,1), cells with |i/(n-1) - j/(m-1)| > ``band`` forbidden. Returns the path's (i, j) index arrays, from
    (0, 0) to (n-1, m-1). Computed along anti-diagonals (vectorised)."""
    n, m = a.shape[0], b.shape[0]
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    ii, jj = np.meshgrid(np.arange(n) / max(n - 1, 1), np.arange(m) / max(m - 1, 1), indexing="ij")
    cost[np.abs(ii - jj) > band] = np.inf
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for k in range(2, n + m + 1):
        i = np.arange(max(1, k - m), min(n, k - 1) + 1)
        j = k - i
        best = np.minimum(np.minimum(acc[i - 1, j], acc[i, j - 1]), acc[i - 1, j - 1])
        acc[i, j] = cost[i - 1, j - 1] + best
    if not np.isfinite(acc[n, m]):
        raise DatasetError("DTW found no path within the band; widen RealismConfig.dtw_band")
    path = [(n - 1, m - 1)]
    i, j = n, m
    while (i, j) != (1, 1):
        steps = ((i - 1, j - 1), (i - 1, j), (i, j - 1))
        i, j = min(steps, key=lambda s: acc[s])
        path.append((i - 1, j - 1))
    p = np.array(path[::-1])
    return p[:, 0], p[:, 1]


def phase_map(path_i: np.ndarray, path_j: np.ndarray, n: int, m: int, u: Sequence[float]) -> np.ndarray:
    """Relative time z in the demo (length n) at which the template (length m) reaches relative times ``u``:
    the mean demo index of the path cells at template index round(u (m - 1)), over (n - 1)."""
    out = []
    for uu in u:
        jm = int(round(float(uu) * (m - 1)))
        out.append(float(np.mean(path_i[path_j == jm])) / (n - 1))
    return np.array(out)


def still_runs(speed: np.ndarray, threshold: float, min_len: int, lo: int, hi: int) -> list[tuple[int, int]]:
    """Runs [a, b) of samples in [lo, hi] with speed below ``threshold``, at least ``min_len`` long."""
    still = np.concatenate([[False], speed[lo : hi + 1] < threshold, [False]])
    edges = np.flatnonzero(np.diff(still.astype(np.int8)))
    runs = [(lo + int(a), lo + int(b)) for a, b in zip(edges[::2], edges[1::2])]
    return [(a, b) for a, b in runs if b - a >= min_len]


# ---- per demo ----

@dataclass
class _Prepared:
    demo: Demo
    x: np.ndarray
    speed: np.ndarray
    i0: int
    i1: int
    peak: float
    duration_s: float
    path_length: float
    dtw_track: np.ndarray
    norm_track: np.ndarray
    n_peaks: int
    rest_ratio: float | None
    holds: list[tuple[int, int]] = field(default_factory=list)


def _prepare(d: Demo, cfg: RealismConfig) -> _Prepared:
    x = smooth(d.positions, d.rate_hz, cfg.cutoff_hz)
    v = speed_of(x, d.rate_hz)
    peak = float(np.max(v))
    if peak <= 0.0:
        raise DatasetError(f"demo {d.name!r} does not move; every demo of a task must contain its motion")
    i0, i1 = onset_offset(v, cfg.onset_fraction, max(int(round(cfg.min_move_s * d.rate_hz)), 1))
    if i1 - i0 < 4:
        raise DatasetError(f"demo {d.name!r}: its motion is shorter than 4 samples; check rate_hz")
    motion = x[i0 : i1 + 1]
    margin = int(round(cfg.rest_margin_s * d.rate_hz))
    rest = np.concatenate([v[: max(i0 - margin, 0)], v[i1 + 1 + margin :]])
    rest_ratio = float(np.median(rest)) / peak if rest.size >= cfg.min_rest_s * d.rate_hz else None
    pk, _ = find_peaks(v[i0 : i1 + 1], height=cfg.peak_height_fraction * peak,
                       prominence=cfg.peak_prominence_fraction * peak)  # fmt: skip
    holds = still_runs(v, cfg.still_fraction * peak, max(int(round(cfg.min_hold_s * d.rate_hz)), 1), i0, i1)
    return _Prepared(
        demo=d, x=x, speed=v, i0=i0, i1=i1, peak=peak, duration_s=(i1 - i0) / d.rate_hz,
        path_length=float(np.sum(np.linalg.norm(np.diff(motion, axis=0), axis=1))),
        dtw_track=resample(motion, cfg.dtw_samples), norm_track=resample(motion, cfg.norm_samples),
        n_peaks=int(pk.size), rest_ratio=rest_ratio, holds=holds,
    )  # fmt: skip


# ---- per task ----

def robust_sd(v: Sequence[float] | np.ndarray) -> float:
    """1.4826 x the median absolute deviation: the sd for normal data, not moved by a few aborted trials."""
    a = np.asarray(v, dtype=np.float64)
    return float(1.4826 * np.median(np.abs(a - np.median(a))))


def _corr(a_in: Sequence[float] | np.ndarray, b_in: Sequence[float] | np.ndarray) -> float | None:
    """Spearman's rank correlation (None with fewer than 3 pairs or a constant side)."""
    a, b = np.asarray(a_in, dtype=np.float64), np.asarray(b_in, dtype=np.float64)
    if a.size < 3 or np.ptp(a) == 0.0 or np.ptp(b) == 0.0:
        return None
    ra, rb = rankdata(a), rankdata(b)
    return float(np.corrcoef(ra, rb)[0, 1])


def _residual_sd(x_in: Sequence[float] | np.ndarray, y_in: Sequence[float] | np.ndarray) -> float | None:
    x, y = np.asarray(x_in, dtype=np.float64), np.asarray(y_in, dtype=np.float64)
    if x.size < 4:
        return None
    A = np.stack([np.ones_like(x), x], axis=1)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    return robust_sd(y - A @ coef)


def _cv(v: Sequence[float] | np.ndarray) -> float | None:
    a = np.asarray(v, dtype=np.float64)
    if a.size < 3 or np.median(a) <= 0.0:
        return None
    return robust_sd(a) / float(np.median(a))


def _median(v: Sequence[float | None]) -> float | None:
    a = [x for x in v if x is not None]
    return float(np.median(a)) if a else None


def loo_explained(X: np.ndarray, Y: np.ndarray, ridge_fraction: float) -> float | None:
    """Leave-one-out share of the variance of rows of ``Y`` (k, q) explained by ridge regression on rows of
    ``X`` (k, p) (module docstring); None with fewer than 4 rows."""
    k = X.shape[0]
    if k < 4:
        return None
    sse = sst = 0.0
    for i in range(k):
        keep = np.arange(k) != i
        mx, my = X[keep].mean(axis=0), Y[keep].mean(axis=0)
        Xc, Yc = X[keep] - mx, Y[keep] - my
        G = Xc @ Xc.T
        # a floor of 1e-9 of the mean square of X: first halves equal to rounding carry no information
        lam = max(ridge_fraction * float(np.trace(G)) / (k - 1), 1e-9 * float(np.mean(np.sum(X * X, axis=1))) + 1e-300)
        w = np.linalg.solve(G + lam * np.eye(k - 1), Yc)
        pred = my + (X[i] - mx) @ Xc.T @ w
        sse += float(np.sum((Y[i] - pred) ** 2))
        sst += float(np.sum((Y[i] - my) ** 2))
    return 1.0 - sse / sst if sst > 0.0 else None


def _timing(train: list[_Prepared], cfg: RealismConfig) -> dict[str, Any]:
    """DTW phases of the training demos against the template: halves, holds, movements, jitter."""
    order = np.argsort([p.duration_s for p in train], kind="stable")
    tpl = train[int(order[(len(train) - 1) // 2])]
    m = cfg.dtw_samples
    tpl_holds = [((a - tpl.i0) / (tpl.i1 - tpl.i0), (b - tpl.i0) / (tpl.i1 - tpl.i0)) for a, b in tpl.holds]
    d1, d2, sf, jitter_rows = [], [], [], []
    hold_d: list[list[float]] = [[] for _ in tpl_holds]
    move_d: list[list[float]] = [[] for _ in range(len(tpl_holds) + 1)]
    for p in train:
        pi, pj = dtw_path(p.dtw_track, tpl.dtw_track, cfg.dtw_band)
        z = phase_map(pi, pj, m, m, [0.5, *cfg.phase_points, *(u for h in tpl_holds for u in h)])
        T, rate = p.duration_s, p.demo.rate_hz
        d1.append(max(z[0] * T, 1.0 / rate))
        d2.append(max((1.0 - z[0]) * T, 1.0 / rate))
        sf.append(p.demo.speed_factor if p.demo.speed_factor is not None else 1.0)
        if p is not tpl:
            jitter_rows.append(z[1 : 1 + len(cfg.phase_points)])
        zh = z[1 + len(cfg.phase_points) :]
        bounds: list[int | None] = [p.i0]
        for k in range(len(tpl_holds)):
            a = p.i0 + zh[2 * k] * (p.i1 - p.i0)
            b = p.i0 + zh[2 * k + 1] * (p.i1 - p.i0)
            best = max(p.holds, key=lambda r: min(r[1], b) - max(r[0], a), default=None)
            if best is not None and min(best[1], b) - max(best[0], a) > 0:
                hold_d[k].append((best[1] - best[0]) / rate)
                bounds.extend(best)
            else:
                bounds.extend([None, None])
        bounds.append(p.i1)
        for k in range(len(move_d)):
            a, b = bounds[2 * k], bounds[2 * k + 1]
            if a is not None and b is not None and b > a:
                move_d[k].append((b - a) / rate)
    ld1, ld2 = np.log(d1), np.log(d2)
    ls = np.log(sf)
    jit = float(np.mean(np.std(np.array(jitter_rows), axis=0, ddof=1))) if len(jitter_rows) >= 2 else None
    return {
        "half_duration_corr": _corr(ld1 + ls, ld2 + ls),
        "sd_log_second_half_given_first": _residual_sd(ld1, ld2),
        "hold_cv": _median([_cv(h) for h in hold_d]),
        "movement_cv": _median([_cv(mv) for mv in move_d]),
        "timing_jitter": jit,
        "template": tpl.demo.name,
        "n_template_holds": len(tpl_holds),
    }


def task_statistics(demos: Sequence[Demo], cfg: RealismConfig = RealismConfig()) -> dict[str, Any]:
    """Every statistic of :data:`STATISTICS` for the demos of one task (None where too few demos)."""
    prepared = [_prepare(d, cfg) for d in demos]
    train = [p for p in prepared if p.demo.split == "train"]
    out: dict[str, Any] = {"n_demos": len(prepared), "n_train": len(train)}
    logT = np.log([p.duration_s for p in train])
    out["sd_log_duration"] = robust_sd(logT) if len(train) >= 3 else None
    out["duration_path_corr"] = _corr(logT, np.log([p.path_length for p in train]))
    if len(train) >= 3:
        out.update(_timing(train, cfg))
    else:
        out.update({k: None for k in ("half_duration_corr", "sd_log_second_half_given_first", "hold_cv",
                                      "movement_cv", "timing_jitter")})  # fmt: skip
    tracks = np.stack([p.norm_track for p in prepared])
    mean = tracks.mean(axis=0)
    rms = np.sqrt(np.mean(np.sum((tracks - mean) ** 2, axis=2), axis=1))
    out["spread_over_path"] = float(np.mean(rms) / np.mean([p.path_length for p in prepared]))
    h = cfg.norm_samples // 2
    flat = lambda a: a.reshape(a.shape[0], -1)  # noqa: E731
    out["second_half_explained"] = loo_explained(flat(tracks[:, :h]), flat(tracks[:, h:]), cfg.ridge_fraction)
    counts = [p.n_peaks for p in prepared]
    out["sd_peak_count"] = float(np.std(counts, ddof=1)) if len(counts) >= 2 else None
    out["rest_over_peak_speed"] = _median([p.rest_ratio for p in prepared])
    return out


def demo_set_statistics(demos: Sequence[Demo], cfg: RealismConfig = RealismConfig(),
                        groups: Mapping[str, Sequence[Demo]] | None = None) -> dict[str, Any]:  # fmt: skip
    """Statistics of a demo set: per task (key ``tasks``), and the median over tasks of each (``median``).

    Args:
        demos: the demos (grouped by ``Demo.task``) of one dataset.
        cfg: the estimator's parameters.
        groups: optional extra (dataset, task) groups pooled with ``demos``' tasks: several seeds of one kind
            are passed as ``{"seed1/Task": [...], ...}``; the median runs over all groups.
    """
    by_task: dict[str, list[Demo]] = {}
    for d in demos:
        by_task.setdefault(d.task, []).append(d)
    for key, ds in (groups or {}).items():
        by_task[key] = list(ds)
    if not by_task:
        raise DatasetError("no demos to measure; a dataset needs at least one task with demos")
    per_task = {t: task_statistics(ds, cfg) for t, ds in by_task.items()}
    median = {s: _median([e[s] for e in per_task.values()]) for s in STATISTICS}
    return {"tasks": per_task, "median": median}
