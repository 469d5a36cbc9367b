"""The demo's two figures from what the stations recorded (pure: arrays in, numbers out).

Both figures use the distance per hand, averaged over the two hands, as RMS over a motion's window, then the
mean over motions (per task and overall). Windows are the operator's motions [motion start, motion end] in
session time (operator time minus the operator time of the stream's first sample).

* ``compensation_error_cm`` (the paper's tracking error, from references): the hand references the robot
  executes at robot time t against the operator's actual hand command, linearly interpolated between its 100 Hz
  samples, at operator time t + theta_true + L for the compensated run (the lead eq. 4 is meant to give) and at
  t + theta_true for the uncompensated run (no shift: it lags by about tau_f). theta_true is the injected offset
  (operator clock - robot clock). This is :func:`lab.experiments.scoring.score_motions`, reused: the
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

from lab.experiments.scoring import score_motions
from lab.experiments.session import Session, SessionSegment
from lab.experiments.simulated_link import SimulatedRun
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
    "ReceivedStream",
    "ClockTrack",
    "theta_at",
    "forward_delays_ms",
    "clock_errors_ms",
    "newest_held",
    "command_accounting",
    "fallback_summary",
    "frame_accounting",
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



# ------------------------------------------------------------------------------------------------------------
# The robot's side of the story: figures from the robot station's own recording (robot_station/recorder.py)
# ------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ReceivedStream:
    """The commands the robot accepted, in arrival order (its recording's ``/command``).

    Attributes:
        seq: the operator's sequence numbers, shape (n,).
        t_operator_ns: send times, operator clock, shape (n,) [ns].
        t_arrival_ns: arrival times, robot clock, shape (n,) [ns].
        out_of_order: a command with a higher seq had arrived before, shape (n,).
        values: shape (n, N_CHANNELS) [m, rad].
    """

    seq: np.ndarray
    t_operator_ns: np.ndarray
    t_arrival_ns: np.ndarray
    out_of_order: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        n = np.asarray(self.seq).shape
        for name in ("t_operator_ns", "t_arrival_ns", "out_of_order"):
            if np.asarray(getattr(self, name)).shape != n:
                raise ValidationError(f"ReceivedStream.{name} has shape {np.asarray(getattr(self, name)).shape}, "
                                      f"seq has {n}", reason="shape")  # fmt: skip
        if np.asarray(self.values).shape != (n[0], len(CHANNEL_NAMES)):
            raise ValidationError(f"ReceivedStream.values must be (n, {len(CHANNEL_NAMES)}), got "
                                  f"{np.asarray(self.values).shape}", reason="shape")  # fmt: skip


@dataclass(frozen=True, eq=False)
class ClockTrack:
    """The robot's clock offset estimate over time (its recording's ``/clock``, written whenever it changes).

    Attributes:
        t_robot_ns: when each estimate was taken, robot clock, increasing, shape (j,) [ns].
        theta_ns: estimated offset, operator clock - robot clock, shape (j,) [ns].
        converged: the estimate had converged, shape (j,).
    """

    t_robot_ns: np.ndarray
    theta_ns: np.ndarray
    converged: np.ndarray


def theta_at(track: ClockTrack, t_robot_ns: np.ndarray) -> np.ndarray:
    """The robot's estimate in force at each of ``t_robot_ns`` (the newest record at or before it) [ns, float].

    NaN before the first record and where that record had not converged (the robot runs uncompensated then).
    """
    t = np.asarray(t_robot_ns, dtype=np.int64)
    i = np.searchsorted(np.asarray(track.t_robot_ns, dtype=np.int64), t, side="right") - 1
    th = np.asarray(track.theta_ns, dtype=np.float64)
    ok = np.asarray(track.converged, dtype=bool)
    out = np.full(t.shape, np.nan)
    has = i >= 0
    j = i[has]
    out[has] = np.where(ok[j], th[j], np.nan) if j.size else np.empty(0)
    return out


def forward_delays_ms(received: ReceivedStream, track: ClockTrack, theta_true_ns: int | None) -> tuple[np.ndarray, np.ndarray]:
    """The one-way forward delay tau_f of every command received, as the robot measured it and as it was.

    tau_f = t_arrival (robot clock) - t_operator converted to the robot clock = t_arrival - t_operator + theta,
    with theta the robot's estimate at the arrival (measured; NaN before it converged) or ``theta_true_ns``, the
    injected offset (true; all NaN when unknown). Their difference is the clock estimate's error.

    Returns:
        (measured, true), each shape (n,) [ms].
    """
    t_arr = np.asarray(received.t_arrival_ns, dtype=np.int64)
    raw = (t_arr - np.asarray(received.t_operator_ns, dtype=np.int64)).astype(np.float64)
    measured = (raw + theta_at(track, t_arr)) * 1e-6
    true = np.full(raw.shape, np.nan) if theta_true_ns is None else (raw + float(theta_true_ns)) * 1e-6
    return measured, true


def clock_errors_ms(track: ClockTrack, t_robot_ns: np.ndarray, theta_true_ns: int) -> np.ndarray:
    """Error of the robot's converged estimate against the injected offset at each of ``t_robot_ns``.

    Sampling on the control ticks weighs every moment equally (the records are written on change, not on a grid).

    Returns:
        theta_est - theta_true, shape like ``t_robot_ns`` [ms] (NaN where no converged estimate was in force).
    """
    return (theta_at(track, t_robot_ns) - float(theta_true_ns)) * 1e-6


def newest_held(received: ReceivedStream, t_robot_ns: np.ndarray) -> np.ndarray:
    """Index (into ``received``) of the newest command by sequence that had arrived at each of ``t_robot_ns``.

    That is the "delayed" command of the tick (what an uncompensated robot executes), found again from the
    arrivals alone. -1 before the first arrival.

    Returns:
        shape like ``t_robot_ns``, int.
    """
    t_arr = np.asarray(received.t_arrival_ns, dtype=np.int64)
    order = np.argsort(t_arr, kind="stable")
    s = np.asarray(received.seq, dtype=np.int64)[order]
    if not s.size:
        return np.full(np.shape(t_robot_ns), -1, dtype=np.int64)
    best_seq = np.maximum.accumulate(s)
    pos = np.arange(s.size)
    best_pos = np.maximum.accumulate(np.where(s == best_seq, pos, 0))  # the latest arrival holding the max seq
    k = np.searchsorted(t_arr[order], np.asarray(t_robot_ns, dtype=np.int64), side="right") - 1
    out = np.full(k.shape, -1, dtype=np.int64)
    has = k >= 0
    out[has] = order[best_pos[k[has]]]
    return out


def command_accounting(received: ReceivedStream, *, sent_seq: np.ndarray | None = None,
                       sent_t_operator_ns: np.ndarray | None = None,
                       link_stats: Mapping[str, Any] | None = None) -> dict[str, Any]:  # fmt: skip
    """What became of the operator's commands, from the robot's recording (and the operator's when given).

    * ``received``, ``out_of_order``: accepted commands and those that arrived after a higher seq.
    * ``missing_seqs``: sequence numbers between the lowest and highest received that never arrived (the
      robot's own evidence of loss; it equals ``lost`` when the operator numbers its commands 0, 1, 2, ...).
    * ``lost`` (needs the operator's commands): commands sent within the robot's window that never arrived.
      The window runs over operator send times from the first command received to the last one received
      minus the spread of the one-way delays (max - min of arrival - send, where the clock offset cancels):
      a command sent in that last stretch could still have been on its way when the robot stopped
      receiving; those are counted as ``in_flight_at_end``. ``not_received_outside_window``: sent before the
      robot's first or after its last (the robot was not up yet, stopped or was killed: not a network loss).
    * ``duplicates``, ``rejected`` by reason (needs the robot's final statistics, which a killed station does
      not write: None then).

    Args:
        received: the robot's accepted commands.
        sent_seq, sent_t_operator_ns: the operator's commands as sent (seq, operator time [ns]), shape (m,).
        link_stats: the robot link's final statistics (``/stats`` ``link``), or None.
    """
    seq = np.asarray(received.seq, dtype=np.int64)
    n = int(seq.size)
    out: dict[str, Any] = {"received": n, "out_of_order": int(np.count_nonzero(received.out_of_order)),
                           "out_of_order_fraction": float(np.count_nonzero(received.out_of_order) / n) if n else None}  # fmt: skip
    uniq = np.unique(seq)
    out["missing_seqs"] = int(uniq[-1] - uniq[0] + 1 - uniq.size) if uniq.size else None
    if sent_seq is not None and sent_t_operator_ns is not None:
        ss = np.asarray(sent_seq, dtype=np.int64)
        st = np.asarray(sent_t_operator_ns, dtype=np.int64)
        out["sent"] = int(ss.size)
        got = np.isin(ss, seq)
        if n:
            rt = np.asarray(received.t_operator_ns, dtype=np.int64)
            raw = np.asarray(received.t_arrival_ns, dtype=np.int64) - rt
            end = int(rt.max())
            tail = (st > end - int(raw.max() - raw.min())) & (st <= end)
            inside = (st >= rt.min()) & (st <= end) & ~tail
            out["delay_spread_ms"] = float((raw.max() - raw.min()) * 1e-6)
        else:
            inside = tail = np.zeros(ss.shape, dtype=bool)
            out["delay_spread_ms"] = None
        out["sent_in_window"] = int(np.count_nonzero(inside))
        out["lost"] = int(np.count_nonzero(inside & ~got))
        out["lost_fraction"] = float(out["lost"] / out["sent_in_window"]) if out["sent_in_window"] else None
        out["in_flight_at_end"] = int(np.count_nonzero(tail & ~got))
        out["not_received_outside_window"] = int(np.count_nonzero(~inside & ~tail & ~got))
    else:
        out.update(sent=None, sent_in_window=None, lost=None, lost_fraction=None, in_flight_at_end=None,
                   not_received_outside_window=None, delay_spread_ms=None)
    if link_stats is not None:
        out["duplicates"] = link_stats.get("commands_duplicates")
        out["rejected"] = dict(link_stats.get("commands_rejected") or {})
        out["rejected_total"] = link_stats.get("commands_rejected_total")
        out["queue_overflow"] = link_stats.get("commands_queue_overflow")
    else:
        out.update(duplicates=None, rejected=None, rejected_total=None, queue_overflow=None)
    return out


def fallback_summary(infos: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Ticks per fallback reason of the prescient policy (``"none"``: it could use the prediction).

    Returns:
        ``{"ticks", "counts": {reason: n}, "fraction": {reason: n / ticks}, "in_motion_ticks",
        "in_motion_counts": {reason: n}}``; ticks whose info has no ``fallback_reason`` (another policy) are not
        counted (``ticks`` 0 then).
    """
    reasons = [("none" if i["fallback_reason"] == "" else str(i["fallback_reason"]), bool(i.get("in_motion")))
               for i in infos if "fallback_reason" in i]  # fmt: skip
    counts: dict[str, int] = {}
    moving: dict[str, int] = {}
    for r, m in reasons:
        counts[r] = counts.get(r, 0) + 1
        if m:
            moving[r] = moving.get(r, 0) + 1
    n = len(reasons)
    return {"ticks": n, "counts": counts, "fraction": {r: c / n for r, c in counts.items()},
            "in_motion_ticks": sum(moving.values()), "in_motion_counts": moving}  # fmt: skip


def frame_accounting(captured: np.ndarray, received: np.ndarray | None = None,
                     displayed: np.ndarray | None = None) -> dict[str, Any]:  # fmt: skip
    """One camera's frames: captured by the robot, received by the operator, shown by its jitter buffer.

    Args:
        captured: seqs of the frames the robot rendered (its recording's ``/video/<camera>``), shape (a,).
        received: seqs of the frames the operator received (its recording), or None.
        displayed: seqs of the frames the operator put on screen (``/display`` events of kind ``frame``), or None.

    Returns:
        ``captured``, ``received``, ``displayed`` (distinct seqs), ``lost_in_transit`` (captured between the first
        and the last frame the operator received, never received), ``captured_outside_operator`` (captured
        before or after the operator received any), ``received_not_displayed`` (late or duplicate at the
        jitter buffer, or still queued at the end), ``displayed_fraction_of_captured`` (within the window).
    """
    cap = np.unique(np.asarray(captured, dtype=np.int64))
    out: dict[str, Any] = {"captured": int(cap.size)}
    if received is None:
        out.update(received=None, displayed=None, lost_in_transit=None, captured_outside_operator=None,
                   received_not_displayed=None, displayed_fraction_of_captured=None)  # fmt: skip
        return out
    rec = np.unique(np.asarray(received, dtype=np.int64))
    out["received"] = int(rec.size)
    inside = (cap >= rec.min()) & (cap <= rec.max()) if rec.size else np.zeros(cap.shape, dtype=bool)
    out["lost_in_transit"] = int(np.count_nonzero(inside & ~np.isin(cap, rec)))
    out["captured_outside_operator"] = int(np.count_nonzero(~inside))
    if displayed is None:
        out.update(displayed=None, received_not_displayed=None, displayed_fraction_of_captured=None)
        return out
    disp = np.unique(np.asarray(displayed, dtype=np.int64))
    out["displayed"] = int(disp.size)
    out["received_not_displayed"] = int(np.count_nonzero(~np.isin(rec, disp)))
    n_in = int(np.count_nonzero(inside))
    out["displayed_fraction_of_captured"] = float(np.count_nonzero(np.isin(cap[inside], disp)) / n_in) if n_in else None
    return out
