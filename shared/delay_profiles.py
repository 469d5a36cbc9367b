"""Network delay profiles: the one source of truth for the emulator and for generated ``tc netem`` lines.

A :class:`LinkProfile` has one :class:`DirectionProfile` per direction: ``forward`` = operator -> robot
(commands, pongs, operator announcements; the paper's tau_f) and ``backward`` = robot -> operator (video,
telemetry, pings; the paper's tau_b). A direction combines

- a one-way **delay** distribution (:data:`DELAY_KINDS`: constant, normal, uniform, exponential (shifted),
  lognormal (shifted), pareto (shifted, heavy tail), trace replay from a file of measured delays),
- a **loss** model (none, Bernoulli, Gilbert-Elliott bursty loss),
- a **duplication** probability,
- a **reorder** policy: ``"independent"`` (each message gets its own delay, so jitter reorders messages,
  as in the paper: Normal(750 ms, 100 ms) at 100 Hz reorders about half of adjacent commands) or
  ``"in_order"`` (a message is never released before the one sent before it: the release time is the
  maximum of its own draw and the previous release, which shifts the delay distribution upwards),
- **outages** (the link is down for intervals; messages sent during one are lost),
- a **bandwidth** cap (a serialising queue of limited size in front of the delay; tail drop).

File format (JSON, one object; unknown keys are refused)::

    {"name": "paper", "description": "...", "seed": 0,
     "forward":  {"delay": {"kind": "normal", "mean_ms": 750, "std_ms": 100}},
     "backward": {"delay": {"kind": "constant", "delay_ms": 750},
                  "loss": {"kind": "bernoulli", "p": 0.01},
                  "duplicate_p": 0.0, "reorder": "independent",
                  "outages": [{"start_s": 10, "duration_s": 2}],
                  "bandwidth": {"rate_kbit_s": 20000, "queue_bytes": 500000}}}

Omitted direction fields take their defaults (no loss, no duplication, independent delays, no outage, no cap).
Profiles are found by name (:func:`load_profile`): built-in ones (:data:`BUILTIN_PROFILES`, among them the
paper's profile, the default, and the Fig. 7 sweep), then ``shared/profiles/<name>.json``, then a file path.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Callable, ClassVar, Literal, Mapping

import numpy as np

from shared.errors import ConfigError

__all__ = [
    "DelayDistribution",
    "ConstantDelay",
    "NormalDelay",
    "UniformDelay",
    "ExponentialDelay",
    "LognormalDelay",
    "ParetoDelay",
    "TraceDelay",
    "LossModel",
    "NoLoss",
    "BernoulliLoss",
    "GilbertElliottLoss",
    "Outage",
    "Bandwidth",
    "DirectionProfile",
    "LinkProfile",
    "DELAY_KINDS",
    "LOSS_KINDS",
    "BUILTIN_PROFILES",
    "DEFAULT_PROFILE",
    "PROFILE_DIR",
    "FIG7_RTT_S",
    "fig7_profile",
    "profile_names",
    "load_profile",
    "profile_from_dict",
    "profile_from_json",
    "tc_netem_lines",
]

#: where the shipped profile files live (``shared/profiles``, package data: installed with the package)
PROFILE_DIR = Path(__file__).resolve().parent / "profiles"

MAX_DELAY_MS = 60_000.0


def _num(cls: str, name: str, v: Any, lo: float = 0.0, hi: float = MAX_DELAY_MS, *, open_lo: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise ConfigError(f"{cls}.{name} = {v!r} must be a finite number")
    f = float(v)
    if f < lo or f > hi or (open_lo and f == lo):
        bracket = "(" if open_lo else "["
        raise ConfigError(f"{cls}.{name} = {f!r} must be in {bracket}{lo}, {hi}]")
    return f


# ---------------------------------------------------------------------------------------------- delays
@dataclass(frozen=True)
class DelayDistribution:
    """Base of the one-way delay distributions (all in milliseconds)."""

    KIND: ClassVar[str] = ""

    def sample_ms(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` independent delays, shape (n,) [ms], all >= 0."""
        raise NotImplementedError

    @property
    def mean_ms(self) -> float:
        """Mean delay [ms] (analytic where possible)."""
        raise NotImplementedError

    @property
    def std_ms(self) -> float:
        """Standard deviation of the delay [ms]."""
        raise NotImplementedError

    def tc_delay(self) -> tuple[str, str | None]:
        """The ``tc netem delay ...`` arguments and an optional comment on what is approximated."""
        return f"delay {self.mean_ms:.3f}ms {self.std_ms:.3f}ms distribution normal", "approximated by a normal"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.KIND, **asdict(self)}


