"""The explicit plug point between what the robot has received and what it executes.

Each tick the station calls the active :class:`ReferencePolicy` once with the commands received since the
previous tick (already decoded and validated) and the timing facts (clock offset theta, the operator's playout
latency L), and executes the reference it returns. Without the predictor the station runs
:class:`DelayedPolicy`, the paper's "delayed" mode: it executes the newest valid command as it arrives. The
delay-compensating policy (``robot_station.prescient_policy.PrescientPolicy``: prediction, eq. 4 and blending)
implements the same ``step`` signature and is registered in :data:`POLICIES` as ``"prescient"``; nothing else in
the station changes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Protocol, Sequence

import numpy as np

from shared.errors import ConfigError

__all__ = [
    "IncomingCommand",
    "PolicyResult",
    "ReferencePolicy",
    "DelayedPolicy",
    "POLICIES",
    "make_policy",
    "source_label",
]


@dataclass(frozen=True, eq=False)
class IncomingCommand:
    """A command as the policy sees it (already decoded and validated).

    Attributes:
        seq: operator sequence number.
        t_operator_ns: operator clock when sampled [ns].
        values: (N_CHANNELS,) CHANNEL_NAMES order, robot frame, SI units.
        t_arrival_ns: robot clock at arrival [ns].
        run: public tag of the operator run that sent it ("" when unknown).
    """

    seq: int
    t_operator_ns: int
    values: np.ndarray
    t_arrival_ns: int
    run: str = ""


@dataclass(frozen=True)
class PolicyResult:
    """One tick's decision (the same shape as the prescient policy's output).

    Attributes:
        values: the reference to execute (N_CHANNELS,), or None when there is nothing to execute yet.
        info: scalar facts for telemetry (``blend_weight``, ``tau_f_s``, ...).
    """

    values: np.ndarray | None
    info: dict[str, Any] = field(default_factory=dict)


class ReferencePolicy(Protocol):
    """Turns the received command stream into the reference executed each tick."""

    name: str

    def step(self, now_ns: int, received: Sequence[IncomingCommand], *, theta_ns: int | None,
             theta_converged: bool, playout_latency_ns: int | None) -> Any:  # fmt: skip
        """One tick at robot time ``now_ns`` [ns]; returns an object with ``values`` ((N,) or None) and ``info``.

        Args:
            received: commands received since the previous tick, in arrival order.
            theta_ns: clock offset estimate (operator clock = robot clock + theta) [ns], or None.
            theta_converged: whether theta may be used.
            playout_latency_ns: the operator's fixed playout latency L = tau_b_hat [ns], or None until announced.
        """


class DelayedPolicy:
    """The paper's "delayed" mode: execute the newest command (highest sequence number) as it arrives.

    Commands arriving out of order (a sequence number at or below the newest already held) are stale and ignored.
    """

    name = "delayed"

    def __init__(self) -> None:
        self._newest: IncomingCommand | None = None
        self.stale_ignored = 0

    def step(self, now_ns: int, received: Sequence[IncomingCommand], *, theta_ns: int | None = None,
             theta_converged: bool = False, playout_latency_ns: int | None = None) -> PolicyResult:  # fmt: skip
        for c in received:
            if self._newest is not None and c.seq <= self._newest.seq:
                self.stale_ignored += 1
                continue
            self._newest = c
        if self._newest is None:
            return PolicyResult(None, {"blend_weight": 0.0})
        c = self._newest
        info: dict[str, Any] = {"blend_weight": 0.0, "command_age_ms": (now_ns - c.t_arrival_ns) * 1e-6}
        if theta_ns is not None and theta_converged:
            info["tau_f_s"] = (now_ns + theta_ns - c.t_operator_ns) * 1e-9
        if playout_latency_ns is not None:
            info["tau_b_hat_s"] = playout_latency_ns * 1e-9
        return PolicyResult(np.asarray(c.values, dtype=float), info)


def _prescient(library_path: str | None = None, **kwargs: Any) -> ReferencePolicy:
    if not library_path:
        raise ConfigError("the prescient policy needs a trained task library: pass --library PATH (teleop train)")
    from robot_station.prediction.task_library import TaskLibrary
    from robot_station.prescient_policy import PrescientPolicy

    return PrescientPolicy(TaskLibrary.load(library_path), **kwargs)


#: policies by name; each factory takes keyword options (e.g. ``library_path`` for ``"prescient"``)
POLICIES: Mapping[str, Callable[..., ReferencePolicy]] = {"delayed": DelayedPolicy, "prescient": _prescient}


def make_policy(name: str, **options: Any) -> ReferencePolicy:
    """A new policy instance by name; raises ConfigError listing the valid names."""
    try:
        factory = POLICIES[name]
    except KeyError:
        raise ConfigError(f"unknown reference policy {name!r}; valid: {', '.join(POLICIES)}") from None
    p = factory(**options)
    if not callable(getattr(p, "step", None)):
        raise ConfigError(f"policy {name!r} does not implement ReferencePolicy.step")
    return p


def source_label(policy_name: str, info: Mapping[str, Any]) -> str:
    """Telemetry label of a policy output: ``"delayed"``, ``"compensated"`` or ``"blend"`` from its blend weight."""
    beta = info.get("blend_weight")
    if not isinstance(beta, (int, float)):
        return policy_name
    if beta <= 0.0:
        return "delayed"
    if beta >= 1.0:
        return "compensated"
    return "blend"
