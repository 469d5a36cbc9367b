"""Delays simulated in one process: the operator's stream, per-message forward delays, the robot's 100 Hz ticks.

This is the fast mode of the compensation experiment: the same :class:`~robot_station.prescient_policy.
PrescientPolicy` code the station runs, fed exactly as the station feeds it (each tick receives the commands
whose arrival time has passed, in arrival order), with the network replaced by drawn delays.

Clocks: operator clock = robot clock + ``theta_true_ns``. The operator stamps command i at operator time
``t0_operator_ns + t_s[i]``; it arrives at robot time ``stamp - theta_true + forward_delay[i]``. The robot ticks
every ``dt_s`` on its own clock and uses ``theta_est_ns`` (the estimate; equal to the truth unless an error is
injected) and the announced playout latency L.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from tqdm import tqdm

from robot_station.prescient_policy import PolicyOutput
from shared.errors import ConfigError

__all__ = ["SimCommand", "SimulatedRun", "forward_delays_s", "simulate_policy"]


@dataclass(frozen=True)
class SimCommand:
    """A command as the robot receives it (the fields of ``ReceivedCommand`` the policy reads)."""

    seq: int
    t_operator_ns: int
    values: np.ndarray
    t_arrival_ns: int


@dataclass(frozen=True)
class SimulatedRun:
    """What the robot executed, tick by tick.

    Attributes:
        t_robot_ns: tick times, robot clock, shape (k,) [ns].
        executed: executed references, shape (k, C) (NaN rows before the first command).
        blend_weight: beta per tick, shape (k,).
        info: the policy's info dict of every tick.
        theta_true_ns: the injected offset (operator clock - robot clock) [ns].
        theta_est_ns: the offset the robot used [ns].
        playout_latency_ns: L [ns] (None: uncompensated run).
        t0_operator_ns: operator time of the stream's first sample [ns].
    """

    t_robot_ns: np.ndarray
    executed: np.ndarray
    blend_weight: np.ndarray
    info: list[dict[str, Any]]
    theta_true_ns: int
    theta_est_ns: int
    playout_latency_ns: int | None
    t0_operator_ns: int


def forward_delays_s(n: int, mean_s: float, sd_s: float, rng: np.random.Generator) -> np.ndarray:
    """Per-message forward delays [s], shape (n,): Normal(mean, sd) clipped at 0 (METHOD.md, "Delays")."""
    if mean_s < 0 or sd_s < 0:
        raise ConfigError(f"delay mean and sd must be >= 0, got {mean_s!r}, {sd_s!r}")
    return np.maximum(rng.normal(mean_s, sd_s, n), 0.0) if sd_s > 0 else np.full(n, float(mean_s))


def simulate_policy(
    step: Callable[..., PolicyOutput],
    t_s: np.ndarray,
    values: np.ndarray,
    forward_delay_s: np.ndarray,
    *,
    theta_true_ns: int,
    theta_est_ns: int | None = None,
    theta_converged: bool = True,
    playout_latency_ns: int | None,
    dt_s: float = 0.01,
    t0_operator_ns: int = 1_000_000_000_000,
    extra_s: float | None = None,
    corrupt: Callable[[int, np.ndarray], np.ndarray] | None = None,
    progress: bool = False,
) -> SimulatedRun:
    """Run a policy's ``step`` over an operator stream with simulated forward delays.

    Args:
        step: the policy's tick function (``PrescientPolicy.step``).
        t_s: operator sample times from the stream start, shape (n,) [s].
        values: commands, shape (n, C).
        forward_delay_s: one forward delay per command, shape (n,) [s].
        theta_true_ns: operator clock - robot clock [ns].
        theta_est_ns: the robot's estimate (default: the truth).
        theta_converged: passed to the policy.
        playout_latency_ns: the announced L [ns] (None: the robot never compensates).
        dt_s: robot tick [s].
        t0_operator_ns: operator time of the first sample [ns].
        extra_s: ticks continue this long after the last sample is sent (default: max delay + L + 0.5 s).
        corrupt: optional ``(seq, values) -> values`` applied on the wire (to inject bad commands).
        progress: show a progress bar.
    """
    t = np.asarray(t_s, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    d = np.asarray(forward_delay_s, dtype=np.float64)
    if not (t.ndim == 1 and v.shape[0] == t.shape[0] and d.shape == t.shape):
        raise ConfigError(f"t_s {t.shape}, values {v.shape} and forward_delay_s {d.shape} must agree")
    theta_est = theta_true_ns if theta_est_ns is None else int(theta_est_ns)
    stamp = t0_operator_ns + np.round(t * 1e9).astype(np.int64)
    arrival = stamp - int(theta_true_ns) + np.round(d * 1e9).astype(np.int64)
    order = np.argsort(arrival, kind="stable")
    lat_s = 0.0 if playout_latency_ns is None else playout_latency_ns * 1e-9
    extra = float(np.max(d) + lat_s + 0.5) if extra_s is None else float(extra_s)
    dt_ns = int(round(dt_s * 1e9))
    t_first = int(stamp[0] - theta_true_ns)
    n_ticks = int(np.ceil((t[-1] - t[0] + extra) / dt_s)) + 1
    ticks = t_first + dt_ns * np.arange(n_ticks, dtype=np.int64)
    executed = np.full((n_ticks, v.shape[1]), np.nan)
    beta = np.zeros(n_ticks)
    infos: list[dict[str, Any]] = []
    j = 0
    for k in tqdm(range(n_ticks), desc="robot ticks", disable=not progress, unit="tick", leave=False):
        now = int(ticks[k])
        batch = []
        while j < order.shape[0] and arrival[order[j]] <= now:
            i = int(order[j])
            vals = v[i] if corrupt is None else corrupt(i, v[i].copy())
            batch.append(SimCommand(seq=i, t_operator_ns=int(stamp[i]), values=vals, t_arrival_ns=int(arrival[i])))
            j += 1
        out = step(now, batch, theta_ns=theta_est, theta_converged=theta_converged, playout_latency_ns=playout_latency_ns)
        if out.values is not None:
            executed[k] = out.values
        beta[k] = out.info.get("blend_weight", 0.0)
        infos.append(out.info)
    return SimulatedRun(
        t_robot_ns=ticks,
        executed=executed,
        blend_weight=beta,
        info=infos,
        theta_true_ns=int(theta_true_ns),
        theta_est_ns=theta_est,
        playout_latency_ns=playout_latency_ns,
        t0_operator_ns=int(t0_operator_ns),
    )