@dataclass(frozen=True)
class ConstantDelay(DelayDistribution):
    """Every message is delayed by ``delay_ms``."""

    KIND: ClassVar[str] = "constant"
    delay_ms: float = 0.0

    def __post_init__(self) -> None:
        _num("ConstantDelay", "delay_ms", self.delay_ms)

    def sample_ms(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return np.full(n, float(self.delay_ms))

    @property
    def mean_ms(self) -> float:
        return float(self.delay_ms)

    @property
    def std_ms(self) -> float:
        return 0.0

    def tc_delay(self) -> tuple[str, str | None]:
        return f"delay {self.delay_ms:.3f}ms", None


@dataclass(frozen=True)
class NormalDelay(DelayDistribution):
    """Normal(mean_ms, std_ms), negative draws clipped to 0 (negligible when mean >= 3 std)."""

    KIND: ClassVar[str] = "normal"
    mean_ms: float = 750.0
    std_ms: float = 100.0

    def __post_init__(self) -> None:
        _num("NormalDelay", "mean_ms", self.mean_ms)
        _num("NormalDelay", "std_ms", self.std_ms)

    def sample_ms(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return np.maximum(rng.normal(self.mean_ms, self.std_ms, n), 0.0)

    def tc_delay(self) -> tuple[str, str | None]:
        return f"delay {self.mean_ms:.3f}ms {self.std_ms:.3f}ms distribution normal", None


@dataclass(frozen=True)
class UniformDelay(DelayDistribution):
    """Uniform on [low_ms, high_ms]."""

    KIND: ClassVar[str] = "uniform"
    low_ms: float = 0.0
    high_ms: float = 0.0

    def __post_init__(self) -> None:
        _num("UniformDelay", "low_ms", self.low_ms)
        _num("UniformDelay", "high_ms", self.high_ms)
        if self.high_ms < self.low_ms:
            raise ConfigError(f"UniformDelay.high_ms = {self.high_ms} must be >= low_ms = {self.low_ms}")

    def sample_ms(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.uniform(self.low_ms, self.high_ms, n)

    @property
    def mean_ms(self) -> float:
        return 0.5 * (self.low_ms + self.high_ms)

    @property
    def std_ms(self) -> float:
        return (self.high_ms - self.low_ms) / math.sqrt(12.0)

    def tc_delay(self) -> tuple[str, str | None]:
        # netem's default jitter distribution is uniform on [delay - jitter, delay + jitter]
        return f"delay {self.mean_ms:.3f}ms {0.5 * (self.high_ms - self.low_ms):.3f}ms", None


@dataclass(frozen=True)
class ExponentialDelay(DelayDistribution):
    """``base_ms + Exp(mean = scale_ms)``: queueing-type jitter (only ever adds delay)."""

    KIND: ClassVar[str] = "exponential"
    base_ms: float = 0.0
    scale_ms: float = 0.0

    def __post_init__(self) -> None:
        _num("ExponentialDelay", "base_ms", self.base_ms)
        _num("ExponentialDelay", "scale_ms", self.scale_ms)

    def sample_ms(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self.base_ms + rng.exponential(self.scale_ms, n) if self.scale_ms > 0 else np.full(n, self.base_ms)

    @property
    def mean_ms(self) -> float:
        return self.base_ms + self.scale_ms

    @property
    def std_ms(self) -> float:
        return self.scale_ms


@dataclass(frozen=True)
class LognormalDelay(DelayDistribution):
    """``base_ms + exp(Normal(ln median_ms, sigma))``: a heavy right tail."""

    KIND: ClassVar[str] = "lognormal"
    base_ms: float = 0.0
    median_ms: float = 1.0
    sigma: float = 0.5

    def __post_init__(self) -> None:
        _num("LognormalDelay", "base_ms", self.base_ms)
        _num("LognormalDelay", "median_ms", self.median_ms, open_lo=True)
        _num("LognormalDelay", "sigma", self.sigma, 0.0, 3.0)

    def sample_ms(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self.base_ms + rng.lognormal(math.log(self.median_ms), self.sigma, n)

    @property
    def mean_ms(self) -> float:
        return self.base_ms + self.median_ms * math.exp(0.5 * self.sigma**2)

    @property
    def std_ms(self) -> float:
        s2 = self.sigma**2
        return self.median_ms * math.sqrt((math.exp(s2) - 1.0) * math.exp(s2))


@dataclass(frozen=True)
class ParetoDelay(DelayDistribution):
    """``base_ms + scale_ms * (Pareto(alpha) draw)``, i.e. a Lomax tail: P(X > x) = (1 + x / scale)^-alpha.

    Needs alpha > 2 for a finite standard deviation.
    """

    KIND: ClassVar[str] = "pareto"
    base_ms: float = 0.0
    scale_ms: float = 1.0
    alpha: float = 3.0

    def __post_init__(self) -> None:
        _num("ParetoDelay", "base_ms", self.base_ms)
        _num("ParetoDelay", "scale_ms", self.scale_ms, open_lo=True)
        _num("ParetoDelay", "alpha", self.alpha, 2.0, 100.0, open_lo=True)

    def sample_ms(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return np.minimum(self.base_ms + self.scale_ms * rng.pareto(self.alpha, n), MAX_DELAY_MS)

    @property
    def mean_ms(self) -> float:
        return self.base_ms + self.scale_ms / (self.alpha - 1.0)

    @property
    def std_ms(self) -> float:
        a = self.alpha
        return self.scale_ms * math.sqrt(a / ((a - 1.0) ** 2 * (a - 2.0)))

    def tc_delay(self) -> tuple[str, str | None]:
        return f"delay {self.mean_ms:.3f}ms {self.std_ms:.3f}ms distribution pareto", "netem's pareto table"


@dataclass(frozen=True)
class TraceDelay(DelayDistribution):
    """Replay of measured one-way delays.

    Attributes:
        path: file of delays [ms], one number a line (``#`` comments allowed), or a JSON list; relative
            paths are resolved against the profile file's directory.
        delays_ms: the loaded values (filled from ``path`` when the profile is read).
        mode: ``"sequential"`` (in file order, cycling, starting at a seeded random index) or ``"random"``
            (independent draws from the trace's empirical distribution).
    """

    KIND: ClassVar[str] = "trace"
    path: str = ""
    delays_ms: tuple[float, ...] = ()
    mode: Literal["sequential", "random"] = "sequential"

    def __post_init__(self) -> None:
        if not self.delays_ms:
            raise ConfigError(f"TraceDelay: the trace {self.path!r} holds no delays")
        a = np.asarray(self.delays_ms, dtype=np.float64)
        if not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a > MAX_DELAY_MS):
            raise ConfigError(f"TraceDelay: the trace {self.path!r} has delays outside [0, {MAX_DELAY_MS}] ms")
        if self.mode not in ("sequential", "random"):
            raise ConfigError(f"TraceDelay.mode = {self.mode!r} must be 'sequential' or 'random'")

    def sample_ms(self, rng: np.random.Generator, n: int) -> np.ndarray:
        a = np.asarray(self.delays_ms, dtype=np.float64)
        if self.mode == "random":
            return rng.choice(a, n)
        raise ConfigError("sequential trace replay keeps a cursor: use netem.delay_line.DelayLine")

    @property
    def mean_ms(self) -> float:
        return float(np.mean(self.delays_ms))

    @property
    def std_ms(self) -> float:
        return float(np.std(self.delays_ms))

    def tc_delay(self) -> tuple[str, str | None]:
        return (
            f"delay {self.mean_ms:.3f}ms {self.std_ms:.3f}ms distribution normal",
            "trace replay is not expressible in netem: normal with the trace's mean and standard deviation "
            "(or build a custom distribution table with iproute2's maketable)",
        )

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"kind": self.KIND, "mode": self.mode}
        if self.path:
            d["path"] = self.path
        else:
            d["delays_ms"] = list(self.delays_ms)
        return d


DELAY_KINDS: Mapping[str, type[DelayDistribution]] = {
    c.KIND: c
    for c in (ConstantDelay, NormalDelay, UniformDelay, ExponentialDelay, LognormalDelay, ParetoDelay, TraceDelay)
}


def _read_trace(path: str, base_dir: Path | None) -> tuple[float, ...]:
    p = Path(path)
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    if not p.is_file():
        raise ConfigError(f"delay trace file {path!r} not found (looked at {p.name!r} next to the profile)")
    text = p.read_text()
    try:
        if text.lstrip().startswith("["):
            values = [float(x) for x in json.loads(text)]
        else:
            values = [float(line.split("#")[0]) for line in text.splitlines() if line.split("#")[0].strip()]
    except (ValueError, TypeError) as e:
        raise ConfigError(f"delay trace file {path!r}: every line must be one delay in ms ({e})") from e
    return tuple(values)


# ---------------------------------------------------------------------------------------------- loss
@dataclass(frozen=True)
class LossModel:
    """Base of the loss models."""

    KIND: ClassVar[str] = ""

    @property
    def mean_loss(self) -> float:
        """Long-run fraction of messages lost."""
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.KIND, **asdict(self)}


@dataclass(frozen=True)
class NoLoss(LossModel):
    KIND: ClassVar[str] = "none"

    @property
    def mean_loss(self) -> float:
        return 0.0


@dataclass(frozen=True)
class BernoulliLoss(LossModel):
    """Each message is lost independently with probability ``p``."""

    KIND: ClassVar[str] = "bernoulli"
    p: float = 0.0

    def __post_init__(self) -> None:
        _num("BernoulliLoss", "p", self.p, 0.0, 1.0)

    @property
    def mean_loss(self) -> float:
        return float(self.p)


@dataclass(frozen=True)
class GilbertElliottLoss(LossModel):
    """Bursty loss: a two-state Markov chain (Good, Bad), evaluated once per message.

    Attributes:
        p_good_to_bad: probability of moving from Good to Bad at a message.
        p_bad_to_good: probability of moving from Bad to Good at a message (mean burst = 1 / this messages).
        loss_good: loss probability in Good (1 - k in netem's gemodel).
        loss_bad: loss probability in Bad (1 - h in netem's gemodel).
    """

    KIND: ClassVar[str] = "gilbert_elliott"
    p_good_to_bad: float = 0.01
    p_bad_to_good: float = 0.3
    loss_good: float = 0.0
    loss_bad: float = 1.0

    def __post_init__(self) -> None:
        for name in ("p_good_to_bad", "p_bad_to_good", "loss_good", "loss_bad"):
            _num("GilbertElliottLoss", name, getattr(self, name), 0.0, 1.0)
        if self.p_good_to_bad + self.p_bad_to_good == 0:
            raise ConfigError("GilbertElliottLoss: p_good_to_bad and p_bad_to_good cannot both be 0")

    @property
    def stationary_bad(self) -> float:
        """Long-run fraction of messages seen in the Bad state."""
        return self.p_good_to_bad / (self.p_good_to_bad + self.p_bad_to_good)

    @property
    def mean_loss(self) -> float:
        pb = self.stationary_bad
        return (1.0 - pb) * self.loss_good + pb * self.loss_bad


LOSS_KINDS: Mapping[str, type[LossModel]] = {c.KIND: c for c in (NoLoss, BernoulliLoss, GilbertElliottLoss)}


# ---------------------------------------------------------------------------------------------- the rest
@dataclass(frozen=True)
class Outage:
    """The link is down (every message sent is lost) during [start_s, start_s + duration_s), counted from the
    emulator's start (or the profile switch); with ``period_s`` > 0 it repeats every ``period_s``."""

    start_s: float
    duration_s: float
    period_s: float = 0.0

    def __post_init__(self) -> None:
        _num("Outage", "start_s", self.start_s, 0.0, 1e7)
        _num("Outage", "duration_s", self.duration_s, 0.0, 1e7, open_lo=True)
        _num("Outage", "period_s", self.period_s, 0.0, 1e7)
        if self.period_s and self.period_s <= self.duration_s:
            raise ConfigError(f"Outage.period_s = {self.period_s} must exceed duration_s = {self.duration_s}")

    def is_down(self, t_s: float) -> bool:
        """Whether the link is down ``t_s`` seconds after the profile started."""
        if t_s < self.start_s:
            return False
        dt = t_s - self.start_s
        if self.period_s > 0:
            dt = math.fmod(dt, self.period_s)
        return dt < self.duration_s


@dataclass(frozen=True)
class Bandwidth:
    """A bandwidth cap: messages are serialised at ``rate_kbit_s`` through a queue of ``queue_bytes``
    (a message that does not fit is dropped), before the propagation delay."""

    rate_kbit_s: float
    queue_bytes: int = 1_000_000

    def __post_init__(self) -> None:
        _num("Bandwidth", "rate_kbit_s", self.rate_kbit_s, 0.0, 1e8, open_lo=True)
        if isinstance(self.queue_bytes, bool) or not isinstance(self.queue_bytes, int) or self.queue_bytes < 1:
            raise ConfigError(f"Bandwidth.queue_bytes = {self.queue_bytes!r} must be a positive integer")


Reorder = Literal["independent", "in_order"]


@dataclass(frozen=True)
class DirectionProfile:
    """Everything that happens to the messages of one direction (see the module docstring)."""

    delay: DelayDistribution = field(default_factory=ConstantDelay)
    loss: LossModel = field(default_factory=NoLoss)
    duplicate_p: float = 0.0
    reorder: Reorder = "independent"
    outages: tuple[Outage, ...] = ()
    bandwidth: Bandwidth | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.delay, DelayDistribution):
            raise ConfigError(f"delay must be one of {sorted(DELAY_KINDS)}, got {self.delay!r}")
        if not isinstance(self.loss, LossModel):
            raise ConfigError(f"loss must be one of {sorted(LOSS_KINDS)}, got {self.loss!r}")
        _num("DirectionProfile", "duplicate_p", self.duplicate_p, 0.0, 1.0)
        if self.reorder not in ("independent", "in_order"):
            raise ConfigError(f"reorder = {self.reorder!r} must be 'independent' or 'in_order'")

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"delay": self.delay.to_dict()}
        if not isinstance(self.loss, NoLoss):
            d["loss"] = self.loss.to_dict()
        if self.duplicate_p:
            d["duplicate_p"] = self.duplicate_p
        if self.reorder != "independent":
            d["reorder"] = self.reorder
        if self.outages:
            d["outages"] = [asdict(o) for o in self.outages]
        if self.bandwidth is not None:
            d["bandwidth"] = asdict(self.bandwidth)
        return d


@dataclass(frozen=True)
class LinkProfile:
    """A named pair of direction profiles.

    Attributes:
        name: profile name (what ``--profile`` takes).
        forward: operator -> robot (tau_f).
        backward: robot -> operator (tau_b).
        description: one line for humans.
        seed: default seed of the emulator's random generator (the command line can override it).
    """

    name: str
    forward: DirectionProfile = field(default_factory=DirectionProfile)
    backward: DirectionProfile = field(default_factory=DirectionProfile)
    description: str = ""
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.name or len(self.name) > 64:
            raise ConfigError(f"profile name {self.name!r} must have 1 to 64 characters")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"profile seed {self.seed!r} must be a non-negative integer")

    @property
    def round_trip_mean_ms(self) -> float:
        return self.forward.delay.mean_ms + self.backward.delay.mean_ms

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "description": self.description,
            "seed": self.seed,
            "forward": self.forward.to_dict(),
            "backward": self.backward.to_dict(),
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2) + "\n"


