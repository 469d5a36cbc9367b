"""Choosing the fixed video playout latency L (the robot's tau_b_hat), once the clock has converged.

Every frame is shown at ``t_capture_ns + theta_ns + L`` on the operator's clock (METHOD.md, "Delays": the
fixed-size jitter buffer turns the stochastic backward delay into the known constant tau_b_hat = L, which the
robot uses in eq. 4 of the paper). L must therefore cover the capture-to-arrival delay

    d_k = t_arrival_ns(k) - (t_capture_ns(k) + theta_ns(k))      [ns, operator clock]

of (almost) every frame. It is chosen from measured delays as

    L = round_up( d_min                                  (deterministic part)
                  + jitter_scale * (quantile_q(d) - d_min) (jitter margin)
                  + offset_sigmas * theta_std_ns           (margin for the offset estimate's uncertainty)
                  + scheduling_margin_ns,                  (the display loop's own wake-up error)
                  rounding_ns )

clamped to [min_latency_ns, max_latency_ns]; or, when the configuration fixes it, ``fixed_latency_ns``.
Only frames whose clock estimate has converged are measured (before that, theta may still move by the whole
delay), and not during a short warm-up after the first of them. Everything here is pure: times come in as
arguments.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from shared.errors import ConfigError

__all__ = ["PlayoutLatencyConfig", "PlayoutLatencyChoice", "choose_playout_latency", "PlayoutLatencySelector"]

_MS = 1_000_000


@dataclass(frozen=True)
class PlayoutLatencyConfig:
    """How L is chosen.

    Attributes:
        fixed_latency_ns: use exactly this L [ns] once the clock has converged (None: measure and choose).
        warmup_ns: frames captured before, or within this time after, the capture of the first converged
            frame seen are not measured [ns]: the first frames of a starting camera can be seconds late (seen
            with the robot station's render process), and with a few hundred samples a high quantile is the
            maximum.
        min_samples: converged frames to measure before choosing [frames].
        min_duration_ns: span of arrival times to measure before choosing [ns].
        quantile: the delay quantile that sets the jitter margin, in (0, 1].
        jitter_scale: factor on (quantile - minimum), >= 1, covering the tail beyond what was observed.
        offset_sigmas: margin in standard deviations of the offset estimate (theta_std_ns) [-].
        scheduling_margin_ns: margin for the display loop's wake-up error [ns].
        rounding_ns: L is rounded up to a multiple of this [ns].
        min_latency_ns, max_latency_ns: bounds of L [ns].
        window: most recent delays kept for the choice [samples].
    """

    fixed_latency_ns: int | None = None
    warmup_ns: int = 500 * _MS
    min_samples: int = 60
    min_duration_ns: int = 2_000 * _MS
    quantile: float = 0.995
    jitter_scale: float = 1.25
    offset_sigmas: float = 3.0
    scheduling_margin_ns: int = 5 * _MS
    rounding_ns: int = 10 * _MS
    min_latency_ns: int = 0
    max_latency_ns: int = 10_000 * _MS
    window: int = 2048

    def __post_init__(self) -> None:
        if self.fixed_latency_ns is not None and not 0 <= self.fixed_latency_ns <= 60_000 * _MS:
            raise ConfigError(f"fixed_latency_ns={self.fixed_latency_ns!r} must be in [0, 60 s] (or None to measure)")
        if self.warmup_ns < 0:
            raise ConfigError(f"warmup_ns={self.warmup_ns!r} must be >= 0")
        if self.min_samples < 2:
            raise ConfigError(f"min_samples={self.min_samples!r} must be >= 2 (a quantile needs samples)")
        if self.min_duration_ns < 0:
            raise ConfigError(f"min_duration_ns={self.min_duration_ns!r} must be >= 0")
        if not 0.0 < self.quantile <= 1.0:
            raise ConfigError(f"quantile={self.quantile!r} must be in (0, 1], e.g. 0.995")
        if not (math.isfinite(self.jitter_scale) and self.jitter_scale >= 1.0):
            raise ConfigError(f"jitter_scale={self.jitter_scale!r} must be a finite number >= 1")
        if not (math.isfinite(self.offset_sigmas) and self.offset_sigmas >= 0.0):
            raise ConfigError(f"offset_sigmas={self.offset_sigmas!r} must be a finite number >= 0")
        if self.scheduling_margin_ns < 0:
            raise ConfigError(f"scheduling_margin_ns={self.scheduling_margin_ns!r} must be >= 0")
        if self.rounding_ns < 1:
            raise ConfigError(f"rounding_ns={self.rounding_ns!r} must be >= 1 ns (1_000_000 rounds to ms)")
        if not 0 <= self.min_latency_ns <= self.max_latency_ns:
            raise ConfigError(
                f"latency bounds [{self.min_latency_ns!r}, {self.max_latency_ns!r}] ns must satisfy 0 <= min <= max"
            )
        if self.window < self.min_samples:
            raise ConfigError(f"window={self.window!r} must be >= min_samples={self.min_samples!r}")


@dataclass(frozen=True)
class PlayoutLatencyChoice:
    """A chosen L and how it was made up (all in ns).

    Attributes:
        latency_ns: L, the playout latency = tau_b_hat [ns].
        deterministic_ns: minimum measured capture-to-arrival delay [ns] (0 when fixed by configuration).
        jitter_margin_ns: jitter_scale * (quantile - minimum) [ns].
        offset_margin_ns: offset_sigmas * theta_std_ns [ns].
        scheduling_margin_ns: display wake-up margin [ns].
        n_samples: delays the choice was made from.
        fixed: True when L came from the configuration.
    """

    latency_ns: int
    deterministic_ns: int
    jitter_margin_ns: int
    offset_margin_ns: int
    scheduling_margin_ns: int
    n_samples: int
    fixed: bool = False


def _round_up(x_ns: float, step_ns: int) -> int:
    return int(math.ceil(x_ns / step_ns - 1e-9)) * step_ns


def choose_playout_latency(
    delays_ns: np.ndarray, theta_std_ns: int, cfg: PlayoutLatencyConfig
) -> PlayoutLatencyChoice:
    """L from measured capture-to-arrival delays (module docstring formula).

    Args:
        delays_ns: shape (n,), n >= 2, capture-to-arrival delays on the operator clock [ns].
        theta_std_ns: one-sigma uncertainty of the clock offset estimate [ns].
        cfg: the choice's parameters.

    Returns:
        The choice, ``latency_ns`` a multiple of ``cfg.rounding_ns`` within the configured bounds.
    """
    d = np.asarray(delays_ns, dtype=np.float64).reshape(-1)
    if d.shape[0] < 2 or not np.all(np.isfinite(d)):
        raise ConfigError(f"need at least 2 finite delays to choose a playout latency, got {d.shape[0]}")
    d_min = float(d.min())
    q = float(np.quantile(d, cfg.quantile, method="higher"))
    jitter = cfg.jitter_scale * (q - d_min)
    offset = cfg.offset_sigmas * max(0, int(theta_std_ns))
    raw = d_min + jitter + offset + cfg.scheduling_margin_ns
    latency = min(max(_round_up(raw, cfg.rounding_ns), cfg.min_latency_ns), cfg.max_latency_ns)
    return PlayoutLatencyChoice(
        latency_ns=int(latency),
        deterministic_ns=int(round(d_min)),
        jitter_margin_ns=int(round(jitter)),
        offset_margin_ns=int(round(offset)),
        scheduling_margin_ns=int(cfg.scheduling_margin_ns),
        n_samples=int(d.shape[0]),
    )


class PlayoutLatencySelector:
    """Measures capture-to-arrival delays of converged frames and chooses L once (pure, no clock of its own).

    Call :meth:`observe` for every arriving frame; :attr:`choice` is None until enough converged frames were
    seen, then stays fixed (a later change is an explicit decision: :meth:`recommend` proposes one from the
    recent delays, and the jitter buffer applies it at a frame boundary).
    """

    def __init__(self, cfg: PlayoutLatencyConfig | None = None) -> None:
        self.cfg = cfg or PlayoutLatencyConfig()
        self._delays: deque[int] = deque(maxlen=self.cfg.window)
        self._first_converged_ns: int | None = None
        self._min_arrival_ns: int | None = None  # span of the measured arrivals (any order)
        self._max_arrival_ns: int | None = None
        self._theta_std_ns = 0
        self._choice: PlayoutLatencyChoice | None = None

    @property
    def choice(self) -> PlayoutLatencyChoice | None:
        """The chosen L, or None while still measuring."""
        return self._choice

    @property
    def n_samples(self) -> int:
        return len(self._delays)

    def delays_ns(self) -> np.ndarray:
        """The kept delays, shape (n,) [ns] (a read-only copy)."""
        a = np.asarray(self._delays, dtype=np.int64)
        a.setflags(write=False)
        return a

    def observe(
        self, *, t_arrival_ns: int, t_capture_ns: int, theta_ns: int, theta_std_ns: int, converged: bool
    ) -> PlayoutLatencyChoice | None:
        """Record one frame's delay; returns the choice when it is made by this call, else None.

        Args:
            t_arrival_ns: operator clock when the frame arrived [ns].
            t_capture_ns: robot clock of the capture [ns].
            theta_ns: the frame's offset estimate, operator clock - robot clock [ns].
            theta_std_ns: its one-sigma uncertainty [ns].
            converged: whether the estimate had converged (unconverged frames are not measured).
        """
        if not converged:
            return None
        t_capture_op = int(t_capture_ns) + int(theta_ns)
        if self._first_converged_ns is None:
            self._first_converged_ns = t_capture_op
        if t_capture_op - self._first_converged_ns < self.cfg.warmup_ns and self.cfg.fixed_latency_ns is None:
            return None
        self._delays.append(int(t_arrival_ns) - (int(t_capture_ns) + int(theta_ns)))
        self._theta_std_ns = max(0, int(theta_std_ns))
        t = int(t_arrival_ns)
        self._min_arrival_ns = t if self._min_arrival_ns is None else min(self._min_arrival_ns, t)
        self._max_arrival_ns = t if self._max_arrival_ns is None else max(self._max_arrival_ns, t)
        if self._choice is not None:
            return None
        if self.cfg.fixed_latency_ns is not None:
            self._choice = PlayoutLatencyChoice(
                latency_ns=int(self.cfg.fixed_latency_ns),
                deterministic_ns=0,
                jitter_margin_ns=0,
                offset_margin_ns=0,
                scheduling_margin_ns=0,
                n_samples=len(self._delays),
                fixed=True,
            )
            return self._choice
        assert self._min_arrival_ns is not None and self._max_arrival_ns is not None
        span = self._max_arrival_ns - self._min_arrival_ns
        if len(self._delays) >= self.cfg.min_samples and span >= self.cfg.min_duration_ns:
            self._choice = choose_playout_latency(self.delays_ns(), self._theta_std_ns, self.cfg)
            return self._choice
        return None

    def recommend(self) -> PlayoutLatencyChoice | None:
        """What L the recent delays call for now (None if too few); does not change :attr:`choice`."""
        if len(self._delays) < self.cfg.min_samples:
            return None
        return choose_playout_latency(self.delays_ns(), self._theta_std_ns, self.cfg)
