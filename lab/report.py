"""``teleop report PATH``: the demo's figures and plots, regenerated from the session recordings alone.

``PATH`` is what ``teleop demo --out DIR`` wrote (``runs/<run>/operator.mcap`` and ``runs/<run>/robot.mcap`` for
the runs ``compensated`` and ``uncompensated``, and ``processes.json``: exit codes and the stations' final
statistics), one run's directory (``operator.mcap`` and/or ``robot.mcap``), or a single .mcap file of either
station (:func:`find_recordings`).

* The **operator's** recordings (:mod:`shared.session_recorder`) hold the commands it sent, the robot's 100 Hz
  telemetry (executed reference and the policy's info per tick, robot clock), the display events with the robot
  state of the frame on screen, the L it announced, and the robot's clock estimate. With both runs they give the
  demo's two figures, ``compensation_error_cm`` and ``sync_error_cm`` (definitions: :mod:`lab.demo_metrics`),
  and the plots ``commanded_executed_shown_<run>.png`` and ``hand_error.png``.
* The **robot's** recording of a run (:mod:`robot_station.recorder`) adds the run's ``robot`` block: the
  forward delay tau_f it measured (per command, and per tick as the policy used it), its clock offset estimate
  against theta_true, the commands received / out of order / duplicates / rejected by reason against those the
  operator sent (lost), the horizon, the fallback reasons, and the frames it captured against those the
  operator received and displayed (:mod:`lab.report_robot`); and three plots, predicted vs actual, forward
  delay over time, blend weight and fallback reason over time (:mod:`lab.report_robot_plots`).

What the recordings at hand cannot give (one run only, no operator recording, a robot recording cut by a kill,
the delayed policy) is listed in ``not_computed`` with the reason and printed. Writes ``report.json`` and
``plots/*.png`` into PATH (a directory) or ``<stem>_report/`` beside a file, or ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from lab.experiments.session import SessionSegment
from shared.channels import CHANNEL_INDEX, LEFT_HAND, RIGHT_HAND
from lab.demo_metrics import (
    CommandStream,
    DisplayStream,
    ExecutedStream,
    display_errors_cm,
    reference_errors_cm,
    score_demo,
    summarise_demo,
)
from shared.errors import DecodeError, PrescientError
from lab.report_robot import RobotRunData, is_robot_recording, load_robot_run, percentiles, robot_section
from lab.report_robot_plots import write_robot_plots
from shared.session_recorder import RecordedSession, read_session

__all__ = ["RunData", "load_run", "build_report", "write_plots", "TARGETS", "main"]

RUNS = ("compensated", "uncompensated")

#: the issue's targets at the paper's profile (1.5 s round trip)
TARGETS = {
    "compensation_after_max_cm": 1.0,
    "compensation_including_max_cm": 2.5,
    "sync_after_max_cm": 1.5,
    "ratio_min": 3.0,
    "display_error_p99_max_ms": 5.0,
}


@dataclass(frozen=True, eq=False)
class RunData:
    """One run as read from its operator recording.

    Attributes:
        name: "compensated" or "uncompensated".
        commands, executed, display: the streams scored by :mod:`lab.demo_metrics`.
        segments: the motions in session time.
        theta_true_ns: the injected offset (operator clock - robot clock) [ns].
        theta_est_ns: the robot's last converged estimate [ns] (``theta_true_ns`` if it never converged).
        clock_error_ms: converged estimate - theta_true over the run, shape (j,) [ms].
        playout_latency_ns: the L announced (None if never chosen).
        tau_f_s: the forward delays the policy measured, shape (k',) [s].
        meta: the recording's /session message.
        stats: the operator's final statistics (None if the recording was cut before them).
        complete: the recording ended cleanly.
        command_seq: the seq of every command sent, shape (n,).
        frames_received: camera -> seqs of the frames received, shape (f,).
        frames_displayed: camera -> seqs of the frames put on screen (display events of kind "frame").
    """

    name: str
    commands: CommandStream
    executed: ExecutedStream
    display: DisplayStream
    segments: tuple[SessionSegment, ...]
    theta_true_ns: int
    theta_est_ns: int
    clock_error_ms: np.ndarray
    playout_latency_ns: int | None
    tau_f_s: np.ndarray
    meta: dict[str, Any]
    stats: dict[str, Any] | None
    complete: bool
    command_seq: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    frames_received: dict[str, np.ndarray] = field(default_factory=dict)
    frames_displayed: dict[str, np.ndarray] = field(default_factory=dict)


def _segments(meta: Mapping[str, Any]) -> tuple[SessionSegment, ...]:
    out = []
    for s in meta.get("segments", []):
        ms = s.get("motion_start_s", s["t_start_s"])
        me = s.get("motion_end_s", s["t_end_s"])
        out.append(SessionSegment(s["name"], s.get("task"), float(s["t_start_s"]), float(ms), float(me), float(s["t_end_s"])))
    return tuple(out)


def load_run(name: str, rec: RecordedSession, *, reference_camera: str = "head") -> RunData:
    """Turn one operator recording into the scored streams.

    Raises:
        shared.errors.DecodeError: the recording lacks what the figures need (the message says what).
    """
    meta = rec.first("/session")
    start = rec.first("/source_start")
    if meta is None or start is None:
        raise DecodeError(f"the {name} recording has no /session or /source_start message", reason="incomplete")
    cmds = rec.topic("/command")
    if len(cmds) < 2:
        raise DecodeError(f"the {name} recording holds {len(cmds)} commands", reason="incomplete")
    t_cmd = np.array([c["t_operator_ns"] for c in cmds], dtype=np.int64)
    commands = CommandStream(t_cmd, np.array([c["values"] for c in cmds], dtype=np.float64), int(start["t0_operator_ns"]))
    tel = {m["t_robot_ns"]: m for m in rec.topic("/telemetry")}  # one per tick (dedupe)
    ticks = [tel[k] for k in sorted(tel)]
    if not ticks:
        raise DecodeError(f"the {name} recording holds no telemetry", reason="incomplete")
    infos = [dict(t.get("info", {})) for t in ticks]
    executed = ExecutedStream(
        np.array([t["t_robot_ns"] for t in ticks], dtype=np.int64),
        np.array([t["reference"] for t in ticks], dtype=np.float64),
        np.array([float(i.get("blend_weight", 0.0)) for i in infos]),
        infos,
    )
    ev = [d for d in rec.topic("/display") if d["camera"] == reference_camera and d.get("latency_ns") is not None]
    ev.sort(key=lambda d: d["t_display_ns"])
    display = DisplayStream(
        np.array([d["t_display_ns"] for d in ev], dtype=np.int64),
        np.array([d["state"]["l_hand"] for d in ev], dtype=np.float64).reshape(-1, 3),
        np.array([d["state"]["r_hand"] for d in ev], dtype=np.float64).reshape(-1, 3),
        np.array([d["kind"] == "freeze" for d in ev], dtype=bool),
    )
    theta_true = int(meta.get("theta_true_ns", round(float(meta.get("operator_clock_offset_s", 0.0)) * 1e9)))
    clocks = [c for c in rec.topic("/clock") if c.get("converged")]
    theta_est = int(clocks[-1]["theta_ns"]) if clocks else theta_true
    lat = [a["playout_latency_ns"] for a in rec.topic("/announce") if a.get("playout_latency_ns") is not None]
    stats_msgs = rec.topic("/stats")
    shown: dict[str, list[int]] = {}
    for d in rec.topic("/display"):
        if d.get("kind") == "frame" and isinstance(d.get("frame_seq"), int):
            shown.setdefault(d["camera"], []).append(d["frame_seq"])
    return RunData(
        name=name, commands=commands, executed=executed, display=display, segments=_segments(meta),
        theta_true_ns=theta_true, theta_est_ns=theta_est,
        clock_error_ms=np.array([(c["theta_ns"] - theta_true) * 1e-6 for c in clocks]),
        playout_latency_ns=int(lat[-1]) if lat else None,
        tau_f_s=np.array([float(i["tau_f_s"]) for i in infos if isinstance(i.get("tau_f_s"), (int, float))]),
        meta=meta, stats=stats_msgs[-1] if stats_msgs else None, complete=rec.complete,
        command_seq=np.array([c["seq"] for c in cmds], dtype=np.int64),
        frames_received={cam: np.array([f[2] for f in fs], dtype=np.int64) for cam, fs in rec.frame_index.items()},
        frames_displayed={cam: np.array(v, dtype=np.int64) for cam, v in shown.items()},
    )  # fmt: skip


_pct = percentiles  # n, p50, p95, p99, max, mean of the finite values


_JB_KEYS = ("received", "shown", "late_dropped", "late_drop_pct", "lost", "duplicates", "overflow_dropped", "freezes",
            "freeze_events", "longest_freeze_ms", "playout_latency_ms", "display_error_ms_p50", "display_error_ms_p99",
            "display_error_ms_max", "display_events", "glass_to_glass_ms_p50", "glass_to_glass_ms_p99",
            "capture_to_arrival_ms_p50", "capture_to_arrival_ms_p99", "occupancy_max", "recorded_frames")  # fmt: skip


def _targets(overall: Mapping[str, Any], display_p99_ms: float | None) -> dict[str, Any]:
    ce, se = overall["compensation_error_cm"], overall["sync_error_cm"]

    def ratio(fig: Mapping[str, Any]) -> float | None:
        c, u = fig["compensated"]["after_transition"], fig["uncompensated"]["after_transition"]
        return None if c is None or u is None or c <= 0 else float(u / c)

    def le(x: float | None, lim: float) -> bool:
        return x is not None and x <= lim

    r_ce, r_se = ratio(ce), ratio(se)
    t = TARGETS
    return {
        "compensation_after_le_1cm": le(ce["compensated"]["after_transition"], t["compensation_after_max_cm"]),
        "compensation_ratio_ge_3": r_ce is not None and r_ce >= t["ratio_min"],
        "compensation_including_le_2_5cm": le(ce["compensated"]["including_transition"], t["compensation_including_max_cm"]),
        "sync_after_le_1_5cm": le(se["compensated"]["after_transition"], t["sync_after_max_cm"]),
        "sync_ratio_ge_3": r_se is not None and r_se >= t["ratio_min"],
        "display_error_p99_lt_5ms": display_p99_ms is not None and display_p99_ms < t["display_error_p99_max_ms"],
        "compensation_ratio": r_ce,
        "sync_ratio": r_se,
    }


def operator_run_section(r: RunData) -> dict[str, Any]:
    """The figures of one run that its operator recording alone gives (a run's block in report.json)."""
    v = (r.stats or {}).get("video", {})
    return {
        "recording_complete": r.complete,
        "commands_sent": int(r.commands.t_operator_ns.shape[0]),
        "telemetry_ticks": int(r.executed.t_robot_ns.shape[0]),
        "display_events": int(r.display.t_display_ns.shape[0]),
        "playout_latency_ms": None if r.playout_latency_ns is None else r.playout_latency_ns / 1e6,
        "jitter_buffer": {k: v.get(k) for k in _JB_KEYS},
        "tau_f_ms": _pct(r.tau_f_s, 1e3),
        "clock": {
            "theta_true_s": r.theta_true_ns / 1e9,
            "theta_est_final_s": r.theta_est_ns / 1e9,
            "error_final_ms": (r.theta_est_ns - r.theta_true_ns) / 1e6,
            "error_ms": _pct(r.clock_error_ms),
            "abs_error_ms": _pct(np.abs(r.clock_error_ms)),
        },
        "fallback_reasons": _count([str(i.get("fallback_reason", "")) for i in r.executed.info if i.get("fallback_reason")]),
        "reference_sources": _count([str(i.get("mode", "")) for i in r.executed.info]),
        "operator_rejected": (r.stats or {}).get("rejected"),
    }


def robot_run_section(robot: RobotRunData, operator: RunData | None) -> tuple[dict[str, Any], dict[str, str]]:
    """The ``robot`` block of a run (:func:`lab.report_robot.robot_section`) with the operator's side when known."""
    if operator is None:
        return robot_section(robot)
    return robot_section(robot, sent_seq=operator.command_seq, sent_t_operator_ns=operator.commands.t_operator_ns,
                         frames_received=operator.frames_received, frames_displayed=operator.frames_displayed)  # fmt: skip


def build_report(comp: RunData, uncomp: RunData, processes: Mapping[str, Any] | None = None, *,
                 robots: Mapping[str, RobotRunData] | None = None) -> dict[str, Any]:  # fmt: skip
    """report.json's content from the two runs (and the processes' exit codes and statistics when known).

    ``robots``: run name -> the robot station's recording of that run; adds a ``robot`` block to the run (what
    the robot measured and did, :mod:`lab.report_robot`) and lists what it could not compute in
    ``not_computed``.
    """
    if comp.playout_latency_ns is None:
        raise DecodeError("the compensated run never announced a playout latency L: nothing was compensated",
                          reason="incomplete")  # fmt: skip
    scores = score_demo(
        comp.segments, (comp.commands, uncomp.commands), (comp.executed, uncomp.executed),
        (comp.display, uncomp.display), theta_true_ns=comp.theta_true_ns,
        theta_est_ns=(comp.theta_est_ns, uncomp.theta_est_ns), playout_latency_ns=comp.playout_latency_ns,
    )  # fmt: skip
    summary = summarise_demo(scores)
    runs: dict[str, Any] = {r.name: operator_run_section(r) for r in (comp, uncomp)}
    not_computed: dict[str, str] = {}
    for name, robot in (robots or {}).items():
        sec, missing = robot_run_section(robot, {comp.name: comp, uncomp.name: uncomp}.get(name))
        runs.setdefault(name, {})["robot"] = sec
        not_computed.update({f"runs.{name}.{k}": why for k, why in missing.items()})
    p99 = runs["compensated"]["jitter_buffer"].get("display_error_ms_p99")
    report: dict[str, Any] = {
        "round_trip": "paper profile: forward Normal(750 ms, 100 ms), backward 750 ms constant",
        "theta_true_s": comp.theta_true_ns / 1e9,
        "playout_latency_ms": comp.playout_latency_ns / 1e6,
        "motions": [m for m in comp.meta.get("motions", [])],
        "definitions": {**_DEFINITIONS, **(_ROBOT_DEFINITIONS if robots else {})},
        "compensation_error_cm": summary["overall"]["compensation_error_cm"],
        "sync_error_cm": summary["overall"]["sync_error_cm"],
        "never_reached_transition": summary["overall"]["never_reached_transition"],
        "fallback_fraction": summary["overall"]["fallback_fraction"],
        "per_task": summary["per_task"],
        "per_motion": [asdict(s) for s in scores],
        "targets": _targets(summary["overall"], p99),
        "runs": runs,
    }
    if processes is not None:
        report["processes"] = dict(processes)
    if not_computed:
        report["not_computed"] = not_computed
    return report


_DEFINITIONS = {
    "compensation_error_cm": "hand references executed at robot time t vs the operator's actual hand command "
    "(linear between its 100 Hz samples) at operator time t + theta_true + L (compensated) or t + theta_true "
    "(uncompensated); mean of the two hands' distances, RMS over a motion, mean over motions",
    "sync_error_cm": "at each display event of the head camera played out at L (frame or freeze), the actual "
    "hand positions in the frame on screen vs the operator's hand command in force at that moment (operator "
    "clock only); same averaging; includes the controller's tracking error",
    "after_transition": "from the first tick where the blend weight reaches 0.95 (operator time; applied to "
    "the uncompensated run of the same motion too) to the motion's end; motions that never reach it are "
    "listed in never_reached_transition and count in including_transition only",
}

_ROBOT_DEFINITIONS = {
    "robot.forward_delay_ms": "per command received: arrival (robot clock) - send time converted to the robot "
    "clock, with the robot's own offset estimate at the arrival (measured, from its convergence on) or with "
    "theta_true (true)",
    "robot.tau_f_ms": "per tick while running: the age of the newest command held (t + theta - its send time), "
    "the tau_f the policy used; from_arrivals_minus_policy_p50_abs checks it against the arrivals",
    "robot.clock.error_ms": "the robot's converged offset estimate in force at each tick minus theta_true",
    "robot.commands": "received / out of order from the robot's recording; lost = sent by the operator within "
    "the robot's window and never received (in_flight_at_end: sent in the last delay spread before the robot "
    "stopped receiving); duplicates and rejected by reason from the robot's final statistics",
    "robot.horizon_ms": "per running compensated tick: how far ahead of the newest command held the robot "
    "executed (tau_f + tau_b_hat, eq. 4)",
    "robot.fallback": "ticks per fallback reason of the prescient policy (none: the prediction could be used; "
    "rest: no motion under way), over all ticks and over the ticks within a motion",
    "robot.frames": "per camera: rendered by the robot, received by the operator, put on screen; "
    "lost_in_transit = rendered between the first and the last frame received and never received",
}


def _count(xs: list[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for x in xs:
        out[x] = out.get(x, 0) + 1
    return out


def write_plots(comp: RunData, uncomp: RunData, out_dir: Path) -> list[Path]:
    """commanded vs executed vs shown per hand coordinate (one figure per run) and the hand errors over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    L = comp.playout_latency_ns or 0
    for r in (comp, uncomp):
        fig, axes = plt.subplots(3, 2, figsize=(13, 8), sharex=True)
        s_cmd = r.commands.session_t_s
        s_exe = (r.executed.t_robot_ns + r.theta_true_ns - r.commands.t0_operator_ns) * 1e-9
        s_disp = (r.display.t_display_ns - r.commands.t0_operator_ns) * 1e-9
        for col, (hand, names, shown) in enumerate((("left", LEFT_HAND, r.display.l_hand), ("right", RIGHT_HAND, r.display.r_hand))):
            for row, n in enumerate(names):
                ax = axes[row, col]
                j = CHANNEL_INDEX[n]
                ax.plot(s_cmd, r.commands.values[:, j], "k-", lw=1.2, label="commanded (operator, now)")
                ax.plot(s_exe, r.executed.reference[:, j], "C1-", lw=1.0, label="executed reference (at robot time)")
                if shown.shape[0]:
                    ax.plot(s_disp, shown[:, row], "C0.", ms=2, label="shown (hand in the frame on screen)")
                for seg in r.segments:
                    ax.axvspan(seg.t_motion_start_s, seg.t_motion_end_s, color="0.92", zorder=0)
                ax.set_ylabel(f"{n} [m]")
                if row == 0:
                    ax.set_title(f"{hand} hand")
        for ax in axes[-1]:
            ax.set_xlabel("operator session time [s]")
        axes[0, 0].legend(loc="best", fontsize=8)
        fig.suptitle(f"{r.name} run: commanded vs executed vs shown (grey: the operator's motions)")
        fig.tight_layout()
        p = out_dir / f"commanded_executed_shown_{r.name}.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        written.append(p)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(13, 7), sharex=True)
    for r, shift, c in ((comp, L, "C0"), (uncomp, 0, "C3")):
        s, e = reference_errors_cm(r.executed, r.commands, r.theta_true_ns + shift)
        a1.plot(s, e, c, lw=1.0, label=f"{r.name}")
        s, e = display_errors_cm(r.display, r.commands)
        a2.plot(s, e, c, lw=1.0, label=f"{r.name}")
    for ax in (a1, a2):
        for seg in comp.segments:
            ax.axvspan(seg.t_motion_start_s, seg.t_motion_end_s, color="0.92", zorder=0)
        ax.legend(loc="upper right", fontsize=8)
        ax.set_ylim(bottom=0)
    a1.set_ylabel("compensation error [cm]\n(reference vs command)")
    a2.set_ylabel("sync error [cm]\n(shown hands vs command)")
    a2.set_xlabel("operator session time [s]")
    fig.suptitle("hand error over time, mean of the two hands (grey: the operator's motions)")
    fig.tight_layout()
    p = out_dir / "hand_error.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    written.append(p)
    return written


STATIONS = ("operator", "robot")


def find_recordings(path: str | Path) -> tuple[Path, dict[str, dict[str, Path]]]:
    """The recordings ``teleop report PATH`` reads, and the directory the report goes to by default.

    ``PATH`` is a demo directory (``runs/<run>/{operator,robot}.mcap``), one run's directory (``operator.mcap``
    and/or ``robot.mcap``), or a single .mcap file of either station (its report goes to ``<stem>_report/``
    beside it).

    Returns:
        (output directory, run name -> station -> file).

    Raises:
        shared.errors.DecodeError: nothing to read there (the message says what was expected).
    """
    p = Path(path)
    if p.is_file():
        rec = read_session(p, with_frames=False)
        station = "robot" if is_robot_recording(rec) else "operator"
        meta = rec.first("/session") or {}
        name = str(meta.get("run") or p.parent.name or p.stem)
        return p.parent / f"{p.stem}_report", {name: {station: p}}
    if not p.is_dir():
        raise DecodeError(f"{p} is neither a directory nor a recording file", reason="io")
    found: dict[str, dict[str, Path]] = {}
    runs_dir = p / "runs"
    if runs_dir.is_dir():
        for d in sorted(runs_dir.iterdir()):
            got = {st: d / f"{st}.mcap" for st in STATIONS if (d / f"{st}.mcap").is_file()}
            if got:
                found[d.name] = got
    if not found:
        got = {st: p / f"{st}.mcap" for st in STATIONS if (p / f"{st}.mcap").is_file()}
        if got:
            found[p.name] = got
    if not found:
        raise DecodeError(f"no recordings in {p}: expected runs/<run>/operator.mcap and/or runs/<run>/robot.mcap "
                          "(what teleop demo --out writes), operator.mcap / robot.mcap, or a .mcap file", reason="io")  # fmt: skip
    return p, found


def regenerate(session: str | Path, out_dir: str | Path | None = None, *, strict: bool = True) -> dict[str, Any]:
    """Read the recordings under ``session`` (:func:`find_recordings`), write report.json and the plots.

    With the operator recordings of both runs (compensated and uncompensated) the report has the demo's two
    figures; the robot recordings add each run's ``robot`` block and figures. Whatever a missing or cut
    recording prevents is listed in ``not_computed`` with the reason.

    Args:
        strict: raise when the demo's two figures cannot be computed (what the demo wants); False: write what
            can be computed (what ``teleop report`` does).

    Raises:
        shared.errors.DecodeError: nothing to read, or ``strict`` and the demo's figures are missing (the
            message says why).
    """
    default_out, found = find_recordings(session)
    d = Path(out_dir) if out_dir is not None else default_out
    not_computed: dict[str, str] = {}
    ops: dict[str, RunData] = {}
    robots: dict[str, RobotRunData] = {}
    for name, files in found.items():
        if "operator" in files:
            try:
                ops[name] = load_run(name, read_session(files["operator"], with_frames=False))
            except DecodeError as e:
                not_computed[f"runs.{name}.operator"] = f"{files['operator'].name} unreadable for the figures: {e}"
        else:
            not_computed[f"runs.{name}.operator"] = "no operator recording of this run"
        if "robot" in files:
            try:
                robots[name] = load_robot_run(name, read_session(files["robot"], with_frames=False))
            except DecodeError as e:
                not_computed[f"runs.{name}.robot"] = f"{files['robot'].name} unreadable: {e}"
        else:
            not_computed[f"runs.{name}.robot"] = "no robot recording of this run (teleop robot --record-session)"
    proc_path = d / "processes.json"
    processes = json.loads(proc_path.read_text()) if proc_path.is_file() else None
    report: dict[str, Any] | None = None
    if all(r in ops for r in RUNS):
        try:
            report = build_report(ops["compensated"], ops["uncompensated"], processes, robots=robots)
        except DecodeError as e:
            not_computed["compensation_error_cm"] = not_computed["sync_error_cm"] = str(e)
    else:
        have = ", ".join(sorted(ops)) or "none"
        why = (f"needs the operator recordings of both runs {' and '.join(RUNS)} (runs/<run>/operator.mcap); "
               f"operator recordings read: {have}")  # fmt: skip
        not_computed["compensation_error_cm"] = not_computed["sync_error_cm"] = why
    if report is None:
        if strict:
            raise DecodeError(f"the demo's figures cannot be computed from {session}: "
                              f"{not_computed['compensation_error_cm']}", reason="incomplete")  # fmt: skip
        report = partial_report(ops, robots, processes)
    report.setdefault("not_computed", {}).update(not_computed)
    report["inputs"] = {name: {st: os.path.relpath(f, d) for st, f in files.items()} for name, files in found.items()}
    plots: list[Path] = []
    if all(r in ops for r in RUNS) and "compensation_error_cm" in report:
        plots += write_plots(ops["compensated"], ops["uncompensated"], d / "plots")
    for name, robot in robots.items():
        op = ops.get(name)
        plots += write_robot_plots(robot, d / "plots", operator_commands=None if op is None else op.commands,
                                   segments=() if op is None else op.segments,
                                   playout_latency_ns=None if op is None else op.playout_latency_ns)  # fmt: skip
    report["plots"] = [_rel(p, d) for p in plots]
    d.mkdir(parents=True, exist_ok=True)
    (d / "report.json").write_text(json.dumps(report, indent=2, default=_json_default) + "\n")
    return report


def partial_report(ops: Mapping[str, RunData], robots: Mapping[str, RobotRunData],
                   processes: Mapping[str, Any] | None = None) -> dict[str, Any]:  # fmt: skip
    """report.json without the demo's two figures: what each run's recordings give on their own."""
    runs: dict[str, Any] = {}
    not_computed: dict[str, str] = {}
    for name in sorted(set(ops) | set(robots)):
        block: dict[str, Any] = {}
        if name in ops:
            block.update(operator_run_section(ops[name]))
        if name in robots:
            sec, missing = robot_run_section(robots[name], ops.get(name))
            block["robot"] = sec
            not_computed.update({f"runs.{name}.{k}": why for k, why in missing.items()})
        runs[name] = block
    thetas = [r.theta_true_ns for r in ops.values()] + [r.theta_true_ns for r in robots.values() if r.theta_true_ns is not None]
    report: dict[str, Any] = {
        "theta_true_s": thetas[0] / 1e9 if thetas else None,
        "definitions": {**_DEFINITIONS, **(_ROBOT_DEFINITIONS if robots else {})},
        "runs": runs,
        "not_computed": not_computed,
    }
    if processes is not None:
        report["processes"] = dict(processes)
    return report


def _rel(p: Path, base: Path) -> str:
    try:
        return str(Path(p).resolve().relative_to(Path(base).resolve()))
    except ValueError:
        return str(p)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def summary_lines(report: Mapping[str, Any]) -> list[str]:
    """A short human summary of the figures (what the demo and teleop report print)."""
    def f(x: float | None) -> str:
        return "  n/a" if x is None else f"{x:5.2f}"

    def g(x: float | None, fmt: str = ".0f") -> str:
        return "n/a" if x is None else format(x, fmt)

    lines = []
    if "compensation_error_cm" in report:
        for key, title in (("compensation_error_cm", "compensation error"), ("sync_error_cm", "sync error")):
            fig = report[key]
            lines.append(f"{title:<19} [cm]   after the transition   including it")
            for run in RUNS:
                lines.append(f"  {run:<24} {f(fig[run]['after_transition'])}               {f(fig[run]['including_transition'])}")
        jb = report["runs"]["compensated"]["jitter_buffer"]
        lines.append(f"L = {report['playout_latency_ms']:.0f} ms; display-time error p99 {f(jb.get('display_error_ms_p99'))} ms; "
                     f"late drops {jb.get('late_dropped')}, freezes {jb.get('freezes')}")  # fmt: skip
        cl = report["runs"]["compensated"]["clock"]
        lines.append(f"clock: theta_true {cl['theta_true_s']:+.3f} s, estimate error at the end {cl['error_final_ms']:+.1f} ms")
        if report.get("never_reached_transition"):
            lines.append(f"never reached blend weight 0.95: {', '.join(report['never_reached_transition'])}")
    fm = report.get("fast_mode_same_motions")
    if fm:
        c = fm["compensation_error_cm"]
        lines.append(f"one-process simulation, same motions: compensation error after/including the transition "
                     f"{f(c['compensated']['after_transition'])} / {f(c['compensated']['including_transition'])} cm "
                     f"compensated, {f(c['uncompensated']['after_transition'])} / "
                     f"{f(c['uncompensated']['including_transition'])} cm uncompensated")  # fmt: skip
    for name, run in report.get("runs", {}).items():
        rb = run.get("robot")
        if rb is None:
            continue
        fd, cm, cl = rb["forward_delay_ms"]["measured"], rb["commands"], rb["clock"]
        lines.append(f"robot, {name} run ({rb['policy']}{'' if rb['recording_complete'] else ', recording cut'}): "
                     f"tau_f measured p50/p95/p99 {g(fd['p50'])}/{g(fd['p95'])}/{g(fd['p99'])} ms; "
                     f"clock error p50/p99 {g((cl.get('error_ms') or {}).get('p50'), '+.1f')}/"
                     f"{g((cl.get('error_ms') or {}).get('p99'), '+.1f')} ms")  # fmt: skip
        lost = (f"lost {cm['lost']} (+{cm['in_flight_at_end']} in flight at the end)" if cm["lost"] is not None
                else f"seqs missing between the lowest and highest received {g(cm['missing_seqs'], 'd')}")  # fmt: skip
        lines.append(f"  commands: sent {g(cm['sent'], 'd')}, received {cm['received']}, out of order {cm['out_of_order']}, "
                     f"duplicates {g(cm['duplicates'], 'd')}, rejected {g(cm['rejected_total'], 'd')}, {lost}")  # fmt: skip
        fb = rb["fallback"]
        if fb["ticks"]:
            parts = ", ".join(f"{k} {100 * v:.0f} %" for k, v in sorted(fb["fraction"].items(), key=lambda kv: -kv[1]))
            lines.append(f"  horizon p50 {g(rb['horizon_ms']['p50'])} ms; fallback reasons (share of ticks): {parts}")
        for cam, fr in rb["frames"].items():
            lines.append(f"  {cam} frames: captured {fr['captured']}, received {g(fr['received'], 'd')}, "
                         f"displayed {g(fr['displayed'], 'd')}, lost in transit {g(fr['lost_in_transit'], 'd')}")  # fmt: skip
    t = report.get("targets")
    if t:
        lines.append("targets: " + ", ".join(f"{k} {'ok' if v else 'MISSED'}" for k, v in t.items() if isinstance(v, bool)))
    for key, why in report.get("not_computed", {}).items():
        lines.append(f"not computed: {key}: {why}")
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="teleop report",
        description="Regenerate report.json (errors in cm, delays and clock errors in ms, times in s) and "
        "plots/*.png from session recordings alone. PATH is the directory teleop demo --out wrote (it reads "
        "runs/<run>/operator.mcap and runs/<run>/robot.mcap), one run's directory, or one .mcap file of either "
        "station. The operator recordings of both runs give the demo's figures (compensation and sync error); a "
        "robot recording adds what the robot measured and did: forward delay tau_f [ms], its clock offset "
        "estimate's error against theta_true [ms], commands received / out of order / duplicates / rejected / "
        "lost, the horizon [ms], fallback reasons, frames captured vs received vs displayed, and three plots. "
        "What cannot be computed from what is there is printed with the reason.",
    )
    p.add_argument("session", metavar="PATH", help="demo directory, run directory, or .mcap recording")
    p.add_argument("--out", default=None, help="where report.json and plots/ go (default: PATH itself for a "
                   "directory, <stem>_report/ beside a .mcap file)")  # fmt: skip
    a = p.parse_args(argv)
    try:
        report = regenerate(a.session, a.out, strict=False)
    except (PrescientError, OSError) as e:
        print(f"teleop report: {e}", file=sys.stderr)
        return 1
    print("\n".join(summary_lines(report)))
    out = Path(a.out) if a.out is not None else find_recordings(a.session)[0]
    print(f"wrote {out / 'report.json'} and {len(report.get('plots', []))} plots in {out / 'plots'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