# ---------------------------------------------------------------------------------------------- parsing
def _strict(cls_name: str, d: Any, allowed: set[str]) -> dict[str, Any]:
    if not isinstance(d, dict):
        raise ConfigError(f"{cls_name} must be a JSON object, got {type(d).__name__}")
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise ConfigError(f"{cls_name}: unknown key(s) {unknown}; valid keys: {sorted(allowed)}")
    return d


def _build(cls: type, d: dict[str, Any], what: str) -> Any:
    try:
        return cls(**d)
    except TypeError as e:
        raise ConfigError(f"{what}: {e}") from e


def _delay_from_dict(d: Any, base_dir: Path | None) -> DelayDistribution:
    if not isinstance(d, dict) or "kind" not in d:
        raise ConfigError(f"delay must be an object with a 'kind' among {sorted(DELAY_KINDS)}, got {d!r}")
    kind = d["kind"]
    cls = DELAY_KINDS.get(kind)
    if cls is None:
        raise ConfigError(f"unknown delay kind {kind!r}; valid kinds: {sorted(DELAY_KINDS)}")
    names = {f.name for f in fields(cls)}
    body = _strict(f"delay {kind!r}", {k: v for k, v in d.items() if k != "kind"}, names)
    if cls is TraceDelay:
        body = dict(body)
        if "path" in body and "delays_ms" not in body:
            body["delays_ms"] = _read_trace(str(body["path"]), base_dir)
        body["delays_ms"] = tuple(float(x) for x in body.get("delays_ms", ()))
    return _build(cls, body, f"delay {kind!r}")


