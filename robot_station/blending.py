"""Blending from the delayed command to the compensated one, and the safe fallback back to it.

Executed command (METHOD.md, "Prediction and execution", like shared-autonomy policy blending):

    command = (1 - beta) * delayed + beta * compensated,     beta in [0, 1]

Before the task is recognised beta = 0 (the robot executes the delayed command). Once it is recognised, beta
follows a named **strategy** beta = s(x) of the transition progress x in [0, 1]:

- ``"sigmoid"``: the authors' public variant b(x) = 1 / (1 + 4 exp(-18 (x - 0.2))), rescaled to
  (b(x) - b(0)) / (b(1) - b(0)) so that it starts exactly at 0 and ends exactly at 1 (b(0) = 0.0068 otherwise
  makes a small jump when blending starts); it reaches 0.95 at x = 0.44;
- ``"linear"``: x;
- ``"smoothstep"``: the minimum-jerk profile 10 x^3 - 15 x^4 + 6 x^5 (zero slope at both ends);
- ``"step"``: 1 for every x > 0 (no transition; the rate limiter alone bounds the catch-up).

The progress x is the time since the transition started over ``transition_s`` (``progress="elapsed"``), or the
phase of the executed instant in the recognised motion (``progress="phase"``, the public variant's choice).

**Fallback** to the delayed command (beta ramps linearly to 0 over ``fallback_s``, never a jump) when
(:func:`fallback_reason`, first match wins): the motion is not recognised (``"not_recognized"``), the robot runs
uncompensated (``"uncompensated"``: clock or playout latency unknown), recognition confidence is below
``min_confidence`` (``"confidence"``), the novelty signal fires (``"novelty"``: novelty >= ``novelty_threshold``),
or the received commands diverge from what was predicted for their instants by more than ``divergence_m`` (hand
distance) on ``divergence_min_count`` consecutive samples (``"divergence"``). A transition that restarts after a
fallback starts from the current beta, so beta is continuous at every switch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Literal, Mapping

from shared.errors import ConfigError
from shared.min_jerk import min_jerk_profile

__all__ = [
    "BLEND_STRATEGIES",
    "blend_strategy",
    "sigmoid_blend",
    "linear_blend",
    "smoothstep_blend",
    "step_blend",
    "BlendConfig",
    "fallback_reason",
    "std_gate",
    "Blender",
]


def _sigmoid_raw(x: float) -> float:
    return 1.0 / (1.0 + 4.0 * math.exp(-18.0 * (x - 0.2)))


_S0 = _sigmoid_raw(0.0)
_S1 = _sigmoid_raw(1.0)


def _clip01(x: float) -> float:
    return 0.0 if x <= 0.0 else 1.0 if x >= 1.0 else float(x)


def sigmoid_blend(x: float) -> float:
    """The rescaled METHOD.md sigmoid: (b(x) - b(0)) / (b(1) - b(0)), b(x) = 1 / (1 + 4 exp(-18 (x - 0.2))),
    x clipped to [0, 1]."""
    return (_sigmoid_raw(_clip01(x)) - _S0) / (_S1 - _S0)


def linear_blend(x: float) -> float:
    """beta = x clipped to [0, 1]."""
    return _clip01(x)


def smoothstep_blend(x: float) -> float:
    """beta = 10 x^3 - 15 x^4 + 6 x^5 (minimum-jerk), x clipped to [0, 1]."""
    return float(min_jerk_profile(_clip01(x)))


def step_blend(x: float) -> float:
    """beta = 1 for x > 0, 0 otherwise."""
    return 1.0 if x > 0.0 else 0.0


#: name -> beta(x), x in [0, 1] the transition progress; each is 0 at x <= 0, 1 at x >= 1, non-decreasing
BLEND_STRATEGIES: Mapping[str, Callable[[float], float]] = {
    "sigmoid": sigmoid_blend,
    "linear": linear_blend,
    "smoothstep": smoothstep_blend,
    "step": step_blend,
}


def blend_strategy(name: str) -> Callable[[float], float]:
    """The strategy called ``name``; :class:`ConfigError` listing the valid names otherwise."""
    try:
        return BLEND_STRATEGIES[name]
    except KeyError:
        raise ConfigError(f"unknown blending strategy {name!r}; valid: {', '.join(BLEND_STRATEGIES)}") from None


@dataclass(frozen=True)
class BlendConfig:
    """Blending and fallback parameters.

    Attributes:
        strategy: a name of :data:`BLEND_STRATEGIES`.
        progress: ``"elapsed"`` (x = time since the transition started / ``transition_s``) or ``"phase"``
            (x = phase of the executed instant in the recognised motion).
        transition_s: duration of the delayed-to-compensated transition with ``progress="elapsed"`` [s]
            (the paper's synchronisation phase lasts about 2 s at 1.5 s round trip; 0.3 s here: the rate limiter
            bounds the catch-up anyway, and a 2 s blend kept the lagging delayed command in the reference for
            about 0.9 s more, docs/compensation/README.md).
        fallback_s: time for beta to ramp from 1 down to 0 on a fallback [s] (> 0: no jump).
        min_confidence: recognition confidence below which the robot falls back [probability].
        novelty_threshold: novelty at or above which the robot falls back [-] (1 = the calibrated threshold).
        divergence_m: hand distance between a received command and what was predicted for its instant above
            which a sample counts as divergent [m].
        divergence_min_count: consecutive divergent samples that trigger the fallback.
        fallback_profile: shape of the ramp down on a fallback: ``"linear"`` (constant rate 1 / fallback_s)
            or ``"smoothstep"`` (minimum jerk from the beta it had to 0 in ``fallback_s``: the rate of beta, hence
            the velocity of the blended reference, changes continuously when the fallback starts).
        std_gate_m: ``(std_full_m, std_zero_m)``: beta may reach 1 only while the prediction's hand std at the
            executed instant is at most ``std_full_m`` and is held at 0 from ``std_zero_m`` on [m], minimum-jerk
            in between (:func:`std_gate`); None: no gate (the schedule alone).
    """

    strategy: str = "sigmoid"
    progress: Literal["elapsed", "phase"] = "elapsed"
    transition_s: float = 0.3
    fallback_s: float = 0.5
    min_confidence: float = 0.6
    novelty_threshold: float = 1.0
    divergence_m: float = 0.10
    divergence_min_count: int = 5
    fallback_profile: Literal["linear", "smoothstep"] = "linear"
    std_gate_m: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        blend_strategy(self.strategy)
        if self.progress not in ("elapsed", "phase"):
            raise ConfigError(f"progress must be 'elapsed' or 'phase', got {self.progress!r}")
        for name in ("transition_s", "fallback_s", "divergence_m", "novelty_threshold"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.min_confidence <= 1.0:
            raise ConfigError(f"min_confidence must be in [0, 1], got {self.min_confidence!r}")
        if self.divergence_min_count < 1:
            raise ConfigError(f"divergence_min_count must be >= 1, got {self.divergence_min_count!r}")
        if self.fallback_profile not in ("linear", "smoothstep"):
            raise ConfigError(f"fallback_profile must be 'linear' or 'smoothstep', got {self.fallback_profile!r}")
        if self.std_gate_m is not None:
            g = tuple(float(x) for x in self.std_gate_m)
            if len(g) != 2 or not 0.0 < g[0] < g[1] or not all(math.isfinite(x) for x in g):
                raise ConfigError(f"std_gate_m must be (std_full_m, std_zero_m) with 0 < full < zero, got {self.std_gate_m!r}")
            object.__setattr__(self, "std_gate_m", g)


def fallback_reason(
    config: BlendConfig,
    *,
    recognized: bool,
    compensated: bool,
    confidence: float,
    novelty: float,
    diverged: bool,
) -> str:
    """Why the robot must execute the delayed command now (``""``: it may blend in the prediction).

    Args:
        recognized: a task has been recognised for the current motion.
        compensated: the eq. 4 timing is available (theta converged, L announced).
        confidence: recognition confidence [probability].
        novelty: novelty signal (>= ``novelty_threshold`` fires; NaN counts as not firing).
        diverged: the divergence rule fired for the current recognition.
    """
    if not recognized:
        return "not_recognized"
    if not compensated:
        return "uncompensated"
    if not confidence >= config.min_confidence:
        return "confidence"
    if novelty >= config.novelty_threshold:
        return "novelty"
    if diverged:
        return "divergence"
    return ""


def std_gate(std_m: float | None, gate_m: tuple[float, float]) -> float:
    """The bound the prediction's confidence puts on beta: 1 at std <= full, 0 at std >= zero, minimum-jerk
    (smoothstep) in between; 0 for a missing (None / NaN) std.

    Args:
        std_m: predicted hand std at the executed instant [m].
        gate_m: ``(std_full_m, std_zero_m)`` [m].
    """
    if std_m is None or not math.isfinite(std_m):
        return 0.0
    full, zero = gate_m
    return 1.0 - smoothstep_blend((float(std_m) - full) / (zero - full))


class Blender:
    """The blend weight over time: transitions in with the strategy, falls back with a ramp.

    beta = min(schedule, cap), both continuous in time:

    - the **schedule** follows the strategy while engaged (from the beta it had when the transition
      (re)started), never decreasing while engaged, and ramps down to 0 over ``fallback_s`` on a fallback
      (``fallback_profile``: linear, or the minimum-jerk smoothstep, whose rate starts and ends at 0);
    - the **cap** is the confidence gate of :func:`std_gate` (1 when no gate is configured); the value used
      moves towards the gate's value by at most ``1 / fallback_s`` per second, so a sudden change of the
      predicted std (a re-recognition) cannot make beta jump.

    Pure: :meth:`step` is given the tick time, whether the prediction may be used and its std.
    """

    def __init__(self, config: BlendConfig = BlendConfig()) -> None:
        self.config = config
        self._strategy = blend_strategy(config.strategy)
        self.reset()

    def reset(self) -> None:
        """beta = 0, no transition running."""
        self.beta = 0.0
        self._sched = 0.0
        self._cap = 1.0
        self._engaged = False
        self._t_start_ns = 0
        self._beta_start = 0.0
        self._t_fall_ns: int | None = None  # when the current fallback started (None while engaged)
        self._fall_from = 0.0
        self._t_last_ns: int | None = None

    @property
    def engaged(self) -> bool:
        return self._engaged

    @property
    def cap(self) -> float:
        """The confidence gate's current bound on beta (1 without a gate)."""
        return self._cap

    def step(self, now_ns: int, *, engage: bool, phase: float | None = None, std_m: float | None = None) -> float:
        """Advance to ``now_ns`` [ns] and return beta.

        Args:
            now_ns: tick time [ns] (non-decreasing).
            engage: True when :func:`fallback_reason` is empty (transition towards 1), False to fall back.
            phase: phase of the executed instant in [0, 1] (used with ``progress="phase"``).
            std_m: the prediction's hand std at the executed instant [m] (used with ``std_gate_m``; None or
                NaN: no prediction, the gate closes).
        """
        c = self.config
        dt_s = 0.0 if self._t_last_ns is None else max(0.0, (now_ns - self._t_last_ns) * 1e-9)
        self._t_last_ns = int(now_ns)
        if engage:
            self._t_fall_ns = None
            if not self._engaged:
                self._engaged = True
                self._t_start_ns = int(now_ns)
                self._beta_start = self._sched
            if c.progress == "phase":
                x = 0.0 if phase is None or not math.isfinite(phase) else float(phase)
            else:
                x = (now_ns - self._t_start_ns) * 1e-9 / c.transition_s
            target = self._beta_start + (1.0 - self._beta_start) * self._strategy(x)
            # never decrease while engaged (phase may step back after a re-recognition)
            self._sched = max(self._sched, min(1.0, target))
        else:
            if self._t_fall_ns is None:
                self._t_fall_ns = int(now_ns)
                self._fall_from = self._sched
            self._engaged = False
            if c.fallback_profile == "smoothstep":
                x = (now_ns - self._t_fall_ns) * 1e-9 / c.fallback_s
                self._sched = min(self._sched, self._fall_from * (1.0 - smoothstep_blend(x)))
            else:
                self._sched = max(0.0, self._sched - dt_s / c.fallback_s)
        if c.std_gate_m is not None:
            gate = std_gate(std_m, c.std_gate_m)
            step_max = dt_s / c.fallback_s
            self._cap = min(max(gate, self._cap - step_max), self._cap + step_max)
        self.beta = min(self._sched, self._cap)
        return self.beta
