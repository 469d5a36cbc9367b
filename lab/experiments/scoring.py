"""How well the executed references compensate the delay: per-motion errors of a compensated and an
uncompensated run of the same session (pure: arrays in, numbers out).

Two figures, both from the distance per hand averaged over the two hands, RMS over a motion's window, then the
mean over motions:

- ``compensation_error`` (the paper's tracking error, from references): the reference executed at robot time t
  against the operator's command at operator time t + theta_true + L for the compensated run (the lead it is
  meant to have) and at t + theta_true for the uncompensated run (no shift: it lags by about tau_f);
- ``sync_error`` (what the operator perceives): the frame captured at t is shown at operator time
  t + theta_est + L (the operator converts with the robot's estimate); it shows the reference executed at t,
  compared with the operator's command at that instant. Both runs are shown through the same playout
  latency L.

Windows: a motion's window is the operator's motion [motion start, motion end] in operator time. The window
"after the transition" starts at the first tick of the compensated run where the blend weight reaches
``beta_after`` (0.95), converted to operator time, and is applied to the uncompensated run of the same motion
too. A motion whose weight never reaches it has no "after" figure (counted in "including" only, flagged).
Comparison instants past the end of the session (the last L: no reference yet) are left out. Fallback
ticks count.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from lab.experiments.session import Session
from lab.experiments.simulated_link import SimulatedRun
from shared.channels import CHANNEL_NAMES, COM_XY, COMMAND_CHANNELS, LEFT_HAND, RIGHT_HAND, channel

__all__ = ["CHANNEL_GROUPS", "GROUP_UNITS", "MotionScore", "tick_errors", "score_motions", "summarise"]

#: the references of Table S2: vector groups (Euclidean distance) and single channels
CHANNEL_GROUPS: Mapping[str, tuple[str, ...]] = {
    "left_hand": LEFT_HAND,
    "right_hand": RIGHT_HAND,
    "com_xy": COM_XY,
    "waist_z": ("waist_z",),
    **{c.name: (c.name,) for c in COMMAND_CHANNELS if c.kind == "joint"},
}
#: unit of each group's reported error: cm for positions, degrees for joints
GROUP_UNITS: Mapping[str, str] = {g: ("deg" if channel(ch[0]).kind == "joint" else "cm") for g, ch in CHANNEL_GROUPS.items()}


def _scale(group: str) -> float:
    return 180.0 / np.pi if GROUP_UNITS[group] == "deg" else 100.0


def tick_errors(executed: np.ndarray, reference: np.ndarray) -> dict[str, np.ndarray]:
    """Per-tick distance of every group, shape (k,) each [cm or deg], plus ``"hands"`` (mean of the two hands).

    Args:
        executed: shape (k, N_CHANNELS).
        reference: shape (k, N_CHANNELS).
    """
    out: dict[str, np.ndarray] = {}
    for g, names in CHANNEL_GROUPS.items():
        idx = [CHANNEL_NAMES.index(n) for n in names]
        out[g] = np.linalg.norm(executed[:, idx] - reference[:, idx], axis=1) * _scale(g)
    out["hands"] = 0.5 * (out["left_hand"] + out["right_hand"])
    return out


def _rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


@dataclass(frozen=True)
class MotionScore:
    """The errors of one motion (RMS over the window) [cm, or deg for joints].

    Attributes:
        name, task: the motion.
        reached_after: the blend weight reached ``beta_after`` during the motion.
        t_after_s: session time where the "after the transition" window starts (None if never reached).
        comp_incl / comp_after / uncomp_incl / uncomp_after: compensation error per group (and ``"hands"``).
        sync_comp_incl / sync_comp_after / sync_uncomp_incl / sync_uncomp_after: sync error per group.
        fallback_ticks: ticks of the motion's window spent in fallback (reason not empty) in the compensated run.
        n_ticks: ticks in the motion's window.
    """

    name: str
    task: str | None
    reached_after: bool
    t_after_s: float | None
    comp_incl: dict[str, float]
    comp_after: dict[str, float]
    uncomp_incl: dict[str, float]
    uncomp_after: dict[str, float]
    sync_comp_incl: dict[str, float]
    sync_comp_after: dict[str, float]
    sync_uncomp_incl: dict[str, float]
    sync_uncomp_after: dict[str, float]
    fallback_ticks: int
    n_ticks: int


def _session_time(run: SimulatedRun, shift_ns: int) -> np.ndarray:
    return (run.t_robot_ns + shift_ns - run.t0_operator_ns) * 1e-9


def _window_rms(err: Mapping[str, np.ndarray], sel: np.ndarray) -> dict[str, float]:
    return {g: _rms(e[sel]) for g, e in err.items()}


def score_motions(
    session: Session,
    compensated: SimulatedRun,
    uncompensated: SimulatedRun,
    *,
    playout_latency_ns: int,
    beta_after: float = 0.95,
) -> list[MotionScore]:
    """Score every motion of the session (module docstring).

    Args:
        session: the operator's stream (the non-delayed reference).
        compensated: the run with compensation.
        uncompensated: the run of the same session and delays without compensation.
        playout_latency_ns: the operator's L [ns] (also for the uncompensated run's display times).
        beta_after: blend weight that starts the "after the transition" window.
    """
    th_true, th_est = compensated.theta_true_ns, compensated.theta_est_ns
    t_end = float(session.t_s[-1])

    def errors(run: SimulatedRun, shift_ns: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        s = _session_time(run, shift_ns)
        ok = (s >= 0) & (s <= t_end) & np.all(np.isfinite(run.executed), axis=1)
        ref = session.at(np.clip(s, 0.0, t_end))
        ex = np.where(ok[:, None], run.executed, 0.0)
        e = tick_errors(ex, ref)
        for g in e:
            e[g] = np.where(ok, e[g], np.nan)
        return s, e

    s_c, e_c = errors(compensated, th_true + playout_latency_ns)
    s_u, e_u = errors(uncompensated, th_true)
    d_c, y_c = errors(compensated, th_est + playout_latency_ns)
    d_u, y_u = errors(uncompensated, th_est + playout_latency_ns)
    beta = compensated.blend_weight
    reasons = np.array([bool(i.get("fallback_reason")) for i in compensated.info])
    scores = []
    for seg in session.segments:
        a, b = seg.t_motion_start_s, seg.t_motion_end_s
        in_c = (s_c >= a) & (s_c <= b)
        hit = np.flatnonzero(in_c & (beta >= beta_after))
        reached = hit.size > 0
        t_after = float(s_c[hit[0]]) if reached else None
        # the same instant on the display clock (shifted by the theta error)
        t_after_disp = None if t_after is None else t_after + (th_est - th_true) * 1e-9

        def after(s: np.ndarray, t0: float | None) -> np.ndarray:
            return np.zeros_like(s, dtype=bool) if t0 is None else (s >= t0) & (s <= b)

        nan = {g: float("nan") for g in e_c}
        scores.append(
            MotionScore(
                name=seg.name,
                task=seg.task,
                reached_after=reached,
                t_after_s=t_after,
                comp_incl=_window_rms(e_c, in_c),
                comp_after=_window_rms(e_c, after(s_c, t_after)) if reached else dict(nan),
                uncomp_incl=_window_rms(e_u, (s_u >= a) & (s_u <= b)),
                uncomp_after=_window_rms(e_u, after(s_u, t_after)) if reached else dict(nan),
                sync_comp_incl=_window_rms(y_c, (d_c >= a) & (d_c <= b)),
                sync_comp_after=_window_rms(y_c, after(d_c, t_after_disp)) if reached else dict(nan),
                sync_uncomp_incl=_window_rms(y_u, (d_u >= a) & (d_u <= b)),
                sync_uncomp_after=_window_rms(y_u, after(d_u, t_after_disp)) if reached else dict(nan),
                fallback_ticks=int(np.sum(reasons & in_c)),
                n_ticks=int(np.sum(in_c)),
            )
        )
    return scores


def _mean(xs: Sequence[float]) -> float | None:
    a = np.array([x for x in xs if x is not None and np.isfinite(x)], dtype=float)
    return float(a.mean()) if a.size else None


def summarise(scores: Sequence[MotionScore], group: str = "hands") -> dict[str, Any]:
    """Mean over motions of one group's errors: ``compensation_error_cm`` and ``sync_error_cm``, each with
    ``compensated`` / ``uncompensated`` x ``including_transition`` / ``after_transition``, plus counts."""
    return {
        "compensation_error_cm": {
            "compensated": {
                "including_transition": _mean([s.comp_incl[group] for s in scores]),
                "after_transition": _mean([s.comp_after[group] for s in scores]),
            },
            "uncompensated": {
                "including_transition": _mean([s.uncomp_incl[group] for s in scores]),
                "after_transition": _mean([s.uncomp_after[group] for s in scores]),
            },
        },
        "sync_error_cm": {
            "compensated": {
                "including_transition": _mean([s.sync_comp_incl[group] for s in scores]),
                "after_transition": _mean([s.sync_comp_after[group] for s in scores]),
            },
            "uncompensated": {
                "including_transition": _mean([s.sync_uncomp_incl[group] for s in scores]),
                "after_transition": _mean([s.sync_uncomp_after[group] for s in scores]),
            },
        },
        "n_motions": len(scores),
        "n_never_reached_transition": int(sum(not s.reached_after for s in scores)),
        "never_reached_transition": [s.name for s in scores if not s.reached_after],
        "fallback_fraction": float(sum(s.fallback_ticks for s in scores) / max(1, sum(s.n_ticks for s in scores))),
    }