def _loss_from_dict(d: Any) -> LossModel:
    if not isinstance(d, dict) or "kind" not in d:
        raise ConfigError(f"loss must be an object with a 'kind' among {sorted(LOSS_KINDS)}, got {d!r}")
    cls = LOSS_KINDS.get(d["kind"])
    if cls is None:
        raise ConfigError(f"unknown loss kind {d['kind']!r}; valid kinds: {sorted(LOSS_KINDS)}")
    body = _strict(f"loss {d['kind']!r}", {k: v for k, v in d.items() if k != "kind"}, {f.name for f in fields(cls)})
    return _build(cls, body, f"loss {d['kind']!r}")


def _direction_from_dict(d: Any, base_dir: Path | None, what: str) -> DirectionProfile:
    body = _strict(what, d, {"delay", "loss", "duplicate_p", "reorder", "outages", "bandwidth"})
    kwargs: dict[str, Any] = {}
    if "delay" in body:
        kwargs["delay"] = _delay_from_dict(body["delay"], base_dir)
    if "loss" in body:
        kwargs["loss"] = _loss_from_dict(body["loss"])
    if "duplicate_p" in body:
        kwargs["duplicate_p"] = body["duplicate_p"]
    if "reorder" in body:
        kwargs["reorder"] = body["reorder"]
    if "outages" in body:
        if not isinstance(body["outages"], list):
            raise ConfigError(f"{what}.outages must be a list of {{start_s, duration_s[, period_s]}}")
        kwargs["outages"] = tuple(
            _build(Outage, _strict("outage", o, {"start_s", "duration_s", "period_s"}), "outage")
            for o in body["outages"]
        )
    if body.get("bandwidth") is not None:
        kwargs["bandwidth"] = _build(
            Bandwidth, _strict("bandwidth", body["bandwidth"], {"rate_kbit_s", "queue_bytes"}), "bandwidth"
        )
    return _build(DirectionProfile, kwargs, what)


