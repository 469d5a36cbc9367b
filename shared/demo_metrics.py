"""The demo's two figures from what the stations recorded (pure: arrays in, numbers out).

Both figures use the distance per hand, averaged over the two hands, as RMS over a motion's window, then the
mean over motions (per task and overall). Windows are the operator's motions [motion start, motion end] in
session time (operator time minus the operator time of the stream's first sample).

* ``compensation_error_cm`` (the paper's tracking error, from references): the hand references the robot
  executes at robot time t against the operator's actual hand command, linearly interpolated between its 100 Hz
  samples, at operator time t + theta_true + L for the compensated run (the lead eq. 4 is meant to give) and at
  t + theta_true for the uncompensated run (no shift: it lags by about tau_f). theta_true is the injected offset
  (operator clock - robot clock). This is :func:`robot_station.experiments.scoring.score_motions`, reused: the
  recordings are turned into its ``Session`` and ``SimulatedRun``.
* ``sync_error_cm`` (what the operator perceives, operator side only, no clock conversion): at each display
  event of the reference camera played out at the fixed latency (a new frame shown, or during a freeze the
  moment the missing frame would have been shown), the distance between the robot's actual hand positions
  carried by the frame on screen and the operator's hand command in force at that moment (the newest one sent
  at or before it). It includes the controller's tracking error.

"After the transition" starts at the first tick of the compensated run where the blend weight reaches 0.95
(converted to session time through theta_true + L), and is applied to the uncompensated run of the same motion
too (at the same session time); for the sync error the same instant is used on the display clock (shifted by
the robot's theta error). A motion whose weight never reaches 0.95 is counted in the "including" figure only
and listed. Fallback ticks count. Comparison instants past the last command sent (the last L of a run: no
reference yet) are left out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from robot_station.experiments.scoring import score_motions
from robot_station.experiments.session import Session, SessionSegment
from robot_station.experiments.simulated_link import SimulatedRun
from shared.channels import CHANNEL_NAMES, LEFT_HAND, RIGHT_HAND, channel_indices
from shared.errors import ValidationError

__all__ = [
    "CommandStream",
    "ExecutedStream",
    "DisplayStream",
    "DemoMotionScore",
    "reference_errors_cm",
    "display_errors_cm",
    "score_demo",
    "summarise_demo",
]

_L = channel_indices(LEFT_HAND)
_R = channel_indices(RIGHT_HAND)


@dataclass(frozen=True, eq=False)
class CommandStream:
    """The operator's commands as sent.

    Attributes:
        t_operator_ns: send times, operator clock, increasing, shape (n,) [ns].
        values: shape (n, N_CHANNELS), :data:`shared.channels.CHANNEL_NAMES` order [m, rad].
        t0_operator_ns: operator time of the stream's first sample (session time 0) [ns].
    """

    t_operator_ns: np.ndarray
    values: np.ndarray
    t0_operator_ns: int

    def __post_init__(self) -> None:
        t, v = np.asarray(self.t_operator_ns), np.asarray(self.values)
        if t.ndim != 1 or v.shape != (t.shape[0], len(CHANNEL_NAMES)) or t.shape[0] < 2:
            raise ValidationError(f"commands need t (n,) and values (n, {len(CHANNEL_NAMES)}) with n >= 2; "
                                  f"got {t.shape} and {v.shape}", reason="shape")  # fmt: skip
        if np.any(np.diff(t) <= 0):
            raise ValidationError("command times must increase", reason="order")

    @property
    def session_t_s(self) -> np.ndarray:
        return (np.asarray(self.t_operator_ns, dtype=np.int64) - int(self.t0_operator_ns)) * 1e-9

    def in_force_at(self, t_ns: np.ndarray) -> np.ndarray:
        """The newest command sent at or before each of ``t_ns`` (NaN rows before the first), (m, N_CHANNELS)."""
        i = np.searchsorted(np.asarray(self.t_operator_ns), np.asarray(t_ns), side="right") - 1
        out = np.asarray(self.values, dtype=np.float64)[np.clip(i, 0, None)].copy()
        out[i < 0] = np.nan
        return out


@dataclass(frozen=True, eq=False)
class ExecutedStream:
    """What the robot executed, tick by tick (from its 100 Hz telemetry).

    Attributes:
        t_robot_ns: tick times, robot clock, shape (k,) [ns].
        reference: executed references, shape (k, N_CHANNELS).
        blend_weight: beta per tick, shape (k,) (0 where the policy reports none).
        info: the policy's info dict of every tick (``fallback_reason`` is read).
    """

    t_robot_ns: np.ndarray
    reference: np.ndarray
    blend_weight: np.ndarray
    info: Sequence[Mapping[str, Any]]


@dataclass(frozen=True, eq=False)
class DisplayStream:
    """Display events of the reference camera played out at the fixed latency.

    Attributes:
        t_display_ns: display times, operator clock, shape (m,) [ns].
        l_hand, r_hand: achieved hand positions carried by the frame on screen, shape (m, 3) [m].
        freeze: the event repeated the last frame because the next one was missing, shape (m,).
    """

    t_display_ns: np.ndarray
    l_hand: np.ndarray
    r_hand: np.ndarray
    freeze: np.ndarray


def reference_errors_cm(executed: ExecutedStream, commands: CommandStream, shift_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """Hand error of each executed reference against the command at operator time t_robot + ``shift_ns``.

    Returns:
        (session time of the comparison instant (k,) [s], mean over the two hands of the distance (k,) [cm];
        NaN outside the span of the commands sent).
    """
    s = (np.asarray(executed.t_robot_ns, dtype=np.int64) + int(shift_ns) - int(commands.t0_operator_ns)) * 1e-9
    ts = commands.session_t_s
    v = np.asarray(commands.values, dtype=np.float64)
    cmd = np.stack([np.interp(s, ts, v[:, j]) for j in range(v.shape[1])], axis=1)
    ref = np.asarray(executed.reference, dtype=np.float64)
    e = 50.0 * (np.linalg.norm(ref[:, _L] - cmd[:, _L], axis=1) + np.linalg.norm(ref[:, _R] - cmd[:, _R], axis=1))
    e[(s < ts[0]) | (s > ts[-1])] = np.nan
    return s, e


def display_errors_cm(display: DisplayStream, commands: CommandStream) -> tuple[np.ndarray, np.ndarray]:
    """Sync error of each display event: shown achieved hands vs the command in force at display time.

    Returns:
        (session time of the display (m,) [s], mean over the two hands (m,) [cm]; NaN before the first command
        and after the last one).
    """
    t = np.asarray(display.t_display_ns, dtype=np.int64)
    cmd = commands.in_force_at(t)
    e = 50.0 * (np.linalg.norm(np.asarray(display.l_hand) - cmd[:, _L], axis=1)
                + np.linalg.norm(np.asarray(display.r_hand) - cmd[:, _R], axis=1))  # fmt: skip
    e[t > np.asarray(commands.t_operator_ns)[-1]] = np.nan
    return (t - int(commands.t0_operator_ns)) * 1e-9, e


@dataclass(frozen=True)
class DemoMotionScore:
    """Both figures of one motion [cm].

    Attributes:
        name, task: the motion.
        reached_after: the compensated run's blend weight reached 0.95 during the motion.
        t_after_s: session time where "after the transition" starts (None if never reached) [s].
        compensation_cm: {"compensated"|"uncompensated": {"including_transition"|"after_transition": RMS}}.
        sync_cm: the same for the sync error.
        fallback_ticks, n_ticks: ticks of the motion's window spent in fallback / in all (compensated run).
        display_events: display events in the motion's window, compensated and uncompensated.
    """

    name: str
    task: str | None
    reached_after: bool
    t_after_s: float | None
    compensation_cm: dict[str, dict[str, float | None]]
    sync_cm: dict[str, dict[str, float | None]]
    fallback_ticks: int
    n_ticks: int
    display_events: dict[str, int]


def _rms(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def _as_run(ex: ExecutedStream, *, theta_true_ns: int, theta_est_ns: int, latency_ns: int | None,
            t0_operator_ns: int) -> SimulatedRun:  # fmt: skip
    return SimulatedRun(
        t_robot_ns=np.asarray(ex.t_robot_ns, dtype=np.int64), executed=np.asarray(ex.reference, dtype=np.float64),
        blend_weight=np.asarray(ex.blend_weight, dtype=np.float64), info=[dict(i) for i in ex.info],
        theta_true_ns=int(theta_true_ns), theta_est_ns=int(theta_est_ns), playout_latency_ns=latency_ns,
        t0_operator_ns=int(t0_operator_ns),
    )  # fmt: skip


def score_demo(
    segments: Sequence[SessionSegment],
    commands: tuple[CommandStream, CommandStream],
    executed: tuple[ExecutedStream, ExecutedStream],
    display: tuple[DisplayStream, DisplayStream],
    *,
    theta_true_ns: int,
    theta_est_ns: tuple[int, int],
    playout_latency_ns: int,
    beta_after: float = 0.95,
) -> list[DemoMotionScore]:
    """Score every motion of the compensated (index 0) and uncompensated (index 1) runs (module docstring).

    Args:
        segments: the motions in session time (same for both runs).
        commands, executed, display: per run.
        theta_true_ns: the injected offset, operator clock - robot clock [ns].
        theta_est_ns: the robot's estimate in each run [ns] (only moves the sync window's start).
        playout_latency_ns: L of the compensated run [ns] (its lead beyond theta_true).
        beta_after: blend weight that starts the "after the transition" window.
    """
    c_cmd, u_cmd = commands
    # each run is scored against its own command stream (both play the same session; their sample times differ)
    def session_of(cmd: CommandStream) -> Session:
        return Session(t_s=cmd.session_t_s, values=np.asarray(cmd.values, dtype=np.float64), channels=CHANNEL_NAMES,
                       segments=tuple(segments))  # fmt: skip

    comp_run = _as_run(executed[0], theta_true_ns=theta_true_ns, theta_est_ns=theta_est_ns[0],
                       latency_ns=playout_latency_ns, t0_operator_ns=c_cmd.t0_operator_ns)  # fmt: skip
    uncomp_run = _as_run(executed[1], theta_true_ns=theta_true_ns, theta_est_ns=theta_est_ns[1], latency_ns=None,
                         t0_operator_ns=u_cmd.t0_operator_ns)  # fmt: skip
    base_c = score_motions(session_of(c_cmd), comp_run, comp_run, playout_latency_ns=playout_latency_ns,
                           beta_after=beta_after)  # fmt: skip
    base_u = score_motions(session_of(u_cmd), comp_run, uncomp_run, playout_latency_ns=playout_latency_ns,
                           beta_after=beta_after)  # fmt: skip
    # base_c: the compensated run's errors; base_u: the uncompensated run's, with the "after" window of the
    # compensated run (same session time)
    sync = [display_errors_cm(display[i], commands[i]) for i in (0, 1)]
    th_shift_s = (theta_est_ns[0] - theta_true_ns) * 1e-9
    out = []
    for seg, bc, bu in zip(segments, base_c, base_u):
        a, b = seg.t_motion_start_s, seg.t_motion_end_s
        t_after = bc.t_after_s
        sync_cm: dict[str, dict[str, float | None]] = {}
        n_disp: dict[str, int] = {}
        for label, (s, e) in zip(("compensated", "uncompensated"), sync):
            incl = (s >= a) & (s <= b)
            n_disp[label] = int(incl.sum())
            after = None
            if t_after is not None:
                t0 = t_after + th_shift_s
                after = _rms(e[(s >= t0) & (s <= b)])
            sync_cm[label] = {"including_transition": _rms(e[incl]), "after_transition": after}
        out.append(DemoMotionScore(
            name=seg.name, task=seg.task, reached_after=bc.reached_after, t_after_s=t_after,
            compensation_cm={
                "compensated": {"including_transition": _none(bc.comp_incl["hands"]),
                                "after_transition": _none(bc.comp_after["hands"])},
                "uncompensated": {"including_transition": _none(bu.uncomp_incl["hands"]),
                                  "after_transition": _none(bu.uncomp_after["hands"])},
            },
            sync_cm=sync_cm, fallback_ticks=bc.fallback_ticks, n_ticks=bc.n_ticks, display_events=n_disp,
        ))  # fmt: skip
    return out


def _none(x: float) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


def _mean(xs: Sequence[float | None]) -> float | None:
    a = np.array([x for x in xs if x is not None and np.isfinite(x)], dtype=float)
    return float(a.mean()) if a.size else None


def _summary(scores: Sequence[DemoMotionScore]) -> dict[str, Any]:
    def fig(attr: str) -> dict[str, dict[str, float | None]]:
        return {
            run: {w: _mean([getattr(s, attr)[run][w] for s in scores]) for w in ("including_transition", "after_transition")}
            for run in ("compensated", "uncompensated")
        }

    return {
        "compensation_error_cm": fig("compensation_cm"),
        "sync_error_cm": fig("sync_cm"),
        "n_motions": len(scores),
        "never_reached_transition": [s.name for s in scores if not s.reached_after],
        "fallback_fraction": float(sum(s.fallback_ticks for s in scores) / max(1, sum(s.n_ticks for s in scores))),
    }


def summarise_demo(scores: Sequence[DemoMotionScore]) -> dict[str, Any]:
    """Mean over motions, overall and per task: {"overall": {...}, "per_task": {task: {...}}}."""
    tasks = sorted({s.task for s in scores if s.task})
    return {"overall": _summary(scores), "per_task": {t: _summary([s for s in scores if s.task == t]) for t in tasks}}

