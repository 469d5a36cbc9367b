"""Clock offset estimation from NTP-style four-timestamp exchanges (pure: no I/O, time passed in).

Sign convention, used everywhere in Prescient: **theta = operator clock - robot clock**, so
``t_operator_ns = t_robot_ns + theta_ns``.

One exchange (the robot owns the estimate because it needs the forward delay):

- ``t1_ns`` robot clock when the ping leaves the robot,
- ``t2_ns`` operator clock when the ping arrives at the operator,
- ``t3_ns`` operator clock when the pong leaves the operator,
- ``t4_ns`` robot clock when the pong arrives at the robot.

With ``b`` the robot -> operator (backward) delay of the ping and ``f`` the operator -> robot (forward)
delay of the pong, both in true time::

    offset_sample = ((t2 - t1) + (t3 - t4)) / 2 = theta + (b - f) / 2
    round_trip    = (t4 - t1) - (t3 - t2)        = b + f

So **each sample's error is exactly half the asymmetry of its own exchange**, ``|error| <= round_trip / 2``.
A difference between the *mean* delays of the two directions is **unobservable** from two-way timestamps:
with a mean forward delay 750 ms and a mean backward delay 50 ms every estimator built on these timestamps
(this one, NTP, chrony) is off by (b - f) / 2 = -350 ms, and nothing in the data says so. This estimator is
unbiased exactly when the two directions have the same mean delay (the deterministic parts are equal and the
jitter's mean is the same), which is the case of the paper's profile (forward Normal(750 ms, 100 ms),
backward 750 ms constant) and of symmetric queueing jitter.

Why not the classic minimum-delay filter (NTP's clock filter, chrony's)? On the paper's profile the sample
with the smallest round trip is the one whose forward delay happened to be smallest, so its error
(b - f) / 2 is systematically positive: about +104 ms on a window of 32 (it favours the tail of
Normal(750, 100)). A mean (here: a robust linear fit) is unbiased on both profiles; it is noisier than the
minimum-delay filter on queueing-type jitter, which a long window makes up for (the error of a mean over n
samples scales as sigma / sqrt(n)).

The estimator (:class:`OffsetEstimator`):

1. keeps a sliding window of samples (``window_s`` long, at most ``max_samples``),
2. gives no weight to exchanges whose round trip is a spike (beyond the window's median by ``rtt_gate_mads``
   robust standard deviations: held up by a scheduling stall or a queue, rarely symmetrically),
3. takes the drift (the operator clock's rate error) from the two one-way series t2 - t1 = b_i + theta(t)
   and t4 - t3 = f_i - theta(t): a slope does not care about the directions' constant means, and each series
   carries the jitter of one direction only, so on the paper's profile (constant backward direction) the
   drift comes out almost exactly; the two slopes are combined by inverse variance (Huber fits),
   then fits the offset at the window's end as the Huber mean of the drift-corrected offset samples. Until
   the window spans ``drift_min_span_s``, a joint fit of offset and drift with a zero-mean Gaussian prior on
   the drift instead,
4. reports ``theta_std_ns``, the standard error of the fit at the query time (it does not include the
   unobservable mean asymmetry),
5. detects a step of either clock (an NTP step on a real host): when the last ``step_window`` residuals
   are consistently on one side, with a mean beyond ``step_sigmas`` standard errors and beyond
   ``step_min_ns``, the window is restarted from those samples and the estimate re-converges.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from shared.clock_window import OneWayColumns, SampleColumns
from shared.errors import ClockError, ConfigError

__all__ = [
    "ClockSample",
    "ClockSyncConfig",
    "ClockEstimate",
    "OffsetEstimator",
    "ClockFit",
    "sample_from_timestamps",
    "offset_and_delay_ns",
]


def offset_and_delay_ns(t1_ns: int, t2_ns: int, t3_ns: int, t4_ns: int) -> tuple[float, int]:
    """The NTP offset and round-trip delay of one exchange.

    Args:
        t1_ns: robot clock at ping send [ns].
        t2_ns: operator clock at ping receipt [ns].
        t3_ns: operator clock at pong send [ns].
        t4_ns: robot clock at pong receipt [ns].

    Returns:
        (offset_ns, round_trip_ns): offset = ((t2 - t1) + (t3 - t4)) / 2 (theta = operator - robot, plus half
        the exchange's asymmetry), round_trip = (t4 - t1) - (t3 - t2) [ns].
    """
    offset = ((t2_ns - t1_ns) + (t3_ns - t4_ns)) / 2.0
    round_trip = (t4_ns - t1_ns) - (t3_ns - t2_ns)
    return offset, int(round_trip)


@dataclass(frozen=True)
class ClockSample:
    """One completed exchange.

    Attributes:
        t_robot_ns: robot clock at which the sample is dated: the midpoint (t1 + t4) / 2 [ns].
        offset_ns: the exchange's offset sample (theta + half the asymmetry) [ns].
        round_trip_ns: the exchange's round trip, operator processing excluded [ns].
        backward_ns: t2 - t1 = backward delay + theta [ns] (NaN when unknown).
        forward_ns: t4 - t3 = forward delay - theta [ns] (NaN when unknown).
    """

    t_robot_ns: int
    offset_ns: float
    round_trip_ns: int
    backward_ns: float = math.nan
    forward_ns: float = math.nan


def sample_from_timestamps(t1_ns: int, t2_ns: int, t3_ns: int, t4_ns: int) -> ClockSample:
    """Build a :class:`ClockSample` from the four timestamps (see :func:`offset_and_delay_ns`).

    Raises:
        ClockError: the timestamps are inconsistent (t4 < t1, or a negative round trip).
    """
    if t4_ns < t1_ns:
        raise ClockError(f"pong received before its ping was sent (t1={t1_ns}, t4={t4_ns})")
    offset, rtt = offset_and_delay_ns(t1_ns, t2_ns, t3_ns, t4_ns)
    if rtt < 0:
        raise ClockError(
            f"negative round trip {rtt} ns: the operator's answer time (t3 - t2 = {t3_ns - t2_ns} ns) exceeds "
            f"the robot's (t4 - t1 = {t4_ns - t1_ns} ns); one of the clocks jumped during the exchange"
        )
    return ClockSample(
        t_robot_ns=(t1_ns + t4_ns) // 2,
        offset_ns=offset,
        round_trip_ns=rtt,
        backward_ns=float(t2_ns - t1_ns),
        forward_ns=float(t4_ns - t3_ns),
    )


@dataclass(frozen=True)
class ClockSyncConfig:
    """Settings of :class:`OffsetEstimator`.

    Attributes:
        window_s: length of the sliding window of samples [s].
        max_samples: most samples kept (the oldest are dropped first).
        min_samples: samples needed before an estimate exists.
        converged_std_ns: the estimate counts as converged once its standard error is below this [ns] ...
        converged_min_samples: ... and at least this many samples are in the window.
        huber_k: Huber threshold in robust standard deviations (1.345 gives 95 % efficiency on Gaussian noise).
        irls_iterations: reweighting iterations of the robust fit.
        scale_floor_ns: smallest noise scale assumed [ns] (keeps weights sane when samples are nearly equal).
        drift_prior_ppm: standard deviation of the zero-mean prior on the drift [ppm] (quartz oscillators are
            within about 50 ppm; the prior only matters while the window holds little information).
        drift_min_span_s: the drift is taken from the one-way series once the window spans this long [s]
            (before, from the offset samples with the prior).
        use_forward_one_way: use the extra forward one-way samples given to
            :meth:`OffsetEstimator.add_forward_one_way` (operator commands) once the drift is known.
        max_forward_one_way: most extra forward samples kept (4000: 40 s of 100 Hz commands).
        min_forward_one_way: extra forward samples needed before they are used.
        step_flush_s: after a detected step, extra forward samples arriving within this time are ignored
            (messages sent before the step are still in flight) [s].
        drift_refit_every: the drift is refitted every this many samples (it moves slowly; each refit costs
            about as much as two offset fits).
        rtt_gate_mads: a sample whose round trip exceeds the window's median by more than this many robust
            standard deviations (from the median absolute deviation) gets no weight: it was held up somewhere
            (a scheduling stall of either station, a queue), and such holds are rarely symmetric. Like NTP's
            popcorn-spike suppressor; on the paper's profile it excludes nothing (5 sigma of Normal(1500, 100)).
        rtt_gate_floor_ns: smallest robust standard deviation of the round trip assumed by the gate [ns].
        step_window: consecutive (gated) samples examined by the step detector (30 at 20 Hz: 1.5 s, longer
            than the scheduling stalls of a loaded machine, which otherwise look like steps).
        step_sigmas: a step is declared when the mean residual of ``step_window`` samples exceeds this many of
            its standard errors ...
        step_min_ns: ... and this absolute size [ns] ...
        step_same_sign_fraction: ... and at least this fraction of them have the same sign.
    """

    window_s: float = 120.0
    max_samples: int = 2400
    min_samples: int = 3
    converged_std_ns: float = 10e6
    converged_min_samples: int = 8
    huber_k: float = 1.345
    irls_iterations: int = 4
    scale_floor_ns: float = 2e3
    drift_prior_ppm: float = 100.0
    drift_min_span_s: float = 5.0
    drift_refit_every: int = 10
    use_forward_one_way: bool = True
    max_forward_one_way: int = 4000
    min_forward_one_way: int = 20
    step_flush_s: float = 5.0
    rtt_gate_mads: float = 5.0
    rtt_gate_floor_ns: float = 2e5
    step_window: int = 30
    step_sigmas: float = 6.0
    step_min_ns: float = 2e6
    step_same_sign_fraction: float = 0.9

    def __post_init__(self) -> None:
        if not self.window_s > 0:
            raise ConfigError(f"window_s = {self.window_s!r} must be > 0 s")
        if self.max_samples < 4:
            raise ConfigError(f"max_samples = {self.max_samples!r} must be >= 4")
        if not 1 <= self.min_samples <= self.max_samples:
            raise ConfigError(f"min_samples = {self.min_samples!r} must be in [1, max_samples]")
        if self.converged_min_samples < self.min_samples:
            raise ConfigError("converged_min_samples must be >= min_samples")
        if not self.converged_std_ns > 0 or not self.scale_floor_ns > 0:
            raise ConfigError("converged_std_ns and scale_floor_ns must be > 0 ns")
        if self.drift_refit_every < 1 or self.drift_min_span_s < 0:
            raise ConfigError("drift_refit_every must be >= 1 and drift_min_span_s >= 0 s")
        if not self.rtt_gate_mads > 0 or self.rtt_gate_floor_ns < 0:
            raise ConfigError("rtt_gate_mads must be > 0 and rtt_gate_floor_ns >= 0 ns")
        if not self.drift_prior_ppm > 0:
            raise ConfigError(f"drift_prior_ppm = {self.drift_prior_ppm!r} must be > 0 ppm")
        if not self.huber_k > 0 or self.irls_iterations < 1:
            raise ConfigError("huber_k must be > 0 and irls_iterations >= 1")
        if not 2 <= self.step_window < self.max_samples:
            raise ConfigError(f"step_window = {self.step_window!r} must be in [2, max_samples)")
        if not 0.5 < self.step_same_sign_fraction <= 1.0:
            raise ConfigError("step_same_sign_fraction must be in (0.5, 1]")
        if not self.step_sigmas > 0 or self.step_min_ns < 0:
            raise ConfigError("step_sigmas must be > 0 and step_min_ns >= 0")


@dataclass(frozen=True)
class ClockEstimate:
    """The offset estimate at one robot time.

    Attributes:
        theta_ns: operator clock - robot clock at ``t_robot_ns`` [ns].
        theta_std_ns: standard error of ``theta_ns`` (excludes the unobservable mean delay asymmetry) [ns].
        drift_ppm: operator clock rate relative to the robot's, minus one [ppm] (0 while not fitted).
        converged: standard error below the configured threshold with enough samples.
        n_samples: samples in the window.
        noise_scale_ns: robust standard deviation of a single sample's residual [ns].
        round_trip_ns_median: median round trip of the window [ns].
        t_robot_ns: robot clock the estimate is for [ns].
        steps_detected: clock steps detected so far.
    """

    theta_ns: float
    theta_std_ns: float
    drift_ppm: float
    converged: bool
    n_samples: int
    noise_scale_ns: float
    round_trip_ns_median: float
    t_robot_ns: int
    steps_detected: int


@dataclass(frozen=True, eq=False)
class ClockFit:
    """An immutable snapshot of the fitted model, safe to read from any thread without a lock.

    ``theta(t) = a_ns + b_ns_per_s * (t - t_ref_ns) * 1e-9`` with covariance ``cov`` of (a, b).
    """

    t_ref_ns: int
    a_ns: float
    b_ns_per_s: float
    scale_ns: float
    cov: np.ndarray
    n_samples: int
    round_trip_ns_median: float
    steps_detected: int
    converged_std_ns: float
    converged_min_samples: int

    def at(self, t_robot_ns: int | None = None) -> ClockEstimate:
        """The estimate at robot time ``t_robot_ns`` (default: the newest sample's time)."""
        t = self.t_ref_ns if t_robot_ns is None else int(t_robot_ns)
        dt_s = (t - self.t_ref_ns) * 1e-9
        c = self.cov
        var = c[0, 0] + 2 * dt_s * c[0, 1] + dt_s * dt_s * c[1, 1]
        std = math.sqrt(max(float(var), 0.0))
        return ClockEstimate(
            theta_ns=self.a_ns + self.b_ns_per_s * dt_s,
            theta_std_ns=std,
            drift_ppm=self.b_ns_per_s / 1e3,
            converged=self.n_samples >= self.converged_min_samples and std < self.converged_std_ns,
            n_samples=self.n_samples,
            noise_scale_ns=self.scale_ns,
            round_trip_ns_median=self.round_trip_ns_median,
            t_robot_ns=t,
            steps_detected=self.steps_detected,
        )


class OffsetEstimator:
    """Robust sliding-window linear fit of theta(t) (see the module docstring).

    Not thread-safe except :meth:`add_forward_one_way`: callers serialise :meth:`add` and :meth:`estimate`.
    """

    def __init__(self, config: ClockSyncConfig | None = None) -> None:
        self.config = config or ClockSyncConfig()
        self._samples = SampleColumns(self.config.max_samples)
        self._fit: tuple[float, float, float, float, np.ndarray] | None = None  # t_ref, a, b, scale, cov
        self._steps = 0
        self.last_step: dict[str, float] | None = None  # what the newest detected step looked like (for the log)
        self._added = 0
        self._gated = np.ones(0, dtype=bool)
        self._rtt_median_ns = math.nan  # the window's median round trip, as of the last fit (the gate's) [ns]
        self._drift_cache: tuple[int, tuple[float, float] | None] | None = None
        self._extra = OneWayColumns(self.config.max_forward_one_way)
        self._extra_lock = threading.Lock()
        self._extra_ignore_before_ns = -(2**62)

    # ------------------------------------------------------------------ samples
    @property
    def n_samples(self) -> int:
        return len(self._samples)

    @property
    def steps_detected(self) -> int:
        return self._steps

    def reset(self) -> None:
        """Forget every sample (for example after the operator restarted)."""
        self._samples.clear()
        self._fit = None
        self._drift_cache = None
        with self._extra_lock:
            self._extra.clear()

    def add(self, sample: ClockSample) -> bool:
        """Add one exchange; refits. Returns True when this sample completed a detected clock step."""
        cfg = self.config
        # an out-of-order completion (reordering network) goes to its place: the window stays sorted
        self._samples.add(int(sample.t_robot_ns), float(sample.offset_ns), float(sample.round_trip_ns),
                          float(sample.backward_ns), float(sample.forward_ns))  # fmt: skip
        self._added += 1
        self._samples.drop_older_than("t_robot_ns", int(sample.t_robot_ns) - int(cfg.window_s * 1e9))
        self._refit()
        if self._detect_step():
            self._steps += 1
            self._samples.keep_last(cfg.step_window)
            self._drift_cache = None
            with self._extra_lock:  # sent before the step: on the old clock (and some still in flight)
                self._extra.clear()
                self._extra_ignore_before_ns = sample.t_robot_ns + int(cfg.step_flush_s * 1e9)
            self._refit()
            return True
        return False

    # ------------------------------------------------------------------ fit
    def _arrays(self) -> tuple[np.ndarray, np.ndarray, int, float]:
        t_ref = self._samples.newest_t_ns
        t_s = (self._samples.col("t_robot_ns") - t_ref).astype(np.float64) * 1e-9
        off = self._samples.col("offset_ns")
        y0 = float(off[-1])
        y = off - y0
        return t_s, y, t_ref, y0

    def _gate(self) -> np.ndarray:
        """Which samples of the window take part in the fit (round-trip spike suppression), shape (n,) bool."""
        cfg = self.config
        rtt = self._samples.col("round_trip_ns")
        med = self._rtt_median_ns = float(np.median(rtt))
        sd = max(1.4826 * float(np.median(np.abs(rtt - med))), cfg.rtt_gate_floor_ns)
        keep = rtt <= med + cfg.rtt_gate_mads * sd
        return keep if int(keep.sum()) >= cfg.min_samples else np.ones_like(keep)

    def _refit(self) -> None:
        """Robust weighted least squares of ``y = a + b t`` with a Gaussian prior on the drift ``b``.

        The prior (zero mean, ``drift_prior_ppm`` standard deviation) keeps a slope fitted on a short or
        noisy window from amplifying the noise when the estimate is extrapolated to the window's end; once the
        window holds enough information the data dominate and the drift is tracked.
        """
        cfg = self.config
        n = len(self._samples)
        if n < cfg.min_samples:
            self._fit = None
            return
        t_s, y, t_ref, y0 = self._arrays()
        gate = self._gate()
        self._gated = gate
        g = gate.astype(np.float64)
        # the drift moves slowly: refit it every drift_refit_every samples (the intercept is refitted each time)
        if self._drift_cache is None or self._added - self._drift_cache[0] >= cfg.drift_refit_every:
            self._drift_cache = (self._added, self._one_way_drift(t_s, gate))
        one_way = self._drift_cache[1]
        if one_way is not None:
            # the drift from the one-way series (see _one_way_drift), then the offset's robust mean with the
            # drift removed: the drift costs no precision on the offset (the paper's constant backward
            # direction gives it almost exactly), and the prior's shrinkage bias disappears
            b, var_b = one_way
            extra = self._forward_extra_arrays(t_ref)
            if extra is not None:
                self._fit = self._fit_one_way_means(t_s, gate, t_ref, b, var_b, extra)
                return
            z = y - b * t_s
            loc, var_loc, scale, w = _huber_location(z, g, cfg.huber_k, cfg.scale_floor_ns, cfg.irls_iterations)
            tbar = float(np.sum(w * t_s) / max(float(np.sum(w)), 1e-12))
            # loc estimates a + b * tbar - b_hat * tbar; express it at t_ref (t_s = 0)
            a = loc
            var_a = var_loc + tbar * tbar * var_b
            cov = np.array([[var_a, -tbar * var_b], [-tbar * var_b, var_b]])
            self._fit = (float(t_ref), a + y0, b, scale, cov)
            return
        X = np.column_stack([np.ones(n), t_s])
        prior_b_ns_per_s = cfg.drift_prior_ppm * 1e3  # 1 ppm = 1e-6 s/s = 1e3 ns/s
        # start from the median so the first weights are sane even with large outliers
        r = y - np.median(y[gate])
        scale = max(1.4826 * float(np.median(np.abs(r[gate]))), cfg.scale_floor_ns)
        w = g
        beta = np.zeros(2)
        for _ in range(cfg.irls_iterations):
            u = np.abs(r) / (cfg.huber_k * scale)
            w = g * np.where(u <= 1.0, 1.0, 1.0 / np.maximum(u, 1e-12))
            A = X.T @ (X * w[:, None])
            A[1, 1] += (scale / prior_b_ns_per_s) ** 2
            beta = np.linalg.solve(A, X.T @ (w * y))
            r = y - X @ beta
            rg = r[gate]
            scale = max(1.4826 * float(np.median(np.abs(rg - np.median(rg)))), cfg.scale_floor_ns)
        A = X.T @ (X * w[:, None])
        A[1, 1] += (scale / prior_b_ns_per_s) ** 2
        cov = scale**2 * np.linalg.inv(A)
        self._fit = (float(t_ref), float(beta[0]) + y0, float(beta[1]), scale, cov)

    # ------------------------------------------------------------------ extra forward one-way samples
    def add_forward_one_way(self, t_robot_ns: int, forward_ns: float) -> None:
        """Add a one-way forward sample from a message other than a pong (an operator command): its robot
        arrival time minus its operator send time, ``forward_ns = f - theta`` [ns]. Thread-safe and cheap (no
        refit: the next exchange refits).

        Each such sample is as informative about theta as a pong's forward half, given the same forward delay
        distribution (same path, same profile). With them the offset is estimated as
        (mean of t2 - t1 - mean of all forward one-way values) / 2, both drift-corrected: the same
        quantity as the mean of the exchanges' offsets (the mean delay asymmetry stays unobservable), with the
        forward jitter averaged over 100 Hz of commands instead of 20 Hz of pongs.
        """
        with self._extra_lock:
            if t_robot_ns >= self._extra_ignore_before_ns:
                self._extra.add(int(t_robot_ns), float(forward_ns))

    def _forward_extra_arrays(self, t_ref: int) -> tuple[np.ndarray, np.ndarray] | None:
        cfg = self.config
        if not cfg.use_forward_one_way:
            return None
        with self._extra_lock:
            self._extra.drop_older_than("t_robot_ns", t_ref - int(cfg.window_s * 1e9))
            if len(self._extra) < cfg.min_forward_one_way:
                return None
            t_s = (self._extra.col("t_robot_ns") - t_ref).astype(np.float64) * 1e-9
            return t_s, self._extra.col("forward_ns").copy()

    def _fit_one_way_means(
        self, t_s: np.ndarray, gate: np.ndarray, t_ref: int, b: float, var_b: float,
        extra: tuple[np.ndarray, np.ndarray],
    ) -> tuple[float, float, float, float, np.ndarray]:
        """theta(t_ref) = (location of drift-corrected t2 - t1 - location of drift-corrected forward values) / 2."""
        cfg = self.config
        back = self._samples.col("backward_ns")
        fwd = self._samples.col("forward_ns")
        g = gate.astype(np.float64)
        ref = float(back[-1])  # keep the numbers small
        zb = back - ref - b * t_s
        lb, var_lb, scale_b, wb = _huber_location(zb, g, cfg.huber_k, cfg.scale_floor_ns, cfg.irls_iterations)
        te, fe = extra
        tf = np.concatenate([t_s[gate], te])
        zf = np.concatenate([fwd[gate], fe]) - float(fwd[-1]) + b * tf
        lf, var_lf, scale_f, wf = _huber_location(
            zf, np.ones_like(zf), cfg.huber_k, cfg.scale_floor_ns, cfg.irls_iterations
        )
        theta = 0.5 * ((lb + ref) - (lf + float(fwd[-1])))
        tb = float(np.sum(wb * t_s) / max(float(np.sum(wb)), 1e-12))
        tfb = float(np.sum(wf * tf) / max(float(np.sum(wf)), 1e-12))
        tbar = 0.5 * (tb + tfb)
        var_a = 0.25 * (var_lb + var_lf) + tbar * tbar * var_b
        cov = np.array([[var_a, -tbar * var_b], [-tbar * var_b, var_b]])
        scale = 0.5 * math.hypot(scale_b, scale_f)
        return (float(t_ref), theta, b, scale, cov)

    def _one_way_drift(self, t_s: np.ndarray, gate: np.ndarray) -> tuple[float, float] | None:
        """The drift [ns/s] and its variance from the two one-way series, or None when unavailable.

        ``t2 - t1 = b_i + theta(t)`` and ``-(t4 - t3) = theta(t) - f_i``: each series' slope is the drift,
        with the noise of one direction only (their constant means, which make the offset's mean asymmetry
        unobservable, do not matter for a slope). The two slopes are combined with inverse-variance weights;
        a zero-mean prior of ``drift_prior_ppm`` applies to each. Needs a window of ``drift_min_span_s``.
        """
        cfg = self.config
        n = len(self._samples)
        if n < 8 or float(t_s[-1] - t_s[0]) < cfg.drift_min_span_s:
            return None
        back = self._samples.col("backward_ns")
        fwd = self._samples.col("forward_ns")
        if not (np.all(np.isfinite(back[gate])) and np.all(np.isfinite(fwd[gate]))):
            return None
        g = gate.astype(np.float64)
        prior_var = (cfg.drift_prior_ppm * 1e3) ** 2
        num = 0.0
        den = 1.0 / prior_var
        for series in (back - back[-1], -(fwd - fwd[-1])):
            slope, var = _huber_slope(t_s, series, g, cfg.huber_k, cfg.scale_floor_ns, cfg.irls_iterations)
            num += slope / var
            den += 1.0 / var
        return num / den, 1.0 / den

    def _residuals_recent(self) -> tuple[np.ndarray, np.ndarray]:
        """Residuals of the newest ``step_window`` samples that pass the round-trip gate, and their round trips'
        excess over the window's median [ns] (each shape (<= step_window,))."""
        assert self._fit is not None
        t_ref, a, b, _, _ = self._fit
        n = self.config.step_window
        t = self._samples.col("t_robot_ns")[self._gated][-n:]
        off = self._samples.col("offset_ns")[self._gated][-n:]
        rtt = self._samples.col("round_trip_ns")
        excess = np.maximum(0.0, rtt[self._gated][-n:] - self._rtt_median_ns)
        return off - (a + b * (t - int(t_ref)).astype(np.float64) * 1e-9), excess

    def _detect_step(self) -> bool:
        cfg = self.config
        n = len(self._samples)
        if self._fit is None or n < 3 * cfg.step_window:
            return False
        # the fit includes the recent samples; after a step they pull it a little, but the older majority
        # dominates, so recent residuals stay consistently on the step's side
        r, excess = self._residuals_recent()
        scale = self._fit[3]
        mean = float(np.mean(r))
        same = float(max(np.mean(r > 0), np.mean(r < 0)))
        threshold = max(cfg.step_sigmas * scale / math.sqrt(len(r)), cfg.step_min_ns)
        # a sample's offset is off by half its exchange's asymmetry, at most half its round trip: a shift that
        # half the recent round trips' excess explains is one side held up (a stalled station answering late,
        # its round trips growing), not a step of a clock, whose round trips stay as they were
        explained = 0.5 * float(np.mean(excess))
        hit = bool(abs(mean) - explained > threshold and same >= cfg.step_same_sign_fraction)
        if hit:
            self.last_step = {"mean_residual_ms": mean * 1e-6, "threshold_ms": threshold * 1e-6,
                              "explained_by_round_trips_ms": explained * 1e-6, "same_sign_fraction": same,
                              "n": int(len(r))}  # fmt: skip
        return hit

    # ------------------------------------------------------------------ queries
    def has_estimate(self) -> bool:
        return self._fit is not None

    def snapshot(self) -> ClockFit | None:
        """The current fit as an immutable :class:`ClockFit` (None before ``min_samples`` samples)."""
        if self._fit is None:
            return None
        t_ref, a, b, scale, cov = self._fit
        cov = np.array(cov, dtype=np.float64)
        cov.setflags(write=False)
        return ClockFit(
            t_ref_ns=int(t_ref),
            a_ns=a,
            b_ns_per_s=b,
            scale_ns=scale,
            cov=cov,
            n_samples=len(self._samples),
            round_trip_ns_median=self._rtt_median_ns,
            steps_detected=self._steps,
            converged_std_ns=self.config.converged_std_ns,
            converged_min_samples=self.config.converged_min_samples,
        )

    def estimate(self, t_robot_ns: int | None = None) -> ClockEstimate:
        """The estimate at robot time ``t_robot_ns`` (default: the newest sample's time).

        Raises:
            ClockError: fewer than ``min_samples`` samples so far.
        """
        fit = self.snapshot()
        if fit is None:
            raise ClockError(
                f"no clock estimate yet: {len(self._samples)} of {self.config.min_samples} exchanges completed "
                "(is the other station answering clock pings?)"
            )
        return fit.at(t_robot_ns)


def _huber_location(
    z: np.ndarray, g: np.ndarray, k: float, floor: float, iterations: int
) -> tuple[float, float, float, np.ndarray]:
    """Huber M-estimate of location of ``z`` over the samples with ``g`` = 1: (location, its variance,
    robust scale, final weights)."""
    keep = g > 0
    loc = float(np.median(z[keep]))
    scale = max(1.4826 * float(np.median(np.abs(z[keep] - loc))), floor)
    w = g
    for _ in range(iterations):
        u = np.abs(z - loc) / (k * scale)
        w = g * np.where(u <= 1.0, 1.0, 1.0 / np.maximum(u, 1e-12))
        loc = float(np.sum(w * z) / np.sum(w))
        r = z[keep] - loc
        scale = max(1.4826 * float(np.median(np.abs(r - np.median(r)))), floor)
    return loc, scale * scale / float(np.sum(w)), scale, w


def _huber_slope(
    t: np.ndarray, v: np.ndarray, g: np.ndarray, k: float, floor: float, iterations: int
) -> tuple[float, float]:
    """Huber M-estimate of the slope of ``v`` against ``t`` over the samples with ``g`` = 1: (slope, its
    variance)."""
    X = np.column_stack([np.ones_like(t), t])
    keep = g > 0
    r = v - np.median(v[keep])
    scale = max(1.4826 * float(np.median(np.abs(r[keep]))), floor)
    w = g
    for _ in range(iterations):
        u = np.abs(r) / (k * scale)
        w = g * np.where(u <= 1.0, 1.0, 1.0 / np.maximum(u, 1e-12))
        A = X.T @ (X * w[:, None])
        beta = np.linalg.solve(A + np.diag([0.0, 1e-12]), X.T @ (w * v))
        r = v - X @ beta
        rk = r[keep]
        scale = max(1.4826 * float(np.median(np.abs(rk - np.median(rk)))), floor)
    A = X.T @ (X * w[:, None])
    cov = scale * scale * np.linalg.inv(A + np.diag([0.0, 1e-12]))
    return float(beta[1]), float(max(cov[1, 1], 1e-30))