def profile_from_dict(d: Any, *, base_dir: Path | None = None) -> LinkProfile:
    """Build a :class:`LinkProfile` from its JSON object; raises ConfigError naming the bad field."""
    body = _strict("profile", d, {"name", "description", "seed", "forward", "backward"})
    if "name" not in body:
        raise ConfigError("profile: missing 'name'")
    return LinkProfile(
        name=str(body["name"]),
        description=str(body.get("description", "")),
        seed=body.get("seed", 0),
        forward=_direction_from_dict(body.get("forward", {}), base_dir, "forward"),
        backward=_direction_from_dict(body.get("backward", {}), base_dir, "backward"),
    )


def profile_from_json(text: str | bytes, *, base_dir: Path | None = None) -> LinkProfile:
    """Parse a profile from JSON text."""
    try:
        d = json.loads(text)
    except (ValueError, TypeError) as e:
        raise ConfigError(f"profile is not valid JSON: {e}") from e
    return profile_from_dict(d, base_dir=base_dir)


# ---------------------------------------------------------------------------------------------- built-ins
#: the Fig. 7 sweep: mean round trips [s]; tau_f ~ Normal(tau/2, (2/15) tau/2), tau_b = tau/2 constant
FIG7_RTT_S: tuple[float, ...] = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0)


def fig7_profile(rtt_s: float) -> LinkProfile:
    """The Fig. 7 profile for mean round trip ``rtt_s``: forward Normal(tau/2, (2/15) tau/2), backward tau/2."""
    half_ms = 500.0 * float(rtt_s)
    return LinkProfile(
        name=f"fig7_rtt_{int(round(rtt_s * 1000))}ms",
        description=f"Fig. 7 sweep: round trip {rtt_s:g} s; forward Normal({half_ms:g} ms, {half_ms * 2 / 15:g} ms), "
        f"backward {half_ms:g} ms constant",
        forward=DirectionProfile(delay=NormalDelay(mean_ms=half_ms, std_ms=half_ms * 2.0 / 15.0)),
        backward=DirectionProfile(delay=ConstantDelay(delay_ms=half_ms)),
    )


def _builtins() -> dict[str, LinkProfile]:
    out = {
        "paper": LinkProfile(
            name="paper",
            description="the paper's experiment: forward Normal(750 ms, 100 ms) per message (reorders), "
            "backward 750 ms constant; round trip 1.5 s",
            forward=DirectionProfile(delay=NormalDelay(mean_ms=750.0, std_ms=100.0)),
            backward=DirectionProfile(delay=ConstantDelay(delay_ms=750.0)),
        ),
        "paper_in_order": LinkProfile(
            name="paper_in_order",
            description="the paper's profile with in-order delivery forward (delays shift upwards)",
            forward=DirectionProfile(delay=NormalDelay(mean_ms=750.0, std_ms=100.0), reorder="in_order"),
            backward=DirectionProfile(delay=ConstantDelay(delay_ms=750.0)),
        ),
        "none": LinkProfile(name="none", description="no delay, no loss (the emulator as a plain wire)"),
        "queueing": LinkProfile(
            name="queueing",
            description="queueing-type jitter both ways: 750 ms + Exp(mean 20 ms)",
            forward=DirectionProfile(delay=ExponentialDelay(base_ms=750.0, scale_ms=20.0)),
            backward=DirectionProfile(delay=ExponentialDelay(base_ms=750.0, scale_ms=20.0)),
        ),
        "lossy": LinkProfile(
            name="lossy",
            description="the paper's delays with 2 % bursty loss both ways (Gilbert-Elliott, mean burst 5 messages)",
            forward=DirectionProfile(
                delay=NormalDelay(mean_ms=750.0, std_ms=100.0),
                loss=GilbertElliottLoss(p_good_to_bad=0.004082, p_bad_to_good=0.2, loss_good=0.0, loss_bad=1.0),
            ),
            backward=DirectionProfile(
                delay=ConstantDelay(delay_ms=750.0),
                loss=GilbertElliottLoss(p_good_to_bad=0.004082, p_bad_to_good=0.2, loss_good=0.0, loss_bad=1.0),
            ),
        ),
        "heavy_tail": LinkProfile(
            name="heavy_tail",
            description="a heavy right tail both ways: 700 ms + lognormal (median 40 ms, sigma 0.8)",
            forward=DirectionProfile(delay=LognormalDelay(base_ms=700.0, median_ms=40.0, sigma=0.8)),
            backward=DirectionProfile(delay=LognormalDelay(base_ms=700.0, median_ms=40.0, sigma=0.8)),
        ),
        "outage": LinkProfile(
            name="outage",
            description="the paper's delays and a 2 s outage of both directions every 20 s (first at 10 s)",
            forward=DirectionProfile(
                delay=NormalDelay(mean_ms=750.0, std_ms=100.0), outages=(Outage(10.0, 2.0, 20.0),)
            ),
            backward=DirectionProfile(delay=ConstantDelay(delay_ms=750.0), outages=(Outage(10.0, 2.0, 20.0),)),
        ),
        "wan_capped": LinkProfile(
            name="wan_capped",
            description="the paper's delays with the video direction capped at 8 Mbit/s (250 KB queue)",
            forward=DirectionProfile(delay=NormalDelay(mean_ms=750.0, std_ms=100.0)),
            backward=DirectionProfile(
                delay=ConstantDelay(delay_ms=750.0), bandwidth=Bandwidth(rate_kbit_s=8000.0, queue_bytes=250_000)
            ),
        ),
    }
    for rtt in FIG7_RTT_S:
        p = fig7_profile(rtt)
        out[p.name] = p
    return out


#: the profiles shipped with Prescient, by name (``shared/profiles/<name>.json`` holds the same)
BUILTIN_PROFILES: Mapping[str, LinkProfile] = _builtins()
#: the paper's profile: forward Normal(750 ms, 100 ms), backward 750 ms constant
DEFAULT_PROFILE: LinkProfile = BUILTIN_PROFILES["paper"]


def profile_names() -> list[str]:
    """Names :func:`load_profile` accepts (built-ins and files in ``shared/profiles``)."""
    names = set(BUILTIN_PROFILES)
    if PROFILE_DIR.is_dir():
        names.update(p.stem for p in PROFILE_DIR.glob("*.json"))
    return sorted(names)


def load_profile(name_or_path: str) -> LinkProfile:
    """A profile by name (built-in, then ``shared/profiles/<name>.json``) or from a JSON file path."""
    if name_or_path in BUILTIN_PROFILES:
        return BUILTIN_PROFILES[name_or_path]
    candidates = [PROFILE_DIR / f"{name_or_path}.json", Path(name_or_path)]
    for p in candidates:
        if p.is_file():
            try:
                return profile_from_json(p.read_text(), base_dir=p.parent)
            except ConfigError as e:
                raise ConfigError(f"profile file {p.name!r}: {e}") from e
    raise ConfigError(f"unknown delay profile {name_or_path!r}: not a file, and not one of {profile_names()}")


# ---------------------------------------------------------------------------------------------- tc netem
def _tc_direction(dev: str, d: DirectionProfile) -> list[str]:
    parts: list[str] = []
    notes: list[str] = []
    delay, note = d.delay.tc_delay()
    parts.append(delay)
    if note:
        notes.append(note)
    if isinstance(d.loss, BernoulliLoss) and d.loss.p > 0:
        parts.append(f"loss random {100 * d.loss.p:.4f}%")
    elif isinstance(d.loss, GilbertElliottLoss):
        ge = d.loss
        # netem gemodel p r [1-h [1-k]]: p = Good->Bad, r = Bad->Good, 1-h = loss in Bad, 1-k = loss in Good
        parts.append(
            f"loss gemodel {100 * ge.p_good_to_bad:.4f}% {100 * ge.p_bad_to_good:.4f}% "
            f"{100 * ge.loss_bad:.4f}% {100 * ge.loss_good:.4f}%"
        )
    if d.duplicate_p > 0:
        parts.append(f"duplicate {100 * d.duplicate_p:.4f}%")
    if d.bandwidth is not None:
        parts.append(f"rate {d.bandwidth.rate_kbit_s:.0f}kbit")
        notes.append(f"queue of {d.bandwidth.queue_bytes} bytes: set 'limit' in packets to match your MTU")
    if d.reorder == "in_order":
        notes.append(
            "in-order delivery: netem reorders when jitter is set; kernels >= 3.x keep order only with 'rate' "
            "or a pfifo child qdisc, check your kernel's netem(8)"
        )
    if d.outages:
        notes.append("outages are not expressible in netem: script 'tc qdisc change ... loss 100%' for each outage")
    lines = [f"# {n}" for n in notes]
    lines.append(f"tc qdisc replace dev {dev} root netem {' '.join(parts)}")
    return lines


def tc_netem_lines(profile: LinkProfile, *, operator_dev: str = "eth0", robot_dev: str = "eth0") -> list[str]:
    """The ``tc`` commands giving the same profile with the kernel's netem on two real Linux hosts.

    netem acts on egress: the forward profile goes on the operator host's interface towards the robot, the
    backward profile on the robot host's interface towards the operator. netem delays per packet, not per
    message (a large video frame spans many packets); what netem cannot express is said in ``#`` comments.
    """
    out = [f"# profile {profile.name}: {profile.description}".rstrip(": "), "# on the operator host (forward, tau_f):"]
    out += _tc_direction(operator_dev, profile.forward)
    out.append("# on the robot host (backward, tau_b):")
    out += _tc_direction(robot_dev, profile.backward)
    return out
